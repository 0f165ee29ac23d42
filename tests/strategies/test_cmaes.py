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


# --------------------------------------------------------------------------- active CMA-ES

def active_weights(k: int, d: int, c1: float, cmu: float) -> np.ndarray:
    """The tutorial's weights of all k ranks (eqs. 49–53), written out independently."""
    raw = np.log((k + 1) / 2) - np.log(np.arange(1, k + 1))
    pos, neg = raw > 0, raw < 0
    mueff = raw[pos].sum() ** 2 / (raw[pos] ** 2).sum()
    mueff_minus = raw[neg].sum() ** 2 / (raw[neg] ** 2).sum()
    alpha = min(1 + c1 / cmu, 1 + 2 * mueff_minus / (mueff + 2), (1 - c1 - cmu) / (d * cmu))
    return np.where(raw >= 0, raw / raw[pos].sum(), alpha * raw / -raw[neg].sum())


@pytest.mark.parametrize(("d", "symmetric"), [(50, 0), (50, 1), (7, 0), (1656, 0)])
def test_active_weights_and_rates_follow_the_tutorial(d, symmetric):
    es = CMAES(np.zeros(d), {"active": 1, "symmetric": symmetric})
    paper = CMAES(np.zeros(d), {"symmetric": symmetric})
    k = es.k
    # the same positive weights, μ_eff, c_c and c1; c_μ with pycma's +¼; c_σ with pycma's
    # d + μ_eff + 3 (the tutorial: + 5) and d_σ built on that c_σ
    assert es.mueff == paper.mueff and es.c1 == paper.c1 and es.cc == paper.cc
    assert es.cmu == pytest.approx(min(1 - es.c1, 2 * (0.25 + es.mueff - 2 + 1 / es.mueff)
                                       / ((d + 2) ** 2 + es.mueff)), rel=1e-12)
    assert es.cs == pytest.approx((es.mueff + 2) / (d + es.mueff + 3), rel=1e-12)
    assert paper.cs == pytest.approx((es.mueff + 2) / (d + es.mueff + 5), rel=1e-12)
    assert es.damps == pytest.approx(
        1 + 2 * max(0.0, ((es.mueff - 1) / (d + 1)) ** 0.5 - 1) + es.cs, rel=1e-12)
    w = active_weights(k, d, es.c1, es.cmu)
    assert w[: es.mu].sum() == pytest.approx(1.0) and np.all(w[es.mu:] <= 0)
    assert es.alpha_neg == pytest.approx(-w.sum() + 1.0, rel=1e-12)
    # by rank: the positive table normalised, the negative one scaled to sum α
    pos = es.weight_table / es.weight_table.sum()
    neg = es.alpha_neg * es.negative_table / es.negative_table.sum()
    np.testing.assert_allclose(pos - neg, w, atol=1e-15)
    assert paper.alpha_neg == 0.0 and not paper.active


#: pycma 4.6.0's defaults (CMA_active on), read from cma.CMAEvolutionStrategy(d * [1], 0.5,
#: {"popsize": λ}) — .adapt_sigma.cs, .adapt_sigma.damps, .sp.cc, .sp.c1, .sp.cmu,
#: .sp.weights.mueff, −Σ of its negative .sp.weights, and its weights by rank.
PYCMA_DEFAULTS = {
    (20, 12): {"cs": 0.21434997799189287, "damps": 1.214349977991893,
               "cc": 0.17176721127681213, "c1": 0.004372354435160246,
               "cmu": 0.009216561776274352, "mueff": 3.729458934303067,
               "alpha_neg": 1.4744019018475782,
               "weights": [0.4024029428187127, 0.25338908403288657, 0.16622156455542053,
                           0.10437522524706053, 0.0564034775763251, 0.017207705769594468,
                           -0.050187136362590284, -0.1406167894157392, -0.22038139637901172,
                           -0.2917332686928812, -0.3562788884362007, -0.415204422561155]},
    (100, 17): {"cs": 0.06564698489582318, "damps": 1.0656469848958232,
                "cc": 0.03891342005784185, "c1": 0.000194802926953566,
                "cmu": 0.0006806381419706107, "mueff": 5.096188878610173,
                "alpha_neg": 1.2862063039687501, "weights": None},
    (7, 10): {"cs": 0.3924342548138006, "damps": 1.3924342548138007,
              "cc": 0.3740019129979414, "c1": 0.027755689152173905,
              "cmu": 0.04118049875085447, "mueff": 3.1672992814107017,
              "alpha_neg": 1.6740008012068575,
              "weights": [0.45627264690340597, 0.2707530970017852, 0.16223111715866978,
                          0.08523354710016448, 0.025509591835974777, -0.08122836793475965,
                          -0.2251337809004022, -0.34979031969116625, -0.4597451794781793,
                          -0.5581031532023502]},
}


@pytest.mark.parametrize(("d", "lam"), list(PYCMA_DEFAULTS))
def test_active_constants_are_pycma_defaults(d, lam):
    """With the default λ (and any λ while √((μ_eff − 1)/(d + 1)) stays small) every
    constant and weight of active = 1 is pycma's default, to rounding."""
    expected = PYCMA_DEFAULTS[(d, lam)]
    es = CMAES(np.zeros(d), {"active": 1, "samplesize": lam})
    for name in ("cs", "damps", "cc", "c1", "cmu", "mueff", "alpha_neg"):
        assert getattr(es, name) == pytest.approx(expected[name], rel=1e-13), name
    if expected["weights"] is not None:
        by_rank = (es.weight_table / es.weight_table.sum()
                   - es.alpha_neg * es.negative_table / es.negative_table.sum())
        np.testing.assert_allclose(by_rank, expected["weights"], rtol=1e-13, atol=1e-16)


def test_active_damping_differs_from_pycma_only_at_large_mueff_over_d():
    """pycma 4.6.0 multiplies √((μ_eff − 1)/(d + 1)) in d_σ by max(1, 3 (1 − 2^(−d/9))), an
    empirical factor of its own; we keep the tutorial's d_σ.  At d = 30 with 28 candidates
    (the mirrored default population) pycma's d_σ is 1.8334730897246527, the tutorial's
    1 + 2 max(0, √(7.106/31) − 1) + c_σ = 1 + c_σ; c_σ itself is pycma's."""
    es = CMAES(np.zeros(30), {"active": 1, "samplesize": 28})
    assert es.cs == pytest.approx(0.24584963798536472, rel=1e-13)
    assert es.damps == pytest.approx(1 + 0.24584963798536472, rel=1e-13)


@pytest.mark.parametrize("symmetric", [0, 1])
def test_active_update_matches_dense_tutorial_reference(symmetric):
    """Active CMA-ES over the unfolded population (every one of the k candidates with its
    own weight, negative ones rescaled by d/‖C^-1/2 y‖²) against the folded code."""
    d = 6
    es = CMAES(np.linspace(-1, 1, d), {"symmetric": symmetric, "eigen_gap": 1.0, "active": 1})
    theta, sigma, c = es.theta.copy(), es.sigma, np.eye(d)
    ps, pc = np.zeros(d), np.zeros(d)
    k, mu = es.k, es.k // 2
    cs, damps, cc, c1, cmu = es.cs, es.damps, es.cc, es.c1, es.cmu
    w = active_weights(k, d, c1, cmu)
    mueff = 1 / np.sum(w[:mu] ** 2)
    chin = np.sqrt(d) * (1 - 1 / (4 * d) + 1 / (21 * d * d))
    for g in range(1, 9):
        x = es.ask(np.random.default_rng(g))
        f = -np.sum((x - 0.3) ** 2 * np.arange(1, d + 1), axis=1)
        y = (x - theta) / sigma
        order = rank_order(f)
        ys = y[order]
        inv_sqrt = _inv_sqrt(c)
        yw = w[:mu] @ ys[:mu]
        theta = theta + sigma * yw
        ps = (1 - cs) * ps + np.sqrt(cs * (2 - cs) * mueff) * (inv_sqrt @ yw)
        hsig = (np.linalg.norm(ps) / np.sqrt(1 - (1 - cs) ** (2 * g))
                < (1.4 + 2 / (d + 1)) * chin)
        pc = (1 - cc) * pc + hsig * np.sqrt(cc * (2 - cc) * mueff) * yw
        mahalanobis = np.sum((ys @ inv_sqrt) ** 2, axis=1)
        w_circ = np.where(w >= 0, w, w * d / mahalanobis)
        rank_mu = sum(wi * np.outer(yi, yi) for wi, yi in zip(w_circ, ys, strict=True))
        c = ((1 + c1 * (1 - hsig) * cc * (2 - cc) - c1 - cmu * w.sum()) * c
             + c1 * np.outer(pc, pc) + cmu * rank_mu)
        sigma *= np.exp(cs / damps * (np.linalg.norm(ps) / chin - 1))
        es.tell(f)
        np.testing.assert_allclose(es.theta, theta, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(es.sigma, sigma, rtol=1e-11)
        np.testing.assert_allclose(es.ps, ps, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(es.pc, pc, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(es.C, c, rtol=1e-10, atol=1e-13)


def test_mirrored_pairs_with_negative_weights_shrink_the_curved_direction():
    """On f = −x₀² around θ = 0 the linear part vanishes and each pair's two members tie:
    the pairs along x₀ rank last together, their negative weights add (the fold's b_j < 0)
    and active CMA-ES removes variance along x₀, which the paper's CMA-ES cannot."""
    d = 8
    shrunk = {}
    for active in (0, 1):
        es = CMAES(np.zeros(d), {"symmetric": 1, "active": active, "eigen_gap": 1e9})
        x = es.ask(np.random.default_rng(4))
        f = -x[:, 0] ** 2
        assert np.array_equal(f[0::2], f[1::2])            # both members of a pair tie
        es.tell(f)
        shrunk[active] = es.C[0, 0] / np.mean(np.diagonal(es.C)[1:])
    assert shrunk[1] < shrunk[0] and shrunk[1] < 1.0


def test_active_covariance_stays_positive_definite_under_adversarial_ranks():
    """Ranking the longest steps last, generation after generation, drives the negative
    update as hard as it goes; the α bound and the Mahalanobis rescaling keep C positive
    definite."""
    d = 5
    for symmetric in (0, 1):
        es = CMAES(np.zeros(d), {"active": 1, "symmetric": symmetric, "samplesize": 12})
        for g in range(200):
            x = es.ask(np.random.default_rng(g))
            es.tell(-np.sum((x - es.theta) ** 2, axis=1) ** 4)
            assert np.linalg.eigvalsh(es.C)[0] > 0, (symmetric, g)


def test_active_is_faster_than_the_paper_on_a_rotated_ellipsoid():
    """What negative weights are for: a non-separable ill-conditioned problem (seeded
    counts, no timing)."""
    d = 10
    q, _ = np.linalg.qr(np.random.default_rng(7).standard_normal((d, d)))
    scale = 1e4 ** (np.arange(d) / (d - 1))

    def evaluations(opts: dict) -> int:
        es = CMAES(np.ones(d), opts)
        for g in range(3000):
            x = es.ask(np.random.default_rng([5, g]))
            f = ((x @ q.T) ** 2) @ scale
            if f.min() < 1e-8:
                return (g + 1) * es.k
            es.tell(-f)
        return 3000 * es.k

    assert evaluations({"active": 1}) < 0.85 * evaluations({})
