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
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..options import ConfigError, Option, suggest

__all__ = ["STATE_CHECKS", "ForeignOption", "StateError", "Strategy", "default_samplesize",
           "resolve_options"]

#: What a declared state field may hold (:attr:`Strategy.state_checks`), and its wording.
STATE_CHECKS: dict[str, str] = {
    "finite": "finite (no NaN or infinity)",
    "positive": "finite and > 0",
    "nonnegative": "finite and >= 0",
    "fitness": "a fitness: finite, -inf (invalid) or NaN (not evaluated yet), never +inf",
}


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
    each with its default) and ``state_fields`` (the attributes that hold the whole mutable
    state, saved by :meth:`state_dict`).  They may declare ``state_checks`` (field → one of
    :data:`STATE_CHECKS`: what :meth:`load_state_dict` requires of the values, e.g. a
    positive step size), ``tell_counter`` (the field counting calls of :meth:`tell`, which
    the generation loop checks against its own count) and :meth:`state_shapes` (the
    shapes of the state for a dimension, from which the loop knows the memory a run needs
    before it allocates any of it).

    ``Strategy(x0, opts)`` starts the search at ``x0`` (a 1-D vector); ``opts`` maps option
    names to values and may be omitted: every option has a default.  ``self.opts`` holds the
    resolved values.

    After :meth:`ask`, :attr:`seed_ids` gives, for each candidate row, the index of the
    episode seed it must be evaluated with: the two members of a mirrored pair (symmetric
    sampling, OpenAI-ES) or a hill climber's parent and child share one index, so they meet
    the same episode; otherwise every row has its own.  The generation loop turns index
    ``i`` into the episode seed of candidate ``i`` of this generation.
    """

    name: ClassVar[str] = ""
    options: ClassVar[tuple[Option, ...]] = ()
    state_fields: ClassVar[tuple[str, ...]] = ()
    #: options of other algorithms this one does not use, when there is something to say
    #: about them (see :class:`ForeignOption`)
    foreign_options: ClassVar[Mapping[str, ForeignOption]] = {}
    state_checks: ClassVar[Mapping[str, str]] = {}
    tell_counter: ClassVar[str] = ""

    def __init__(self, x0: np.ndarray, opts: Mapping[str, Any] | None = None) -> None:
        self.x0 = np.array(x0, dtype=np.float64)
        if self.x0.ndim != 1 or self.x0.size == 0:
            raise ValueError("x0 must be a non-empty 1-D vector")
        self.d = int(self.x0.size)
        self.opts = resolve_options(self.name, self.options, opts)
        #: episode-seed index of each row of the last ask (see the class docstring)
        self.seed_ids = np.zeros(0, dtype=np.int64)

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
    def state_shapes(cls, d: int, opts: Mapping[str, Any] | None = None
                     ) -> dict[str, tuple[int, ...]] | None:
        """Shape of each array of the state (float64) at dimension ``d``, computed without
        building the strategy; None when not declared (no memory check is then made)."""
        return None

    @classmethod
    def state_nbytes(cls, d: int, opts: Mapping[str, Any] | None = None) -> int | None:
        """Bytes of the state at dimension ``d`` (from :meth:`state_shapes`), or None."""
        shapes = cls.state_shapes(d, opts)
        if shapes is None:
            return None
        return sum(8 * int(np.prod(shape, dtype=object)) for shape in shapes.values())

    @abstractmethod
    def ask(self, rng: np.random.Generator) -> np.ndarray:
        """The candidates of this generation, one per row (k × d, float64); sets seed_ids."""

    @abstractmethod
    def tell(self, fitness: np.ndarray) -> None:
        """Update the search distribution from the fitnesses (k,) of the last ask.

        Fitness is maximised; −inf marks a candidate whose evaluation was invalid (it is
        ranked last).  Raises ValueError for a wrong number of values."""

    @property
    @abstractmethod
    def center(self) -> np.ndarray:
        """The current solution (centroid or best parent); its mean |θ| is 'weightsize'."""

    def state_dict(self) -> dict[str, np.ndarray]:
        """Every piece of mutable state, as numpy arrays (safe for ``np.savez``)."""
        return {name: np.array(getattr(self, name), copy=True) for name in self.state_fields}

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by :meth:`state_dict` (exactly, bit for bit).

        Everything is checked before anything changes: every field present and no other,
        the dtype and shape of the current value (a float32 array is refused, never cast),
        the declared :attr:`state_checks` and :meth:`check_state`.  Raises
        :class:`StateError` naming the field."""
        missing = [n for n in self.state_fields if n not in state]
        if missing:
            raise StateError(missing[0], f"missing from the {self.name} state")
        extra = sorted(set(state) - set(self.state_fields))
        if extra:
            raise StateError(extra[0], f"not a field of the {self.name} state")
        values: dict[str, np.ndarray] = {}
        for name in self.state_fields:
            current = getattr(self, name)
            expected = np.asarray(current)
            value = np.asarray(state[name])
            if value.dtype != expected.dtype:
                raise StateError(name, f"dtype {value.dtype}, expected {expected.dtype}")
            if value.shape != expected.shape:
                raise StateError(name, f"shape {value.shape}, expected {expected.shape}")
            check = self.state_checks.get(name)
            if check is not None:
                bad = _violations(value, check)
                if bad.any():
                    desc = STATE_CHECKS[check]
                    if value.ndim == 0:
                        raise StateError(name, f"must be {desc}, found {value.item()!r}")
                    first = value[bad].ravel()[0].item()
                    raise StateError(name, f"must be {desc}; {int(bad.sum())} of its "
                                     f"{value.size} values are not (the first: {first!r})")
            values[name] = value
        self.check_state(values)
        for name, value in values.items():
            current = getattr(self, name)
            if isinstance(current, np.ndarray):
                setattr(self, name, np.array(value, copy=True))
            elif isinstance(current, bool | np.bool_):
                setattr(self, name, bool(value))
            elif isinstance(current, int | np.integer):
                setattr(self, name, int(value))
            elif isinstance(current, float | np.floating):
                setattr(self, name, float(value))
            else:
                setattr(self, name, np.array(value, copy=True))

    def check_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Relations between fields that a valid state keeps (the field checks passed);
        raise :class:`StateError` naming a field.  None by default."""
