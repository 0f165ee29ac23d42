"""The transfer table: finished runs scored under another experiment's settings on their own
held-out episodes — under their own settings it reproduces heldoutS exactly; bad inputs get
one line."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from helpers import assert_one_line, run_script
from scipy import stats as scipy_stats

from evorobotpy3.analysis import stats
from evorobotpy3.heldout import read_heldout

SWARM = """[EXP]
environment = aggregation
algo = CMA-ES
heldout = 4
[ALGO]
maxmsteps = 0.004
[POLICY]
nrobots = 4
episodes = 1
pepisodes = 1
maxsteps = 100
architecture = 2
nhiddens = 3
[ENV]
simulation = {simulation}
fov = 90
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two variants x two seeds of a tiny aggregation experiment in reference mode, and the
    same experiment's .ini in both modes."""
    root = tmp_path_factory.mktemp("transfer")
    inis = {}
    for mode in ("reference", "corrected"):
        inis[mode] = root / f"{mode}.ini"
        inis[mode].write_text(SWARM.format(simulation=mode))
    proc = run_script("es.py", "-f", inis["reference"], "--variants", "CMA-ES,CMA-ES_s",
                      "-s", 1, "-n", 2, "-o", root / "runs", "-q")
    assert proc.returncode == 0, proc.stderr
    return root, inis


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_under_its_own_settings_a_run_scores_its_heldout_exactly(runs):
    root, inis = runs
    proc = run_script("transfer.py", "-f", inis["reference"], root / "runs", "-o",
                      root / "same", "-q")
    assert proc.returncode == 0, proc.stderr
    rows = _rows(root / "same" / "transfer.csv")
    assert [(r["variant"], r["seed"]) for r in rows] == [
        ("CMA-ES", "1"), ("CMA-ES", "2"), ("CMA-ES_s", "1"), ("CMA-ES_s", "2")]
    for r in rows:
        record = read_heldout(root / "runs" / r["variant"] / f"heldoutS{r['seed']}.json")
        assert float(r["heldout_own"]) == record.mean  # written with repr: exact
        assert float(r["heldout_other"]) == record.mean
        assert int(r["episodes"]) == record.episodes == 4
        assert float(r["other_minus_own"]) == 0.0


def test_under_other_settings_the_table_reports_both_and_their_tests(runs):
    root, inis = runs
    proc = run_script("transfer.py", "-f", inis["corrected"], root / "runs", "-o",
                      root / "other", "--own", "reference", "--other", "corrected")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("under the settings given") == 4
    rows = _rows(root / "other" / "transfer.csv")
    own = np.array([float(r["heldout_own"]) for r in rows])
    other = np.array([float(r["heldout_other"]) for r in rows])
    assert np.all(own != other)  # the two simulators part within 100 steps
    np.testing.assert_array_equal([float(r["other_minus_own"]) for r in rows], other - own)
    table = (root / "other" / "transfer.md").read_text()
    assert "| variant | n | reference | corrected | change | Wilcoxon p (paired) |" in table
    first = other[:2].mean()
    assert f"| CMA-ES | 2 | {own[:2].mean():.4f} ± {own[:2].std():.4f} | {first:.4f}" in table
    p = stats.mann_whitney(other[:2], other[2:])[1]
    assert f"under corrected (mann-whitney): CMA-ES vs CMA-ES_s p = {p:.4g}" in table


def test_runs_of_another_task_or_without_heldout_are_refused_in_one_line(runs, tmp_path):
    root, inis = runs
    cartpole = tmp_path / "cartpole.ini"
    cartpole.write_text("[EXP]\nenvironment = CartPole-v1\nalgo = CMA-ES\n")
    proc = run_script("transfer.py", "-f", cartpole, root / "runs", "-o", tmp_path / "o")
    assert_one_line(proc.returncode, proc.stderr, "transfer.py",
                    ["environment 'aggregation'", "'CartPole-v1'"])
    bare = tmp_path / "bare"
    ini = tmp_path / "noheld.ini"
    ini.write_text(SWARM.format(simulation="reference").replace("heldout = 4", "heldout = 0"))
    proc = run_script("es.py", "-f", ini, "-o", bare, "-q")
    assert proc.returncode == 0, proc.stderr
    proc = run_script("transfer.py", "-f", inis["corrected"], bare, "-o", tmp_path / "o")
    assert_one_line(proc.returncode, proc.stderr, "transfer.py",
                    ["seed 1 has no current held-out result", "--resume"])
    assert not (tmp_path / "o").exists()


def test_wilcoxon_paired_is_scipys_signed_rank_test_with_its_edges():
    a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    b = [1.5, 2.1, 2.5, 4.9, 5.3, 7.0]
    expected = scipy_stats.wilcoxon(np.subtract(b, a)).pvalue
    assert stats.wilcoxon_paired(a, b) == expected
    assert stats.wilcoxon_paired(a, a) == 1.0          # no difference at all
    # a pair with a non-finite member is dropped: the rest is tested alone
    assert stats.wilcoxon_paired(a + [np.nan], b + [9.0]) == expected
    with pytest.raises(ValueError, match="pairs"):
        stats.wilcoxon_paired([1.0], [1.0, 2.0])
