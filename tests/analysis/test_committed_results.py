"""The committed studies: compare.py on their run files reproduces their tables exactly, and
every number their READMEs state is backed by those files (readme_numbers.py)."""

from __future__ import annotations

import pytest
from analysis.readme_numbers import _ranges, numbers_in, study_values, unbacked
from helpers import ROOT, run_script

RESULTS = ROOT / "docs" / "results"
STUDIES = {     # committed compare/ folder: (run folders, extra compare.py arguments)
    "rosenbrock/compare": (["rosenbrock/runs/rosenbrock"], ["--test", "mann-whitney"]),
    "rosenbrock/compare_followup": (["rosenbrock/runs/followup"], ["--test", "mann-whitney"]),
    "aggregation/compare": (["aggregation/runs/aggregation"], []),
    "hopper/compare": (["hopper/runs/hopper"], []),
    "foraging/compare": (["foraging/runs/foraging"], []),
    "swarm_cmaes/compare": (["swarm_cmaes/runs/aggregation", "swarm_cmaes/runs/foraging"], []),
    "swarm_cmaes/compare_tenth": (["swarm_cmaes/runs_tenth/foraging"], []),
    "swarm_reference/compare": (["swarm_reference/runs/aggregation"], []),
    "halfcheetah/compare": (["halfcheetah/runs/halfcheetah"], []),
    "halfcheetah/compare_cmaes": (["halfcheetah/runs/halfcheetah/CMA-ES",
                                   "halfcheetah/runs/halfcheetah/CMA-ES_s"], []),
    "halfcheetah/compare_snes": (["halfcheetah/runs/halfcheetah/sNES",
                                  "halfcheetah/runs/halfcheetah/sNES_s"], []),
}
TABLES = ("tables.md", "tables.tex", "performance.csv", "performance_inrun.csv",
          "param_size.csv", "runtime.csv", "spearman.csv", "pairwise_vs_base.csv",
          "pairwise_all.csv")
#: README → (its compare folders, its run folders, other generated files it cites)
READMES = {
    "rosenbrock/README.md": (["rosenbrock/compare", "rosenbrock/compare_followup"],
                             ["rosenbrock/runs/rosenbrock", "rosenbrock/runs/followup"],
                             ["rosenbrock/targets.py"]),
    "aggregation/README.md": (["aggregation/compare"], ["aggregation/runs/aggregation"], []),
    "foraging/README.md": (["foraging/compare"], ["foraging/runs/foraging"], []),
    "hopper/README.md": (["hopper/compare"], ["hopper/runs/hopper"], []),
    "swarm_cmaes/README.md": (["swarm_cmaes/compare", "swarm_cmaes/compare_tenth"],
                              ["swarm_cmaes/runs/aggregation", "swarm_cmaes/runs/foraging",
                               "swarm_cmaes/runs_tenth/foraging"], []),
    "swarm_reference/README.md": (["swarm_reference/compare", "swarm_reference/transfer"],
                                  ["swarm_reference/runs/aggregation"], []),
    "halfcheetah/README.md": (["halfcheetah/compare", "halfcheetah/compare_cmaes",
                               "halfcheetah/compare_snes"], ["halfcheetah/runs/halfcheetah"],
                              []),
}

#: Numbers a README may state that define its task rather than measure it (each one in
#: xdisc/README.md or the task's .ini comments).
TASK_CONSTANTS = {"foraging/README.md": [400.0]}


@pytest.mark.parametrize("study", sorted(STUDIES))
def test_compare_reproduces_committed_tables(study, tmp_path):
    runs, extra = STUDIES[study]
    committed = RESULTS / study
    proc = run_script("compare.py", *(str(RESULTS / r) for r in runs), "-o", str(tmp_path),
                      "--latex", "--no-figures", *extra, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    for name in TABLES:
        assert (tmp_path / name).read_bytes() == (committed / name).read_bytes(), name


def test_rosenbrock_targets_are_reproduced_from_the_run_files():
    proc = run_script(RESULTS / "rosenbrock" / "targets.py", cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == (RESULTS / "rosenbrock" / "compare" / "targets.csv").read_text()


def test_swarm_reference_transfer_is_reproduced(tmp_path):
    """The reference study's best genomes, scored again by today's code: under the runs' own
    settings each held-out F is the committed one exactly, and under the corrected
    simulation the committed transfer table comes out byte for byte."""
    study = RESULTS / "swarm_reference"
    runs = str(study / "runs" / "aggregation")
    own = run_script("transfer.py", "-f", str(study / "aggregation_reference.ini"), runs,
                     "-o", str(tmp_path / "own"), "-q", cwd=ROOT)
    assert own.returncode == 0, own.stderr
    rows = (tmp_path / "own" / "transfer.csv").read_text().splitlines()[1:]
    assert len(rows) == 20 and all(float(r.split(",")[-1]) == 0.0 for r in rows), rows
    other = run_script("transfer.py", "-f", str(study / "aggregation_corrected.ini"), runs,
                       "-o", str(tmp_path / "other"), "--own", "reference", "--other",
                       "corrected", "-q", cwd=ROOT)
    assert other.returncode == 0, other.stderr
    for name in ("transfer.csv", "transfer.md"):
        assert (tmp_path / "other" / name).read_bytes() == (study / "transfer" / name
                                                             ).read_bytes(), name


@pytest.mark.parametrize("readme", sorted(READMES))
def test_every_number_of_a_results_readme_is_backed_by_its_files(readme):
    compares, runs, extra = READMES[readme]
    lists: list[list[float]] = []
    values = sorted(study_values(RESULTS, compares, runs, extra, lists)
                    + TASK_CONSTANTS.get(readme, []))
    missing = unbacked(RESULTS / readme, values, _ranges(lists))
    assert missing == [], f"{readme}: numbers not found in its data: {missing}"


def test_every_results_readme_is_checked():
    assert {p.relative_to(RESULTS).as_posix() for p in RESULTS.glob("*/README.md")} == set(
        READMES)


def test_the_checker_catches_a_wrong_number(tmp_path):
    """A number changed in a README, a range that is not the data's, are found."""
    compares, runs, extra = READMES["swarm_cmaes/README.md"]
    lists: list[list[float]] = []
    values = study_values(RESULTS, compares, runs, extra, lists)
    text = (RESULTS / "swarm_cmaes" / "README.md").read_text(encoding="utf-8")
    _line, _written, value, _half = max(numbers_in(text), key=lambda n: n[2])
    made_up = f"{value * 1.37 + 0.0123:.4f}"  # no value of the study rounds to it
    fake = tmp_path / "README.md"
    fake.write_text(text + f"\nA made-up figure: {made_up}; generations 327–400.\n",
                    encoding="utf-8")
    missing = unbacked(fake, values, _ranges(lists))
    assert any(made_up in m for m in missing) and any("range 327–400" in m for m in missing)
    assert unbacked(RESULTS / "swarm_cmaes" / "README.md", values, _ranges(lists)) == []
