"""The committed studies: compare.py on their run files reproduces their tables exactly."""

from __future__ import annotations

import pytest
from helpers import ROOT, run_script

STUDIES = {     # committed compare/ folder: (run folders, extra compare.py arguments)
    "rosenbrock/compare": (["rosenbrock/runs/rosenbrock"], ["--test", "mann-whitney"]),
    "aggregation/compare": (["aggregation/runs/aggregation"], []),
    "hopper/compare": (["hopper/runs/hopper"], []),
    "foraging/compare": (["foraging/runs/foraging"], []),
    "swarm_cmaes/compare": (["swarm_cmaes/runs/aggregation", "swarm_cmaes/runs/foraging"], []),
    "swarm_cmaes/compare_tenth": (["swarm_cmaes/runs_tenth/foraging"], []),
}
TABLES = ("tables.md", "tables.tex", "performance.csv", "param_size.csv", "runtime.csv",
          "spearman.csv", "pairwise_vs_base.csv", "pairwise_all.csv")


@pytest.mark.parametrize("study", sorted(STUDIES))
def test_compare_reproduces_committed_tables(study, tmp_path):
    runs, extra = STUDIES[study]
    results = ROOT / "docs" / "results"
    committed = results / study
    proc = run_script("compare.py", *(str(results / r) for r in runs), "-o", str(tmp_path),
                      "--latex", "--no-figures", *extra, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    for name in TABLES:
        assert (tmp_path / name).read_bytes() == (committed / name).read_bytes(), name
