"""CMA-ES: Table 6 / tutorial defaults, the update against a dense reference, lazy eigh."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from evorobotpy3.strategies.cmaes import CMAES
from evorobotpy3.strategies.ranking import rank_order


@pytest.fixture(autouse=True)
def _single_blas_thread():
    """Tiny LAPACK calls slow down badly with BLAS threads on a shared 2-core machine."""
    with threadpool_limits(1):
        yield


def tutorial_constants(d: int, mueff: float) -> dict[str, float]:
    """Hansen, arXiv:1604.00772, Table 1 (written out independently of the module)."""
    cs = (mueff + 2) / (d + mueff + 5)
    return {
        "cs": cs,
        "damps": 1 + 2 * max(0.0, ((mueff - 1) / (d + 1)) ** 0.5 - 1) + cs,
        "cc": (4 + mueff / d) / (d + 4 + 2 * mueff / d),
        "c1": 2 / ((d + 1.3) ** 2 + mueff),
        "cmu": min(1 - 2 / ((d + 1.3) ** 2 + mueff),
                   2 * (mueff - 2 + 1 / mueff) / ((d + 2) ** 2 + mueff)),
    }


@pytest.mark.parametrize(("d", "lam"), [(1656, 26), (953, 24), (406, 22), (434, 22), (50, 15)])
def test_defaults_follow_table6_and_tutorial(d, lam):
    es = CMAES(np.zeros(d), {})
    assert (es.lam, es.k, es.mu) == (lam, lam, lam // 2)
    assert es.sigma == 0.5 and es.cm == 1.0 and not es.symmetric and not es.wdecay
    i = np.arange(1, lam // 2 + 1)
    w = np.log((lam + 1) / 2) - np.log(i)
    np.testing.assert_allclose(es.weight_table[: lam // 2] / es.weight_table.sum(), w / w.sum())
    assert np.all(es.weight_table[lam // 2:] == 0)
    mueff = w.sum() ** 2 / (w * w).sum()
    assert es.mueff == pytest.approx(mueff, rel=1e-12)
    for name, value in tutorial_constants(d, mueff).items():
        assert getattr(es, name) == pytest.approx(value, rel=1e-12), name
    assert es.chin == pytest.approx(np.sqrt(d) * (1 - 1 / (4 * d) + 1 / (21 * d * d)))
    assert es.eigen_every == pytest.approx(1 / (10 * d * (es.c1 + es.cmu)))
    assert np.array_equal(es.C, np.eye(d)) and np.array_equal(es.theta, np.zeros(d))


def test_symmetric_ranks_a_population_of_2lambda():
    es = CMAES(np.zeros(1656), {"symmetric": 1})
    assert (es.lam, es.k, es.mu) == (26, 52, 26)
    w = np.log((52 + 1) / 2) - np.log(np.arange(1, 27))     # ln((2λ+1)/2) − ln i
    np.testing.assert_allclose(es.weight_table[:26] / es.weight_table.sum(), w / w.sum())
    assert CMAES.evaluations_per_generation(1656, {"symmetric": 1}) == 52


def test_options_override_constants():
    es = CMAES(np.zeros(10), {"cs": 0.3, "damps": 2.0, "cc": 0.2, "c1": 0.01, "cmu": 0.05,
                              "sigma0": 2.0, "eta_theta": 0.5, "samplesize": 12, "mu": 3})
    assert (es.cs, es.damps, es.cc, es.c1, es.cmu) == (0.3, 2.0, 0.2, 0.01, 0.05)
    assert (es.sigma, es.cm, es.lam, es.mu) == (2.0, 0.5, 12, 3)
    assert np.count_nonzero(es.weight_table) == 3


def _inv_sqrt(c: np.ndarray) -> np.ndarray:
    vals, vecs = np.linalg.eigh(c)
    return (vecs / np.sqrt(vals)) @ vecs.T


@pytest.mark.parametrize("symmetric", [0, 1])
def test_update_matches_dense_tutorial_reference(symmetric):
    """Several generations against the tutorial's equations over the unfolded population."""
    d = 6
    es = CMAES(np.linspace(-1, 1, d), {"symmetric": symmetric, "eigen_gap": 1.0})
    theta, sigma, c = es.theta.copy(), es.sigma, np.eye(d)
    ps, pc = np.zeros(d), np.zeros(d)
    k, mu = es.k, es.k // 2
    w = np.log((k + 1) / 2) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    mueff = 1 / np.sum(w * w)
    cst = tutorial_constants(d, mueff)
    chin = np.sqrt(d) * (1 - 1 / (4 * d) + 1 / (21 * d * d))
    for g in range(1, 9):
        x = es.ask(np.random.default_rng(g))
        f = -np.sum((x - 0.3) ** 2 * np.arange(1, d + 1), axis=1)
        y = (x - theta) / sigma
        order = rank_order(f)[:mu]
        yw = w @ y[order]
        theta = theta + sigma * yw
        ps = (1 - cst["cs"]) * ps + np.sqrt(cst["cs"] * (2 - cst["cs"]) * mueff) * (
            _inv_sqrt(c) @ yw)
        hsig = (np.linalg.norm(ps) / np.sqrt(1 - (1 - cst["cs"]) ** (2 * g))
                < (1.4 + 2 / (d + 1)) * chin)
        pc = (1 - cst["cc"]) * pc + hsig * np.sqrt(cst["cc"] * (2 - cst["cc"]) * mueff) * yw
        rank_mu = sum(wi * np.outer(yi, yi) for wi, yi in zip(w, y[order], strict=True))
        c = ((1 + cst["c1"] * (1 - hsig) * cst["cc"] * (2 - cst["cc"]) - cst["c1"] - cst["cmu"])
             * c + cst["c1"] * np.outer(pc, pc) + cst["cmu"] * rank_mu)
        sigma *= np.exp(cst["cs"] / cst["damps"] * (np.linalg.norm(ps) / chin - 1))
        es.tell(f)
        np.testing.assert_allclose(es.theta, theta, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(es.sigma, sigma, rtol=1e-11)
        np.testing.assert_allclose(es.ps, ps, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(es.pc, pc, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.tril(es.C), np.tril(c), rtol=1e-10, atol=1e-13)
        # with a fresh decomposition the sampling matrix is a square root of C
        bd = es.B * es.D
        np.testing.assert_allclose(bd @ bd.T, c, rtol=1e-9, atol=1e-12)


def test_eigendecomposition_is_lazy_and_consistent():
    d = 120
    es = CMAES(np.ones(d), {})
    gap = es.eigen_every
    assert 1.0 < gap < 5.0
    updates = []
    for g in range(12):
        x = es.ask(np.random.default_rng(g))
        es.tell(-np.sum(x * x, axis=1))
        if es.eigen_generation == es.generation:
            updates.append(es.generation)
            np.testing.assert_allclose((es.B * es.D ** 2) @ es.B.T, es.C, rtol=1e-10,
                                       atol=1e-12)
            np.testing.assert_allclose(es.B.T @ es.B, np.eye(d), atol=1e-12)
    assert np.all(np.diff(updates) == int(np.ceil(gap))) and len(updates) >= 3
    square = [k for k, v in es.state_dict().items() if np.ndim(v) == 2 and v.shape == (d, d)]
    assert sorted(square) == ["B", "C"]


def test_centre_moves_with_eta_theta():
    """c_m scales the centre step only (η_θ of Table 6)."""
    a = CMAES(np.zeros(8), {})
    b = CMAES(np.zeros(8), {"eta_theta": 0.5})
    xa, xb = a.ask(np.random.default_rng(0)), b.ask(np.random.default_rng(0))
    np.testing.assert_array_equal(xa, xb)
    f = -np.sum((xa - 1) ** 2, axis=1)
    a.tell(f)
    b.tell(f)
    np.testing.assert_allclose(b.theta, 0.5 * a.theta, rtol=1e-14)
