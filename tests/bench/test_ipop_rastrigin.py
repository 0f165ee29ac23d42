"""What bench/ipop_rastrigin.py shows, checked on a small problem (Rastrigin-5, 4 seeds):
restarts find the global minimum where one CMA-ES search does not, and our IPOP needs no
more evaluations than pycma's IPOP with the same (passive) covariance update, within the
spread of a few seeds.  Evaluation counts of seeded runs: no timing is involved."""

from __future__ import annotations

import pytest
from helpers import load_bench

pytest.importorskip("cma")


def bench():
    return load_bench("ipop_rastrigin.py")


def test_restarts_reach_the_rastrigin_optimum_as_pycmas_ipop():
    b = bench()
    result = b.compare(5, 4)
    assert result["reached"]["ipop"] == result["reached"]["ipop_active"] == 4, result
    assert result["reached"]["plain"] == 0, result
    assert result["reached"]["pycma_passive"] == 4, result
    assert result["ratios"]["ipop_over_pycma_passive"] <= 1.5, result
    # every success is counted at the end of a generation of the search that found it
    assert all(c is not None and c <= b.BUDGET for c in result["evaluations"]["ipop"])
