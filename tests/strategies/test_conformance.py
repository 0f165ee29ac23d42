"""Every registered strategy keeps the same contract (what ``docs/api.md`` promises).

Defaults from ``x0`` alone, unknown option keys refused by name, values of the wrong type
or out of range refused by name, ask/tell shapes and the seed indices of mirrored pairs, an
exact ``state_dict`` round trip, and determinism; the declared state (shapes, dtypes and
bytes under the defaults, ``samplesize = 0``, ``symmetric = 1`` and the largest option
values a strategy accepts), state checks and tell counter, and asks that can be repeated.
"""

from __future__ import annotations

import numpy as np
import pytest

from evorobotpy3 import CMAES, SNES, XNES, ConfigError, HillClimber, OpenAIES
from evorobotpy3.registry import get_strategy, strategy_names
from evorobotpy3.strategies import BUILTIN_STRATEGIES
from evorobotpy3.strategies.strategy import StateError

D = 7
NAMES = strategy_names()


def sphere(x: np.ndarray) -> float:
    return -float(np.sum((x - 0.5) ** 2))


def make(name: str, **opts) -> object:
    return get_strategy(name)(np.linspace(-1.0, 1.0, D), opts)


def run(es, generations: int, seed: int = 3) -> list[np.ndarray]:
    """Candidates of ``generations`` generations on the sphere, from rng (seed, gen)."""
    asked = []
    for gen in range(generations):
        X = es.ask(np.random.default_rng([seed, gen]))
        asked.append(X.copy())
        es.tell(np.array([sphere(x) for x in X]))
    return asked


def test_every_builtin_strategy_is_registered_and_exported():
    assert [cls.name for cls in BUILTIN_STRATEGIES] == NAMES[: len(BUILTIN_STRATEGIES)]
    assert {CMAES, SNES, XNES, OpenAIES, HillClimber} == set(BUILTIN_STRATEGIES)


@pytest.mark.parametrize("name", NAMES)
def test_built_from_x0_alone_with_documented_defaults(name):
    cls = get_strategy(name)
    es = cls(np.zeros(D))
    assert es.opts == {o.name: o.default for o in cls.options}
    assert es.d == D and np.array_equal(es.center.shape, (D,))


@pytest.mark.parametrize("name", NAMES)
def test_unknown_option_is_named_with_the_accepted_ones(name):
    cls = get_strategy(name)
    with pytest.raises(ConfigError) as info:
        cls(np.zeros(D), {"no_such_option": 1})
    assert info.value.option == "no_such_option"
    for option in cls.options:
        assert option.name in str(info.value)


@pytest.mark.parametrize("name", NAMES)
def test_option_of_the_wrong_type_is_refused(name):
    cls = get_strategy(name)
    for option in cls.options:
        if option.type in (int, float):
            with pytest.raises(ConfigError) as info:
                cls(np.zeros(D), {option.name: "not a number"})
            assert info.value.option == option.name


def _outside(option) -> list:
    """Values just outside the range ``option`` declares (its bounds and its choices)."""
    values = []
    if option.choices is not None:
        values.append(max(option.choices) + 1 if option.type is int else "no-such-choice")
    if option.low is not None:
        values.append(option.low if option.low_open else option.low - 1)
    if option.high is not None:
        values.append(option.high if option.high_open else option.high + 1)
    return values


@pytest.mark.parametrize("name", NAMES)
def test_out_of_range_option_is_refused(name):
    """Every declared bound and choice list is enforced, the error naming the option."""
    cls = get_strategy(name)
    checked = 0
    for option in cls.options:
        for value in _outside(option):
            with pytest.raises(ConfigError) as info:
                cls(np.zeros(D), {option.name: value})
            assert info.value.option == option.name
            assert "expected" in str(info.value) or "must be" in str(info.value)
            checked += 1
    assert checked


@pytest.mark.parametrize("name", NAMES)
def test_ask_tell_shapes_and_seed_indices(name):
    es = make(name)
    k = type(es).evaluations_per_generation(D)
    for gen in range(3):
        X = es.ask(np.random.default_rng([1, gen]))
        assert X.shape == (k, D) and X.dtype == np.float64
        ids = es.seed_ids
        assert ids.shape == (k,) and np.issubdtype(ids.dtype, np.integer)
        # indices number the distinct episodes 0, 1, ...; a shared index is a pair
        assert sorted(set(ids.tolist())) == list(range(len(set(ids.tolist()))))
        with pytest.raises(ValueError):
            es.tell(np.zeros(k + 1))
        es.tell(np.array([sphere(x) for x in X]))


@pytest.mark.parametrize("name, opts", [("CMA-ES", {"symmetric": 1}), ("sNES", {"symmetric": 1}),
                                        ("xNES", {"symmetric": 1}), ("OpenAI-ES", {})])
def test_mirrored_pairs_share_one_seed_index_and_mirror_the_step(name, opts):
    es = make(name, **opts)
    X = es.ask(np.random.default_rng(0))
    ids = es.seed_ids
    assert np.array_equal(ids[0::2], ids[1::2]) and len(set(ids.tolist())) == len(X) // 2
    np.testing.assert_allclose(X[0::2] + X[1::2],
                               np.broadcast_to(2 * es.center, X[0::2].shape), atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_invalid_candidates_are_ranked_last(name):
    es = make(name)
    X = es.ask(np.random.default_rng(0))
    fitness = np.array([sphere(x) for x in X])
    fitness[0] = -np.inf
    es.tell(fitness)
    assert np.all(np.isfinite(es.center))


@pytest.mark.parametrize("name", NAMES)
def test_state_dict_round_trip_is_exact(name):
    es = make(name, **({"symmetric": 1} if name in ("CMA-ES", "sNES", "xNES") else {}))
    run(es, 4)
    state = es.state_dict()
    assert all(isinstance(v, np.ndarray) for v in state.values())
    twin = make(name, **({"symmetric": 1} if name in ("CMA-ES", "sNES", "xNES") else {}))
    twin.load_state_dict(state)
    for a, b in zip(run(es, 3, seed=9), run(twin, 3, seed=9), strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(es.center, twin.center)


@pytest.mark.parametrize("name", NAMES)
def test_same_seeds_give_the_same_search(name):
    first = run(make(name), 5)
    second = run(make(name), 5)
    assert all(np.array_equal(a, b) for a, b in zip(first, second, strict=True))
    other = run(make(name), 5, seed=4)
    assert not all(np.array_equal(a, b) for a, b in zip(first, other, strict=True))


@pytest.mark.parametrize("name", NAMES)
def test_the_search_improves_a_sphere(name):
    es = make(name)
    start = sphere(es.center)
    run(es, 60)
    assert sphere(es.center) > start


@pytest.mark.parametrize("name", NAMES)
def test_resolved_options_are_complete_valid_settings(name):
    """``resolved`` names every option; a computed value is itself a valid setting, and the
    classmethod gives what an instance reports."""
    cls = get_strategy(name)
    es = make(name)
    assert list(es.resolved) == [o.name for o in cls.options]
    cls.resolve(es.resolved)  # raises if a computed value were out of its option's range
    assert cls.resolved_options(D, {}) == es.resolved


def test_resolved_values_are_the_ones_the_strategies_use():
    from evorobotpy3.strategies.cmaes import cma_constants
    from evorobotpy3.strategies.strategy import default_samplesize

    d = 50
    lam = default_samplesize(d)
    cma = CMAES(np.zeros(d), {"symmetric": 1, "cs": 0.3})
    used = cma.resolved
    assert used["samplesize"] == lam == 15 and used["mu"] == lam  # μ = half of 2λ
    assert used["cs"] == 0.3 and cma.opts["cs"] == 0.3  # a given value stays as given
    consts = cma_constants(d, cma.mueff, cma.opts)
    assert {k: used[k] for k in consts} == consts
    assert used["eigen_gap"] == cma.eigen_every
    snes = SNES(np.zeros(d)).resolved
    assert snes["eta_sigma"] == 1.0 / d and snes["samplesize"] == lam
    xnes = XNES(np.zeros(d), {"eta_B": 0.5}).resolved
    assert xnes["eta_sigma"] == 1.0 / d and xnes["eta_B"] == 0.5
    assert OpenAIES(np.zeros(d), {"samplesize": 0}).resolved["samplesize"] == lam
    assert OpenAIES(np.zeros(d)).resolved["samplesize"] == 20
    assert HillClimber(np.zeros(d)).resolved == HillClimber(np.zeros(d)).opts
def _opts(name: str) -> dict:
    return {"symmetric": 1} if name in ("CMA-ES", "sNES", "xNES") else {}


#: An option without an upper bound is tried at these values, the first one accepted.
UNBOUNDED = {int: (64,), float: (10.0, 1.0)}


def _largest_values(option) -> tuple:
    """The largest values ``option`` declares, largest first (see :data:`UNBOUNDED`)."""
    if option.choices is not None:
        return (max(option.choices) if option.type is not str else option.choices[-1],)
    if option.high is not None:
        if not option.high_open:
            return (option.high,)
        return (option.high - 1,) if option.type is int else (np.nextafter(option.high, 0),)
    return UNBOUNDED[option.type]


def largest_options(cls, d: int) -> dict:
    """Each option, in declaration order, at the largest value the strategy accepts together
    with the ones chosen before it (CMA-ES refuses c1 + cmu > 1, a μ above λ, ...)."""
    chosen: dict = {}
    for option in cls.options:
        for value in _largest_values(option):
            try:
                cls(np.zeros(d), {**chosen, option.name: value})
            except ConfigError:
                continue
            chosen[option.name] = value
            break
    return chosen


#: Options added after the paper's algorithms, at their non-default value: active CMA-ES
#: and the textbook NES rates.
LATER_OPTIONS = {"active": 1, "rates": "textbook"}


def later_variants(name: str) -> list[dict]:
    """Each option of :data:`LATER_OPTIONS` the strategy declares, alone and with
    ``symmetric = 1`` (mirrored pairs)."""
    declared = {o.name for o in get_strategy(name).options}
    variants = []
    for key, value in LATER_OPTIONS.items():
        if key in declared:
            variants.append({key: value})
            if "symmetric" in declared:
                variants.append({key: value, "symmetric": 1})
    return variants


def state_variants(name: str, d: int) -> list[dict]:
    """The option sets the declared state is checked under: the defaults, ``samplesize =
    0`` and ``symmetric = 1`` where the strategy declares them, the later options
    (:func:`later_variants`) and the largest values."""
    cls = get_strategy(name)
    declared = {o.name for o in cls.options}
    variants = [{}]
    variants += [{key: value} for key, value in (("samplesize", 0), ("symmetric", 1))
                 if key in declared]
    variants += later_variants(name)
    variants.append(largest_options(cls, d))
    return variants


def assert_declared_state_is_the_state(es, opts: dict) -> None:
    """The class's declaration (computed without building anything) is state_dict exactly."""
    cls, d = type(es), es.d
    state = es.state_dict()
    assert list(state) == list(cls.state_fields)
    assert cls.state_shapes(d, opts) == {k: v.shape for k, v in state.items()}
    assert {f.name: f.array_dtype for f in cls.state} == {k: v.dtype for k, v in state.items()}
    assert cls.state_nbytes(d, opts) == sum(v.nbytes for v in state.values())


@pytest.mark.parametrize("name", NAMES)
def test_declared_state_is_the_state_under_every_option_variant(name):
    """state_shapes and state_nbytes (the memory check's source) describe state_dict exactly,
    after construction and after generations, for every variant of state_variants."""
    cls = get_strategy(name)
    for d in (3, D, 50):
        for opts in state_variants(name, d):
            es = cls(np.linspace(-1.0, 1.0, d), opts)
            assert_declared_state_is_the_state(es, opts)
            with np.errstate(all="ignore"):
                run(es, 2)
            assert_declared_state_is_the_state(es, opts)
            es.ask(np.random.default_rng(0))  # the state of a pending ask
            assert_declared_state_is_the_state(es, opts)


def test_the_variants_reach_the_sizes_that_matter():
    """The matrix above covers what each size depends on: λ from samplesize = 0, 2λ
    candidates, a large population (and OpenAI-ES's automatic pair count, once declared
    from the raw samplesize)."""
    d = 50
    assert largest_options(CMAES, d)["samplesize"] == 64 and largest_options(CMAES, d)["mu"]
    assert largest_options(HillClimber, d)["popsize"] == 64
    assert OpenAIES.state_shapes(d, {"samplesize": 0})["_directions"] == (15, d)
    assert OpenAIES(np.zeros(d), {"samplesize": 0}).state_dict()["_directions"].shape == (15, d)
    assert state_variants("OpenAI-ES", d)[1] == {"samplesize": 0}
    assert state_variants("hillclimber", d)[1:] == [largest_options(HillClimber, d)]
    assert largest_options(CMAES, d)["active"] == 1
    assert largest_options(SNES, d)["rates"] == largest_options(XNES, d)["rates"] == "textbook"
    assert later_variants("CMA-ES") == [{"active": 1}, {"active": 1, "symmetric": 1}]
    assert later_variants("sNES") == [{"rates": "textbook"},
                                      {"rates": "textbook", "symmetric": 1}]
    assert later_variants("OpenAI-ES") == later_variants("hillclimber") == []


LATER = [(name, opts) for name in NAMES for opts in later_variants(name)]


@pytest.mark.parametrize(("name", "opts"), LATER)
def test_later_options_keep_the_contract(name, opts):
    """Active CMA-ES and the textbook NES rates, alone and with mirrored pairs: ask/tell
    shapes and seed indices, an exact state round trip, determinism, repeatable asks, valid
    resolved values and progress on the sphere."""
    cls = get_strategy(name)
    es = make(name, **opts)
    k = cls.evaluations_per_generation(D, opts)
    X = es.ask(np.random.default_rng(0))
    assert X.shape == (k, D) and len(es.seed_ids) == k
    if opts.get("symmetric"):
        assert np.array_equal(es.seed_ids[0::2], es.seed_ids[1::2])
        np.testing.assert_allclose(X[0::2] + X[1::2],
                                   np.broadcast_to(2 * es.center, X[0::2].shape), atol=1e-12)
    es.tell(np.array([sphere(x) for x in X]))
    run(es, 3)
    twin = make(name, **opts)
    twin.load_state_dict(es.state_dict())
    for a, b in zip(run(es, 3, seed=9), run(twin, 3, seed=9), strict=True):
        assert np.array_equal(a, b)
    assert all(np.array_equal(a, b) for a, b in zip(run(make(name, **opts), 4),
                                                    run(make(name, **opts), 4), strict=True))
    Y1, Y2 = es.ask(np.random.default_rng([5, 1])), es.ask(np.random.default_rng([5, 1]))
    assert np.array_equal(Y1, Y2)
    cls.resolve(es.resolved)
    fresh = make(name, **opts)
    start = sphere(fresh.center)
    run(fresh, 60)
    assert sphere(fresh.center) > start


@pytest.mark.parametrize(("name", "opts"), LATER)
def test_later_options_change_the_search(name, opts):
    """Each later option is used: its search differs from the same strategy without it."""
    base = {k: v for k, v in opts.items() if k not in LATER_OPTIONS}
    with_it, without = run(make(name, **opts), 4), run(make(name, **base), 4)
    assert not all(np.array_equal(a, b) for a, b in zip(with_it, without, strict=True))


def test_a_state_is_declared_once():
    """state_fields and state_checks follow from `state`; writing them by hand, or one field
    twice, is refused when the class is defined."""
    from evorobotpy3.strategies.strategy import THETA, StateField

    with pytest.raises(TypeError, match="declare `state`"):
        type("Handwritten", (OpenAIES,), {"state_fields": ("theta",)})
    with pytest.raises(TypeError, match="twice"):
        type("Twice", (OpenAIES,), {"state": (THETA, THETA)})
    with pytest.raises(TypeError, match="unknown checks"):
        type("Unknown", (OpenAIES,), {"state": (StateField("theta", ("d",), "odd"),)})
    assert CMAES.state_checks["sigma"] == "positive" and "asked" not in CMAES.state_checks


@pytest.mark.parametrize("name", NAMES)
def test_state_checks_refuse_impossible_values_naming_the_field(name):
    """Each declared check refuses a value that breaks it; nothing changes on refusal."""
    cls = get_strategy(name)
    es = make(name, **_opts(name))
    run(es, 2)
    state = es.state_dict()
    assert set(cls.state_checks) <= set(cls.state_fields) and cls.state_checks
    for field, check in cls.state_checks.items():
        breaking = {"finite": np.nan, "positive": -1.0, "nonnegative": -1,
                    "fitness": np.inf}[check]
        bad = np.array(state[field], copy=True)
        if bad.size == 0:
            continue
        bad.reshape(-1)[0] = breaking
        fresh = make(name, **_opts(name))
        before = fresh.state_dict()
        with pytest.raises(StateError) as info:
            fresh.load_state_dict({**state, field: bad})
        assert info.value.field == field
        after = fresh.state_dict()
        assert all(np.array_equal(before[k], after[k], equal_nan=True) for k in before)


@pytest.mark.parametrize("name", NAMES)
def test_state_of_another_dtype_shape_or_fields_is_refused(name):
    es = make(name, **_opts(name))
    run(es, 2)
    state = es.state_dict()
    floats = [k for k, v in state.items() if v.dtype == np.float64 and v.ndim]
    with pytest.raises(StateError, match="dtype float32, expected float64"):
        make(name, **_opts(name)).load_state_dict({**state, floats[0]:
                                                   state[floats[0]].astype(np.float32)})
    with pytest.raises(StateError, match="shape"):
        make(name, **_opts(name)).load_state_dict({**state, floats[0]: state[floats[0]][:1]})
    with pytest.raises(StateError, match="not a field"):
        make(name, **_opts(name)).load_state_dict({**state, "unexpected": np.zeros(1)})
    missing = dict(state)
    missing.pop(floats[0])
    with pytest.raises(StateError, match="missing"):
        make(name, **_opts(name)).load_state_dict(missing)


@pytest.mark.parametrize("name", NAMES)
def test_tell_counter_counts_the_tells(name):
    es = make(name)
    counter = type(es).tell_counter
    run(es, 3)
    if counter:
        assert int(es.state_dict()[counter]) == 3


@pytest.mark.parametrize("name", NAMES)
def test_asking_again_gives_the_same_candidates_and_state(name):
    """An ask changes nothing the next ask reads: a run stopped after an ask (a batch
    abandoned on a stop request) and resumed asks for the same candidates."""
    es = make(name, **_opts(name))
    run(es, 2)
    X = es.ask(np.random.default_rng([5, 2]))
    after_one = es.state_dict()
    Y = es.ask(np.random.default_rng([5, 2]))
    assert np.array_equal(X, Y)
    after_two = es.state_dict()
    assert all(np.array_equal(after_one[k], after_two[k], equal_nan=True) for k in after_one)


# ---------------------------------------------------------------------- the front door
def cost(x: np.ndarray) -> float:
    return float(np.sum((x - 0.5) ** 2))


@pytest.mark.parametrize("name", NAMES)
def test_a_number_in_place_of_the_options_is_the_step_size(name):
    cls = get_strategy(name)
    es = cls(np.full(D, 3.0), 0.25, seed=1)
    assert cls.step_option and es.opts[cls.step_option] == 0.25
    keyed = cls(np.full(D, 3.0), 0.25, **{o.name: o.default for o in cls.options
                                          if o.name != cls.step_option})
    assert keyed.opts == es.opts
    with pytest.raises(TypeError, match="given twice"):
        cls(np.zeros(D), {cls.step_option: 0.3}, **{cls.step_option: 0.3})
    with pytest.raises(TypeError, match="mapping"):
        cls(np.zeros(D), "0.3")
    with pytest.raises(ConfigError):
        cls(np.zeros(D), -1.0)


@pytest.mark.parametrize("name", NAMES)
def test_ask_without_a_generator_uses_the_seeded_own_one(name):
    a, b = make_seeded(name, 5), make_seeded(name, 5)
    first = a.ask()
    assert np.array_equal(first, b.ask())
    assert np.array_equal(first, make_seeded(name, None).ask(np.random.default_rng(5)))
    assert not np.array_equal(first, make_seeded(name, 6).ask())


def make_seeded(name: str, seed: int | None, **front) -> object:
    return get_strategy(name)(np.linspace(-1.0, 1.0, D), seed=seed, **front)


@pytest.mark.parametrize("name", NAMES)
def test_tell_with_the_candidates_and_costs_equals_tell_of_fitnesses(name):
    plain, front = make_seeded(name, 2), make_seeded(name, 2, minimize=True)
    for _ in range(4):
        X = plain.ask()
        Y = front.ask()
        assert np.array_equal(X, Y)
        plain.tell(np.array([sphere(x) for x in X]))
        front.tell(Y, [cost(y) for y in Y])           # costs, handed in unchanged
    assert all(np.array_equal(v, front.state_dict()[k]) for k, v in plain.state_dict().items())
    front.ask()
    with pytest.raises(ValueError, match="candidates of the last ask"):
        front.tell(np.zeros((3, D)), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("name", NAMES)
def test_optimize_stops_by_its_rules_and_reports_the_best_so_far(name):
    es = make_seeded(name, 4, minimize=True)
    seen = []
    result = es.optimize(cost, evaluations=300, callback=lambda s: seen.append(s.result.f))
    k = get_strategy(name).evaluations_per_generation(D, es.opts)
    assert 300 <= result.evaluations < 300 + k and result.generations == len(seen)
    assert result.f == min(seen) == cost(result.x) == result.fbest
    assert all(b <= a for a, b in zip(seen, seen[1:], strict=False))  # best so far
    assert es.stop(evaluations=300) == {"evaluations": 300.0}
    assert es.stop(target=result.f) == {"target": result.f} and es.stop() == {}
    again = make_seeded(name, 4, minimize=True).optimize(cost, generations=2)
    assert again.generations == 2
    with pytest.raises(ValueError, match="needs"):
        es.optimize(cost)
    maximising = make_seeded(name, 4)
    best = maximising.optimize(sphere, generations=3)
    assert best.f == max(sphere(x) for x in [best.x]) and maximising.stop(target=best.f)


@pytest.mark.parametrize("name", NAMES)
def test_convergence_is_a_pure_measure_of_the_distribution(name):
    """``convergence()`` (what the loop's restarts read): finite non-negative values, no
    change to the state or to the next ask; ``spread`` starts at the initial step size
    of a Gaussian ES and shrinks with it, the others give none (no restarts)."""
    es = make(name)
    measures = es.convergence()
    if name in ("CMA-ES", "sNES", "xNES"):
        assert measures["spread"] == pytest.approx(es.opts["sigma0"])
    else:
        assert measures == {}
    run(es, 5)
    before = es.state_dict()
    measures = es.convergence()
    assert all(np.isfinite(v) and v >= 0 for v in measures.values())
    after = es.state_dict()
    assert all(np.array_equal(before[k], after[k]) for k in before)
    if "condition" in measures:
        assert measures["condition"] >= 1.0
