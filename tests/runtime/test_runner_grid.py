"""The variant grid: one command runs variants × seeds into one folder per variant."""

from __future__ import annotations

import json

import pytest
from helpers import run_script

from evorobotpy3.config import load_experiment
from evorobotpy3.options import ConfigError
from evorobotpy3.runtime.runner import PAPER_VARIANTS, grid_cell, parse_variants

GRID = """
[EXP]
environment = rosenbrock
algo = CMA-ES
[ALGO]
maxmsteps = 0.0006
sigma0 = 0.3
[ENV]
d = 5
"""


def test_paper_variants_are_the_twelve():
    assert len(PAPER_VARIANTS) == 12
    assert PAPER_VARIANTS[:4] == ("CMA-ES", "CMA-ES_s", "CMA-ES_wd", "CMA-ES_swd")


def test_parse_variants_sets_symmetric_and_wdecay(write_ini):
    exp = load_experiment(str(write_ini(GRID)))
    grid = dict(parse_variants("all", exp))
    assert set(grid) == set(PAPER_VARIANTS)
    swd = grid["CMA-ES_swd"]
    assert swd.algo_opts["symmetric"] == 1 and swd.algo_opts["wdecay"] == 1
    assert swd.algo_opts["sigma0"] == 0.3          # the file's value for the same algorithm
    assert grid["sNES"].algo_opts["maxmsteps"] == pytest.approx(0.0006)  # loop options carry
    assert grid["xNES_s"].sources[("ALGO", "symmetric")] == "variant"
    hc = dict(parse_variants("hillclimber", exp))["hillclimber"]
    assert hc.algo == "hillclimber" and "sigma0" not in hc.algo_opts


def test_variants_of_other_algorithms_ignore_the_files_unused_options(write_ini):
    """Only the loop's options carry over to another algorithm, also those the file gave
    for that algorithm while it was not used."""
    text = GRID.replace("sigma0 = 0.3", "sigma0 = 0.3\nnoisestddev = 0.05")
    exp = load_experiment(str(write_ini(text)))
    assert exp.unused_opts == {"noisestddev": 0.05}
    openai = dict(parse_variants("OpenAI-ES", exp))["OpenAI-ES"]
    assert openai.algo_opts["noisestddev"] == 0.02 and openai.unused_opts == {}
    assert dict(parse_variants("CMA-ES_s", exp))["CMA-ES_s"].unused_opts == exp.unused_opts


def test_parse_variants_rejects_unknown_labels(write_ini):
    exp = load_experiment(str(write_ini(GRID)))
    with pytest.raises(ConfigError, match="unknown algorithm 'CMA-ES_x'"):
        parse_variants("CMA-ES_x", exp)


def test_grid_runs_every_variant_and_skips_finished_runs(write_ini, tmp_path):
    ini = write_ini(GRID)
    out = tmp_path / "results"
    args = ("-f", str(ini), "--variants", "CMA-ES,CMA-ES_s,sNES_swd,hillclimber", "-s", "1",
            "-n", "2", "-o", str(out), "-q")
    proc = run_script("es.py", *args)
    assert proc.returncode == 0, proc.stderr
    for label in ("CMA-ES", "CMA-ES_s", "sNES_swd", "hillclimber"):
        folder = out / label
        for seed in (1, 2):
            payload = json.loads((folder / f"runS{seed}.json").read_text())
            assert payload["variant"] == label and payload["finished"] is True
            assert payload["wall_time"] >= 0
        resolved = load_experiment(str(folder / "experiment.ini"))
        assert resolved.algo == payload["algo"]
    assert json.loads((out / "sNES_swd" / "runS1.json").read_text())["options"]["wdecay"] == 1
    before = (out / "CMA-ES_s" / "statS2.npy").read_bytes()
    again = run_script("es.py", *args)
    assert again.returncode == 0
    assert again.stdout.count("already finished") == 8
    assert (out / "CMA-ES_s" / "statS2.npy").read_bytes() == before


@pytest.mark.parametrize(("n_variants", "n_seeds"), [(12, 10), (1, 1), (1, 10), (12, 1),
                                                     (7, 3), (3, 7)])
def test_grid_cell_covers_every_run_exactly_once(n_variants, n_seeds):
    cells = [grid_cell(i, n_variants, n_seeds) for i in range(n_variants * n_seeds)]
    assert sorted(cells) == [(v, s) for v in range(n_variants) for s in range(n_seeds)]
    # seed-major: the first n_variants tasks are the first seed of every variant
    assert cells[:n_variants] == [(v, 0) for v in range(n_variants)]


def test_grid_cell_of_the_paper_study():
    """120 array tasks: 12 variants × seeds 1..10 (index → PAPER_VARIANTS, seed)."""
    runs = [(PAPER_VARIANTS[v], 1 + s) for v, s in (grid_cell(i, 12, 10) for i in range(120))]
    assert len(set(runs)) == 120
    assert runs[0] == ("CMA-ES", 1) and runs[13] == ("CMA-ES_s", 2)
    assert runs[119] == ("xNES_swd", 10)


@pytest.mark.parametrize("index", [-1, 120, 10**6])
def test_grid_cell_out_of_range_names_the_allowed_range(index):
    with pytest.raises(ValueError, match=rf"^--array-index {index}: outside the grid of 12 "
                       r"variant\(s\) × 10 seed\(s\); allowed 0 to 119$"):
        grid_cell(index, 12, 10)


def test_array_index_runs_exactly_the_mapped_cell(write_ini, tmp_path):
    ini = write_ini(GRID)
    grid = ("-f", str(ini), "--variants", "CMA-ES,sNES_s", "-s", "5", "-n", "3", "-q")
    out = tmp_path / "array"
    # 2 variants × seeds 5, 6, 7: index 3 is the second variant's second seed
    proc = run_script("es.py", *grid, "-o", str(out), "--array-index", "3")
    assert proc.returncode == 0, proc.stderr
    runs = sorted(str(p.relative_to(out)) for p in out.rglob("runS*.json"))
    assert runs == ["sNES_s/runS6.json"]
    # the same files as running that variant and seed directly
    alone = tmp_path / "alone"
    proc = run_script("es.py", "-f", str(ini), "--variants", "sNES_s", "-s", "6", "-o",
                      str(alone), "-q")
    assert proc.returncode == 0, proc.stderr
    for name in ("statS6.npy", "bestS6.npy", "bestgS6.npy", "S6.fit"):
        assert (out / "sNES_s" / name).read_bytes() == (alone / "sNES_s" / name).read_bytes()
    # every other cell fills in the rest of the same folder tree; a finished cell is skipped
    for index in (0, 1, 2, 4, 5):
        assert run_script("es.py", *grid, "-o", str(out), "--array-index", str(index),
                          "--resume").returncode == 0
    again = run_script("es.py", *grid, "-o", str(out), "--array-index", "3", "--resume")
    assert again.returncode == 0 and "already finished" in again.stdout
    assert sorted(str(p.relative_to(out)) for p in out.rglob("runS*.json")) == [
        f"{label}/runS{seed}.json" for label in ("CMA-ES", "sNES_s") for seed in (5, 6, 7)]


def test_array_index_out_of_range_is_one_line_and_exit_2(write_ini, tmp_path):
    out = tmp_path / "array"
    proc = run_script("es.py", "-f", str(write_ini(GRID)), "--variants", "all", "-s", "1",
                      "-n", "10", "-o", str(out), "--array-index", "120")
    assert proc.returncode == 2
    assert proc.stderr == ("es.py: --array-index 120: outside the grid of 12 variant(s) × 10 "
                           "seed(s); allowed 0 to 119\n")
    assert not out.exists()
