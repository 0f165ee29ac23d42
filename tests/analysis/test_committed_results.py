"""The committed studies: compare.py on their run files reproduces their tables exactly."""

from __future__ import annotations

import pytest
from helpers import ROOT, run_script

STUDIES = {
    "rosenbrock": (["docs/results/rosenbrock/runs/rosenbrock"], ["--test", "mann-whitney"]),
    "aggregation": (["docs/results/aggregation/runs/aggregation"], []),
    "hopper": (["docs/results/hopper/runs/hopper"], []),
    "foraging": (["docs/results/foraging/runs/foraging"], []),
    "swarm_cmaes": (["docs/results/swarm_cmaes/runs/aggregation",
                     "docs/results/swarm_cmaes/runs/foraging"], []),
}
TABLES = ("tables.md", "tables.tex", "performance.csv", "param_size.csv", "runtime.csv",
          "spearman.csv", "pairwise_vs_base.csv", "pairwise_all.csv")


@pytest.mark.parametrize("study", sorted(STUDIES))
def test_compare_reproduces_committed_tables(study, tmp_path):
    runs, extra = STUDIES[study]
    committed = ROOT / "docs" / "results" / study / "compare"
    proc = run_script("compare.py", *(str(ROOT / r) for r in runs), "-o", str(tmp_path),
                      "--latex", "--no-figures", *extra, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    for name in TABLES:
        assert (tmp_path / name).read_bytes() == (committed / name).read_bytes(), name
