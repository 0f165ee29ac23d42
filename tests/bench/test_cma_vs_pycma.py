"""The claims bench/cma_vs_pycma.py makes, checked on its --quick problems (20-d sphere,
10-d rotated ellipsoid, 5 seeds): the paper's CMA-ES within 1.1 times the evaluations of
pycma without active CMA, active CMA-ES within 1.1 times pycma's default (active) and
ahead of the paper's CMA-ES on the rotated ellipsoid.  Evaluation counts of seeded runs:
no timing is involved."""

from __future__ import annotations

import pytest
from helpers import load_bench

pytest.importorskip("cma")


def bench():
    return load_bench("cma_vs_pycma.py")


def test_quick_problems_meet_the_claims():
    b = bench()
    results = b.compare(list(b.QUICK), 5, b.QUICK_OPTIMISERS)
    assert set(results) == {"sphere-20", "rotated-ellipsoid-10"}
    for name, row in results.items():
        assert set(row["ratios"]) == {"active_over_pycma", "paper_over_pycma_passive"}
        assert row["ratios"]["paper_over_pycma_passive"] <= 1.1, (name, row)
        assert row["ratios"]["active_over_pycma"] <= 1.1, (name, row)
        assert all(n == 5 for n in row["reached"].values()), (name, row)
    ellipsoid = results["rotated-ellipsoid-10"]["median"]
    assert ellipsoid["active"] < 0.9 * ellipsoid["paper"]


def test_the_ellipsoid_is_rotated_and_the_rotation_fixed():
    import numpy as np

    b = bench()
    f = b.PROBLEMS["rotated-ellipsoid-30"][0]
    e0 = np.zeros((1, 30))
    e0[0, 0] = 1.0
    axis = b.rotated_ellipsoid(30)(e0)[0]
    assert f(e0)[0] == axis and 1.0 < axis < 1e6   # not an axis of the ellipsoid
