"""The shape every optimiser shares: pure state plus ``ask``/``tell`` math.

A strategy never runs an episode, reads or writes a file, or prints.  The generation loop
(:mod:`evorobotpy3.runtime.evoalgo`) asks it for candidates, has them evaluated, and tells it
the fitnesses, which are always **maximised**.  All randomness comes from the generator
passed to :meth:`Strategy.ask`; the loop derives it from (run seed, generation), which with
:meth:`Strategy.state_dict`/:meth:`Strategy.load_state_dict` makes resumed runs bit-identical.

Driving a strategy by hand::

    es = CMAES(x0)                  # documented defaults; or CMAES(x0, {"symmetric": 1})
    for gen in range(100):
        X = es.ask(np.random.default_rng([seed, gen]))     # k × d candidates
        es.tell(np.array([f(x) for x in X]))                # one fitness per row, higher is better
    es.center                                    # the current solution

The front door for pycma and evosax habits is the same object: ``CMAES(x0, 0.5)`` (a number
in place of the options is the initial step size, :attr:`Strategy.step_option`), keyword
options (``CMAES(x0, 0.5, symmetric=1)``), ``seed=`` for the strategy's own generator, used
by ``ask()`` without an argument, ``minimize=True`` to hand in costs unchanged, ``tell(X, f)``
as well as ``tell(f)``, :meth:`Strategy.optimize` with a budget and stopping rules,
:meth:`Strategy.stop` and :attr:`Strategy.result` (best x and f so far, evaluations,
generations).  These conveniences are not part of the state a run saves: the generation
loop passes its own generator and maximises.
"""

from __future__ import annotations

import functools
import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..options import ConfigError, Option, suggest

__all__ = ["IDENTITY", "STATE_CHECKS", "THETA", "ForeignOption", "Result", "StateError",
           "StateField", "Strategy", "default_samplesize", "resolve_options"]

#: What a declared state field may hold (:attr:`Strategy.state_checks`), and its wording.
STATE_CHECKS: dict[str, str] = {
    "finite": "finite (no NaN or infinity)",
    "positive": "finite and > 0",
    "nonnegative": "finite and >= 0",
    "fitness": "a fitness: finite, -inf (invalid) or NaN (not evaluated yet), never +inf",
}


#: ``init`` of a square matrix field that starts as the identity (:class:`StateField`).
IDENTITY = "identity"

#: Scalar type of a field → the dtype of its array in :meth:`Strategy.state_dict`.
_DTYPES: dict[type, np.dtype] = {float: np.dtype(np.float64), int: np.dtype(np.int64),
                                 bool: np.dtype(np.bool_)}


@dataclass(frozen=True)
class StateField:
    """One entry of a strategy's state, declared once (:attr:`Strategy.state`): the
    allocation, :meth:`Strategy.state_dict`, the checks of :meth:`Strategy.load_state_dict`
    and the memory estimate :meth:`Strategy.state_nbytes` all follow from it.

    ``shape`` lists the dimensions, each an int or a name of
    :meth:`Strategy.state_dimensions` (``"d"``, ``"lam"``, ...); ``()`` is a scalar, held
    as a Python ``dtype`` (``float``, ``int`` or ``bool``), and an array holds that dtype
    as float64, int64 or bool.  ``check`` is a key of :data:`STATE_CHECKS` (or None).
    ``init`` is the value before the first ask: a number for every entry, :data:`IDENTITY`,
    or a function of the strategy (options resolved, ``x0`` set) whose value is broadcast
    to the shape, e.g. ``lambda es: es.x0``.
    """

    name: str
    shape: tuple[int | str, ...] = ()
    check: str | None = None
    dtype: type = float
    init: Any = 0.0

    @property
    def array_dtype(self) -> np.dtype:
        """The dtype of this field in :meth:`Strategy.state_dict`."""
        return _DTYPES[self.dtype]

    def shape_for(self, dimensions: Mapping[str, int]) -> tuple[int, ...]:
        """The shape for the sizes of :meth:`Strategy.state_dimensions`."""
        return tuple(int(dimensions[n]) if isinstance(n, str) else int(n) for n in self.shape)

    def nbytes(self, dimensions: Mapping[str, int]) -> int:
        """Bytes of this field's array for ``dimensions`` (Python ints: no overflow)."""
        count = 1
        for n in self.shape_for(dimensions):
            count *= n
        return count * self.array_dtype.itemsize

    def allocate(self, strategy: Strategy, dimensions: Mapping[str, int]) -> Any:
        """The initial value (see the class docstring) for ``strategy``."""
        shape = self.shape_for(dimensions)
        if self.init is IDENTITY:
            if len(shape) != 2 or shape[0] != shape[1]:
                raise TypeError(f"state field {self.name}: the identity needs a square shape, "
                                f"not {shape}")
            return np.eye(shape[0], dtype=self.array_dtype)
        fill = self.init(strategy) if callable(self.init) else self.init
        if not shape:
            return self.dtype(fill)
        return np.full(shape, fill, dtype=self.array_dtype)


#: The centre θ of a search distribution, starting at x0 (CMA-ES, sNES, xNES, OpenAI-ES).
THETA = StateField("theta", ("d",), "finite", init=lambda es: es.x0)


class StateError(ValueError):
    """A state that cannot be restored; ``field`` names the entry and ``reason`` says why."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"state '{field}': {reason}")


def _violations(values: np.ndarray, check: str) -> np.ndarray:
    """Mask of the entries of ``values`` that break ``check`` (a key of STATE_CHECKS)."""
    if values.dtype.kind == "b":
        return np.zeros(values.shape, dtype=bool)
    if check == "fitness":
        return values == np.inf
    bad = ~np.isfinite(values)
    if check == "positive":
        bad |= ~(values > 0)
    elif check == "nonnegative":
        bad |= ~(values >= 0)
    return bad


def default_samplesize(d: int) -> int:
    """λ = 4 + ⌊3 ln d⌋, the population size of the paper's Table 6 (Hansen's default)."""
    return 4 + int(np.floor(3.0 * np.log(d)))


def resolve_options(algo: str, options: Sequence[Option],
                    opts: Mapping[str, Any] | None) -> dict[str, Any]:
    """Every declared option of ``algo``: its given value (validated) or its default.

    A key that is not declared raises ConfigError naming it and the accepted ones; a value
    of the wrong type or out of range raises ConfigError naming the option.  Text values
    (as read from an .ini file) are parsed.
    """
    given = dict(opts or {})
    declared = {opt.name: opt for opt in options}
    unknown = [key for key in given if key not in declared]
    if unknown:
        key = unknown[0]
        accepted = ", ".join(declared) or "no options"
        raise ConfigError(f"unknown option of {algo}{suggest(key, declared)}; accepted: "
                          f"{accepted}", section="ALGO", option=key)
    resolved: dict[str, Any] = {}
    for opt in options:
        value = given.get(opt.name, opt.default)
        try:
            if isinstance(value, str) and opt.type in (int, float):
                value = opt.parse(value)
            elif opt.type is int:
                if isinstance(value, float) and not value.is_integer():
                    raise TypeError(value)
                value = int(value)
            elif opt.type is float:
                value = float(value)
            opt.validate(value)
        except ConfigError as error:
            raise error.located(section="ALGO") from None
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"expected {opt.describe_allowed()}, got {value!r}",
                              section="ALGO", option=opt.name) from None
        resolved[opt.name] = value
    return resolved


@dataclass(frozen=True)
class Result:
    """What the front door has seen so far (:attr:`Strategy.result`): the best candidate
    told (``x``) and its value ``f`` as it was handed in (a cost with ``minimize=True``,
    else a fitness), the evaluations and generations told, and the current centre."""

    x: np.ndarray | None
    f: float
    evaluations: int
    generations: int
    center: np.ndarray

    @property
    def xbest(self) -> np.ndarray | None:  # pycma's name
        return self.x

    @property
    def fbest(self) -> float:  # pycma's name
        return self.f


def _front_ask(method: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
    """``ask(rng=None)``: the strategy's own generator when none is given; the candidates
    are remembered for ``tell(X, f)``."""

    @functools.wraps(method)
    def ask(self: Strategy, rng: np.random.Generator | None = None) -> np.ndarray:
        X = method(self, self.rng if rng is None else rng)
        self._asked = X
        return X

    return ask


def _front_tell(method: Callable[..., None]) -> Callable[..., None]:
    """``tell(f)`` or ``tell(X, f)``; costs negated with ``minimize=True``; the best so far,
    evaluations and generations recorded for :attr:`Strategy.result`."""

    @functools.wraps(method)
    def tell(self: Strategy, *args: Any) -> None:
        if len(args) == 2:
            X, values = args
            asked = getattr(self, "_asked", None)
            if asked is None or np.shape(X) != asked.shape or not np.array_equal(X, asked):
                raise ValueError(f"{self.name}.tell(X, f): X must be the candidates of the "
                                 "last ask (the update uses its own samples); tell(f) takes "
                                 "the values alone")
        elif len(args) == 1:
            values = args[0]
        else:
            raise TypeError(f"{self.name}.tell takes (f) or (X, f), got {len(args)} "
                            "arguments")
        given = np.asarray(values, dtype=np.float64).ravel()
        fitness = -given if self.minimize else given
        method(self, fitness)
        asked = getattr(self, "_asked", None)
        self._evaluations += given.size
        self._generations += 1
        if asked is not None and len(asked) == given.size and given.size:
            finite = np.where(np.isnan(fitness), -np.inf, fitness)
            k = int(np.argmax(finite))
            if finite[k] > self._best_fitness:
                self._best_fitness = float(finite[k])
                self._best_x = np.array(asked[k], copy=True)
        self._asked = None

    return tell


@dataclass(frozen=True)
class ForeignOption:
    """How a strategy treats an ``[ALGO]`` option that other algorithms declare and it does
    not (so that flipping ``algo =`` in a file is enough).

    ``note`` says why the option is not used (shown by ``--info``); ``accepts`` lists the
    values the strategy can run with (``None``: any value the owners allow).  A value
    outside ``accepts`` is an error naming the option's algorithms.  Options of other
    algorithms a strategy does not list are accepted with any value and not used.
    """

    note: str
    accepts: tuple[Any, ...] | None = None


class Strategy(ABC):
    """Base class of all optimisers.

    Subclasses set ``name`` (the ``algo =`` value), ``options`` (their ``[ALGO]`` options,
    each with its default) and ``state``: one :class:`StateField` per attribute of the
    whole mutable state (name, shape, dtype, check, initial value), written once.  The base
    class allocates the fields from it, saves them in :meth:`state_dict` and checks them in
    :meth:`load_state_dict`; ``state_fields`` (the names) and ``state_checks`` (field →
    one of :data:`STATE_CHECKS`) are derived from it, and so are :meth:`state_shapes` and
    :meth:`state_nbytes`, from which the loop knows the memory a run needs before it
    allocates any of it.  A shape is written in the sizes of :meth:`state_dimensions`,
    which a subclass extends (λ, the population).  ``tell_counter`` may name the field
    counting calls of :meth:`tell`, which the generation loop checks against its own count.

    ``Strategy(x0, opts)`` starts the search at ``x0`` (a 1-D vector); ``opts`` maps option
    names to values and may be omitted: every option has a default.  ``self.opts`` holds the
    resolved values, ``self.dimensions`` the sizes of the state.

    After :meth:`ask`, :attr:`seed_ids` gives, for each candidate row, the index of the
    episode seed it must be evaluated with: the two members of a mirrored pair (symmetric
    sampling, OpenAI-ES) or a hill climber's parent and child share one index, so they meet
    the same episode; otherwise every row has its own.  The generation loop turns index
    ``i`` into the episode seed of candidate ``i`` of this generation.
    """

    name: ClassVar[str] = ""
    options: ClassVar[tuple[Option, ...]] = ()
    #: the whole mutable state, one declaration per field, in state_dict order
    state: ClassVar[tuple[StateField, ...]] = ()
    #: derived from ``state``: the field names, and field → check
    state_fields: ClassVar[tuple[str, ...]] = ()
    state_checks: ClassVar[Mapping[str, str]] = {}
    #: options of other algorithms this one does not use, when there is something to say
    #: about them (see :class:`ForeignOption`)
    foreign_options: ClassVar[Mapping[str, ForeignOption]] = {}
    tell_counter: ClassVar[str] = ""
    #: the option a number given in place of the options sets: ``CMAES(x0, 0.5)``
    step_option: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        for name, wrap in (("ask", _front_ask), ("tell", _front_tell)):
            method = cls.__dict__.get(name)
            if method is not None and not getattr(method, "__isabstractmethod__", False):
                setattr(cls, name, wrap(method))
        written = [k for k in ("state_fields", "state_checks") if k in cls.__dict__]
        if written:
            raise TypeError(f"{cls.__name__}: declare `state` (StateField entries); "
                            f"{' and '.join(written)} follow from it")
        names = [f.name for f in cls.state]
        twice = sorted({n for n in names if names.count(n) > 1})
        unknown = [f.check for f in cls.state if f.check is not None
                   and f.check not in STATE_CHECKS]
        if twice or unknown or (cls.tell_counter and cls.tell_counter not in names):
            raise TypeError(f"{cls.__name__}.state: fields declared twice {twice}, unknown "
                            f"checks {unknown}, or tell_counter {cls.tell_counter!r} not a "
                            "field")
        cls.state_fields = tuple(names)
        cls.state_checks = {f.name: f.check for f in cls.state if f.check is not None}

    def __init__(self, x0: np.ndarray, opts: Mapping[str, Any] | float | None = None, *,
                 seed: int | None = None, minimize: bool = False, **options: Any) -> None:
        self.x0 = np.array(x0, dtype=np.float64)
        if self.x0.ndim != 1 or self.x0.size == 0:
            raise ValueError("x0 must be a non-empty 1-D vector")
        self.d = int(self.x0.size)
        self.opts = resolve_options(self.name, self.options, self._given_options(opts, options))
        #: the generator ``ask()`` uses when given none (reproducible with ``seed=``)
        self.rng = np.random.default_rng(seed)
        #: ``tell`` takes costs, to be minimised, instead of fitnesses
        self.minimize = bool(minimize)
        self._asked: np.ndarray | None = None
        self._evaluations = 0
        self._generations = 0
        self._best_fitness = -math.inf
        self._best_x: np.ndarray | None = None
        #: the sizes the state's shapes are written in (see :meth:`state_dimensions`)
        self.dimensions = self.state_dimensions(self.d, self.opts)
        for field in self.state:
            setattr(self, field.name, field.allocate(self, self.dimensions))
        #: episode-seed index of each row of the last ask (see the class docstring)
        self.seed_ids = np.zeros(0, dtype=np.int64)

    @classmethod
    def _given_options(cls, opts: Mapping[str, Any] | float | None,
                       keywords: Mapping[str, Any]) -> dict[str, Any]:
        """The options as a mapping: a number stands for :attr:`step_option`; keyword
        options are added (a key given twice is an error)."""
        if isinstance(opts, numbers.Real) and not isinstance(opts, bool):
            if not cls.step_option:
                raise TypeError(f"{cls.name} has no step size to set from a number; give its "
                                "options as a mapping or keywords")
            given: dict[str, Any] = {cls.step_option: float(opts)}
        elif opts is None or isinstance(opts, Mapping):
            given = dict(opts or {})
        else:
            raise TypeError(f"{cls.name}: options must be a mapping, keywords or a step size "
                            f"(a number), not {type(opts).__name__}")
        twice = sorted(set(given) & set(keywords))
        if twice:
            raise TypeError(f"{cls.name}: option {twice[0]} given twice")
        return {**given, **keywords}

    # ---------------------------------------------------------------- the front door
    @property
    def result(self) -> Result:
        """Best candidate told so far and its value as handed in (a cost with
        ``minimize=True``), evaluations and generations told, the current centre."""
        f = self._best_fitness
        shown = -f if self.minimize else f
        return Result(None if self._best_x is None else self._best_x.copy(), shown,
                      self._evaluations, self._generations, np.array(self.center, copy=True))

    def stop(self, evaluations: int | None = None, generations: int | None = None,
             target: float | None = None) -> dict[str, float]:
        """The stopping rules met, as {rule: its value} (empty: go on, as pycma's
        ``stop()``): ``evaluations`` or ``generations`` told, or a best value at least as
        good as ``target`` (a cost at or below it with ``minimize=True``, else a fitness at
        or above it)."""
        met: dict[str, float] = {}
        if evaluations is not None and self._evaluations >= evaluations:
            met["evaluations"] = float(evaluations)
        if generations is not None and self._generations >= generations:
            met["generations"] = float(generations)
        best = self.result.f
        if target is not None and self._best_x is not None and (
                best <= target if self.minimize else best >= target):
            met["target"] = float(target)
        return met

    def optimize(self, f: Callable[[np.ndarray], float], evaluations: int | None = None,
                 generations: int | None = None, target: float | None = None,
                 callback: Callable[[Strategy], Any] | None = None) -> Result:
        """Ask, evaluate ``f`` on each candidate, tell, until a rule of :meth:`stop` is met
        (``evaluations`` counts calls of ``f`` and may end past the budget by less than a
        generation); ``callback(self)`` after each generation.  At least one rule is
        needed.  Returns :attr:`result`."""
        if evaluations is None and generations is None and target is None:
            raise ValueError("optimize needs evaluations=, generations= or target=")
        while not self.stop(evaluations, generations, target):
            X = self.ask()
            self.tell(X, [float(f(x)) for x in X])
            if callback is not None:
                callback(self)
        return self.result

    @classmethod
    def revision(cls, opts: Mapping[str, Any]) -> int:
        """How often the numbers of runs with the resolved options ``opts`` changed since
        their first release (0: never).  A non-zero value enters the run's settings
        (``[ALGO] revision``), so a checkpoint made before the change is not resumed under
        the new rule."""
        return 0

    @classmethod
    def resolve(cls, opts: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The resolved options (defaults filled in, values validated); raises ConfigError."""
        return resolve_options(cls.name, cls.options, opts)

    @property
    def resolved(self) -> dict[str, Any]:
        """Every option with the value this strategy actually uses: an automatic setting
        (``samplesize = 0``, a rate of 0, CMA-ES's -1 constants) replaced by the number
        computed for this dimension, the others as given.  Subclasses report what they
        computed in :meth:`_computed_options`, read from the attributes they use."""
        return {**self.opts, **self._computed_options()}

    def _computed_options(self) -> dict[str, Any]:
        """Option name → the value used, for the options whose value is computed."""
        return {}

    @classmethod
    def resolved_options(cls, d: int, opts: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """:attr:`resolved` of a strategy for a problem of dimension ``d`` (one is built
        around the origin, so every value comes from the code that uses it)."""
        return cls(np.zeros(int(d)), opts).resolved

    @classmethod
    @abstractmethod
    def evaluations_per_generation(cls, d: int, opts: Mapping[str, Any] | None = None) -> int:
        """Number of candidates one ``ask`` returns for a problem of dimension ``d``."""

    @classmethod
    def state_dimensions(cls, d: int, opts: Mapping[str, Any]) -> dict[str, int]:
        """The sizes the shapes of :attr:`state` are written in, for dimension ``d`` and the
        resolved options ``opts``: ``d`` itself, plus what a subclass adds (its λ, its
        population).  Allocation and the memory estimate both read them."""
        return {"d": int(d)}

    @classmethod
    def state_shapes(cls, d: int, opts: Mapping[str, Any] | None = None
                     ) -> dict[str, tuple[int, ...]]:
        """Shape of each field of the state at dimension ``d``, computed without building
        the strategy (nothing is allocated)."""
        dimensions = cls.state_dimensions(d, cls.resolve(opts))
        return {f.name: f.shape_for(dimensions) for f in cls.state}

    @classmethod
    def state_nbytes(cls, d: int, opts: Mapping[str, Any] | None = None) -> int:
        """Bytes of :meth:`state_dict` at dimension ``d``, computed without building it."""
        dimensions = cls.state_dimensions(d, cls.resolve(opts))
        return sum(f.nbytes(dimensions) for f in cls.state)

    @abstractmethod
    def ask(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """The candidates of this generation, one per row (k × d, float64); sets seed_ids.

        Without ``rng``, the strategy's own generator (:attr:`rng`, seeded by ``seed=``)."""

    @abstractmethod
    def tell(self, fitness: np.ndarray) -> None:
        """Update the search distribution from the fitnesses (k,) of the last ask.

        Fitness is maximised (``minimize=True``: costs, minimised); −inf marks a candidate
        whose evaluation was invalid (it is ranked last).  ``tell(X, f)`` is accepted with
        the candidates of the last ask.  Raises ValueError for a wrong number of values."""

    @property
    @abstractmethod
    def center(self) -> np.ndarray:
        """The current solution (centroid or best parent); its mean |θ| is 'weightsize'."""

    @classmethod
    def restartable(cls) -> bool:
        """Whether the loop's restarts (``[ALGO] restarts``) can apply: the strategy has a
        ``samplesize`` option (the population a restart enlarges) and measures its
        ``spread`` (:meth:`convergence`)."""
        return (cls.convergence is not Strategy.convergence
                and any(opt.name == "samplesize" for opt in cls.options))

    def convergence(self) -> dict[str, float]:
        """How far the search distribution has contracted, for the loop's restarts (IPOP,
        :mod:`evorobotpy3.runtime.restarts`): ``spread``, the largest standard deviation
        of one coordinate of the next candidates, and, for a strategy that adapts a full
        covariance and knows its eigenvalues, ``condition``, its condition number.  Empty
        (the default): the strategy cannot be restarted by that rule."""
        return {}

    def state_dict(self) -> dict[str, np.ndarray]:
        """Every piece of mutable state, as numpy arrays (safe for ``np.savez``)."""
        return {name: np.array(getattr(self, name), copy=True) for name in self.state_fields}

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by :meth:`state_dict` (exactly, bit for bit).

        Everything is checked before anything changes: every field present and no other,
        the declared dtype and shape (a float32 array is refused, never cast), the declared
        check and :meth:`check_state`.  Raises :class:`StateError` naming the field."""
        missing = [n for n in self.state_fields if n not in state]
        if missing:
            raise StateError(missing[0], f"missing from the {self.name} state")
        extra = sorted(set(state) - set(self.state_fields))
        if extra:
            raise StateError(extra[0], f"not a field of the {self.name} state")
        values: dict[str, np.ndarray] = {}
        for field in self.state:
            name = field.name
            value = np.asarray(state[name])
            if value.dtype != field.array_dtype:
                raise StateError(name, f"dtype {value.dtype}, expected {field.array_dtype}")
            shape = field.shape_for(self.dimensions)
            if value.shape != shape:
                raise StateError(name, f"shape {value.shape}, expected {shape}")
            if field.check is not None:
                bad = _violations(value, field.check)
                if bad.any():
                    desc = STATE_CHECKS[field.check]
                    if value.ndim == 0:
                        raise StateError(name, f"must be {desc}, found {value.item()!r}")
                    first = value[bad].ravel()[0].item()
                    raise StateError(name, f"must be {desc}; {int(bad.sum())} of its "
                                     f"{value.size} values are not (the first: {first!r})")
            values[name] = value
        self.check_state(values)
        for field in self.state:
            value = values[field.name]
            setattr(self, field.name, field.dtype(value) if not field.shape
                    else np.array(value, copy=True))

    def check_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Relations between fields that a valid state keeps (the field checks passed);
        raise :class:`StateError` naming a field.  None by default."""
