"""The shape every optimiser shares: pure state plus ``ask``/``tell`` math.

A strategy never runs an episode, reads or writes a file, or prints.  The generation
loop (:mod:`evorobotpy3.evoalgo`) asks it for candidates, has them evaluated, and tells it
the fitnesses (always *maximised*).  All randomness comes from the generator the loop
passes to :meth:`Strategy.ask`, which is a pure function of (run seed, generation); with
:meth:`state_dict`/:meth:`load_state_dict` this makes resumed runs bit-identical.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from .options import Option

__all__ = ["Strategy", "default_samplesize"]


def default_samplesize(d: int) -> int:
    """λ = 4 + ⌊3 ln d⌋, the population size of the paper's Table 6 (Hansen's default)."""
    return 4 + int(np.floor(3.0 * np.log(d)))


class Strategy(ABC):
    """Base class of all optimisers.

    Subclasses set ``name`` (the ``algo =`` value), ``options`` (their ``[ALGO]``
    options) and ``state_fields`` (attribute names that hold the whole mutable state,
    saved by :meth:`state_dict`).  After :meth:`ask`, :attr:`seed_ids` gives for each
    candidate the index of the episode seed it must be evaluated with: members of a
    symmetric pair share one index.
    """

    name: ClassVar[str] = ""
    options: ClassVar[tuple[Option, ...]] = ()
    state_fields: ClassVar[tuple[str, ...]] = ()

    def __init__(self, x0: np.ndarray, opts: Mapping[str, Any]) -> None:
        self.x0 = np.array(x0, dtype=np.float64)
        if self.x0.ndim != 1 or self.x0.size == 0:
            raise ValueError("x0 must be a non-empty 1-D vector")
        self.d = int(self.x0.size)
        self.opts = dict(opts)
        self.seed_ids = np.zeros(0, dtype=np.int64)

    @classmethod
    def evaluations_per_generation(cls, d: int, opts: Mapping[str, Any]) -> int:
        """Number of candidates one ``ask`` returns, for ``--info``."""
        raise NotImplementedError

    @abstractmethod
    def ask(self, rng: np.random.Generator) -> np.ndarray:
        """Return the candidates of this generation, one per row (k × d, float64)."""

    @abstractmethod
    def tell(self, fitness: np.ndarray) -> None:
        """Update the search distribution from the fitnesses (k,) of the last ask."""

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
