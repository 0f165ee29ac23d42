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

__all__ = ["ForeignOption", "Strategy", "default_samplesize", "resolve_options"]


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
    state, saved by :meth:`state_dict`).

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
        """Restore a state saved by :meth:`state_dict` (exactly, bit for bit)."""
        missing = [n for n in self.state_fields if n not in state]
        if missing:
            raise ValueError(f"{self.name} state is missing {', '.join(missing)}")
        for name in self.state_fields:
            current = getattr(self, name)
            value = np.array(state[name], copy=True)
            if isinstance(current, np.ndarray):
                if value.shape != current.shape:
                    raise ValueError(f"{self.name} state '{name}' has shape {value.shape}, "
                                     f"expected {current.shape}")
                setattr(self, name, value.astype(current.dtype, copy=False))
            elif isinstance(current, bool | np.bool_):
                setattr(self, name, bool(value))
            elif isinstance(current, int | np.integer):
                setattr(self, name, int(value))
            elif isinstance(current, float | np.floating):
                setattr(self, name, float(value))
            else:
                setattr(self, name, value)
