"""OpenAI-ES and the hill climber: update math, state round trips, learning on Rosenbrock."""

from __future__ import annotations

import io

import numpy as np
import pytest

from environments.functions import rosenbrock
from evorobotpy3.registry import get_strategy
from evorobotpy3.seeds import sampling_rng
from evorobotpy3.strategies.hillclimber import HillClimber
from evorobotpy3.strategies.openaies import OpenAIES, centered_ranks


def _opts(cls, **over):
    opts = {o.name: o.default for o in cls.options}
    opts.update(over)
    return opts


def _drive(strategy, f, gens, start=0):
    for g in range(start, start + gens):
        X = strategy.ask(sampling_rng(11, g))
        strategy.tell(np.array([f(x) for x in X]))


def _roundtrip(state):
    buf = io.BytesIO()
    np.savez(buf, **state)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def test_centered_ranks():
    u = centered_ranks(np.array([3.0, -1.0, 3.0, 10.0]))
    assert np.allclose(u, [-1 / 6, -0.5, 1 / 6, 0.5])  # tie broken by index
    assert u.sum() == pytest.approx(0.0)


def test_openaies_candidates_are_mirrored_pairs():
    es = OpenAIES(np.arange(4.0), _opts(OpenAIES, samplesize=3, noisestddev=0.1))
    X = es.ask(sampling_rng(1, 0))
    assert X.shape == (6, 4)
    assert np.allclose(X[0::2] + X[1::2], 2 * es.theta)
    assert list(es.seed_ids) == [0, 0, 1, 1, 2, 2]


def test_openaies_first_step_is_adam_sign_step():
    """With t = 1 Adam moves every coordinate by ~stepsize against the gradient's sign."""
    es = OpenAIES(np.zeros(5), _opts(OpenAIES, samplesize=50, stepsize=0.01))
    X = es.ask(sampling_rng(2, 0))
    es.tell(-np.sum((X - 1.0) ** 2, axis=1))  # optimum at +1: every coordinate should rise
    assert np.allclose(es.theta, 0.01, rtol=1e-3)  # ε = 1e-8 keeps it just below


def test_openaies_weight_decay_is_coupled_l2():
    """wdecay = 1 adds exactly 0.005·θ to the vector fed to Adam (evorobotpy's form)."""
    theta = np.array([2.0, -1.0, 0.5])
    fitness = np.array([3.0, 1.0, 0.0, 2.0])
    moments = []
    for wd in (0, 1):
        es = OpenAIES(theta, _opts(OpenAIES, samplesize=2, wdecay=wd))
        es.ask(sampling_rng(0, 0))
        es.tell(fitness)
        moments.append(es.adam_m)
    assert np.allclose(moments[1] - moments[0], (1 - 0.9) * 0.005 * theta, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["OpenAI-ES", "hillclimber"])
def test_state_dict_round_trip_is_bit_exact(name):
    cls = get_strategy(name)
    x0 = np.random.default_rng(0).standard_normal(6)
    a = cls(x0, _opts(cls))
    _drive(a, lambda x: -rosenbrock(x), 7)
    b = cls(np.zeros(6), _opts(cls))
    b.load_state_dict(_roundtrip(a.state_dict()))
    _drive(a, lambda x: -rosenbrock(x), 5, start=7)
    _drive(b, lambda x: -rosenbrock(x), 5, start=7)
    assert np.array_equal(a.center, b.center)
    for key, value in a.state_dict().items():
        assert np.array_equal(value, b.state_dict()[key]), key


def test_openaies_improves_rosenbrock():
    x0 = np.random.default_rng(1).standard_normal(10)
    es = OpenAIES(x0, _opts(OpenAIES, samplesize=20, stepsize=0.05, noisestddev=0.05))
    start = rosenbrock(x0)
    _drive(es, lambda x: -rosenbrock(x), 400)
    assert rosenbrock(es.center) < 0.05 * start


def test_hillclimber_accepts_only_strict_improvements():
    hc = HillClimber(np.zeros(4), _opts(HillClimber, popsize=3, mutrate=1.0))
    X = hc.ask(sampling_rng(0, 0))
    assert X.shape == (6, 4) and list(hc.seed_ids) == [0, 0, 1, 1, 2, 2]
    assert np.array_equal(X[0::2], np.zeros((3, 4)))
    # child 0 better, child 1 equal (rejected), child 2 worse
    hc.tell(np.array([1.0, 2.0, 1.0, 1.0, 1.0, 0.0]))
    assert np.array_equal(hc.parents[0], X[1])
    assert np.array_equal(hc.parents[1], np.zeros(4))
    assert np.array_equal(hc.parents[2], np.zeros(4))


def test_hillclimber_mutation_rate_and_no_reevaluation():
    hc = HillClimber(np.zeros(1000), _opts(HillClimber, popsize=5, mutrate=0.01,
                                           reevaluate=0))
    first = hc.ask(sampling_rng(0, 0))      # generation 0 evaluates the initial parents
    assert first.shape == (5, 1000) and not first.any()
    hc.tell(np.zeros(5))
    children = hc.ask(sampling_rng(0, 1))
    assert children.shape == (5, 1000)
    share = np.count_nonzero(children) / children.size
    assert 0.005 < share < 0.015


def test_hillclimber_improves_rosenbrock():
    hc = HillClimber(np.zeros(5), _opts(HillClimber, popsize=10, mutrate=0.3, mutstd=0.1,
                                        reevaluate=0))
    _drive(hc, lambda x: -rosenbrock(x), 600)
    assert rosenbrock(hc.center) < 0.6 * rosenbrock(np.zeros(5))  # 4.0 at the start


@pytest.mark.parametrize("wdecay", [0, 1])
def test_openaies_in_place_update_is_the_formula_bit_for_bit(wdecay):
    """The in-place ask/tell (no population-sized temporaries) computes exactly the numbers
    of the formulas written out with fresh arrays."""
    d, pairs = 9, 4
    es = OpenAIES(np.linspace(-1, 1, d), _opts(OpenAIES, samplesize=pairs, wdecay=wdecay))
    theta, m, v = es.theta.copy(), np.zeros(d), np.zeros(d)
    for t in range(1, 6):
        X = es.ask(sampling_rng(4, t))
        directions = es._directions.copy()
        mirrored = np.empty((2 * pairs, d))
        mirrored[0::2], mirrored[1::2] = directions, -directions
        assert np.array_equal(X, theta + es.sigma * mirrored)
        f = -np.sum((X - 0.5) ** 2, axis=1)
        es.tell(f)
        u = centered_ranks(f)
        g = -((u[0::2] - u[1::2]) @ directions / (2 * pairs))
        if wdecay:
            g = g + 0.005 * theta
        m = 0.9 * m + (1 - 0.9) * g
        v = 0.999 * v + (1 - 0.999) * g * g
        step = 0.01 * np.sqrt(1 - 0.999 ** t) / (1 - 0.9 ** t)
        theta = theta - step * m / (np.sqrt(v) + 1e-8)
        assert np.array_equal(es.theta, theta) and np.array_equal(es.adam_m, m)
        assert np.array_equal(es.adam_v, v)
