"""Restarts with an increasing population (IPOP), an option of the generation loop.

Auger and Hansen (CEC 2005) restart CMA-ES whenever it has converged, from a new initial
point and with the population multiplied by 2, until the budget is spent; a larger
population smooths a multimodal landscape (Rastrigin) at the price of slower progress.
Here it is a rule of the loop, so it serves every strategy with a population size and a
measure of its spread (:meth:`Strategy.convergence`): CMA-ES, sNES and xNES.

The search of restart r (0 = the first one) starts at the task's initial genome drawn
from :func:`evorobotpy3.seeds.restart_seed` (r ≥ 1; the run's own initial genome for
r = 0) with ``samplesize`` λ_r = round(λ_0 · popfactor^r), the other options as given.  It
has converged, after a generation, when

* ``tolfun``: the best fitness of each of its last 10 + ⌈30 d / λ_r⌉ generations and every
  finite fitness of the latest lie within ``tolfun`` (the window must be full);
* ``tolx``: its ``spread`` has fallen below ``tolx`` times its spread at the start (σ0 for
  each of the three); or
* ``condition``: the covariance's condition number exceeds :data:`MAX_CONDITION` (CMA-ES).

A.&H.'s NoEffectAxis and NoEffectCoord rules are not used: tolx and the condition limit
end the same degenerate searches a few generations later.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import LOOP_OPTIONS, not_restartable
from ..options import ConfigError
from ..strategies.strategy import Strategy

__all__ = ["MAX_CONDITION", "MAX_POPULATION", "RestartRule"]

#: A covariance matrix with a larger condition number ends the search (A.&H.'s 1e14).
MAX_CONDITION = 1e14
#: The largest population :meth:`RestartRule.population` gives (far beyond any memory).
MAX_POPULATION = 2.0**62


#: The declared default of each option of the rule (config.LOOP_OPTIONS).
_DEFAULTS = {opt.name: opt.default for opt in LOOP_OPTIONS}


@dataclass(frozen=True)
class RestartRule:
    """The ``restarts``, ``popfactor``, ``tolfun`` and ``tolx`` options of ``[ALGO]``
    (defaults: the options' declared ones)."""

    restarts: int = _DEFAULTS["restarts"]
    popfactor: float = _DEFAULTS["popfactor"]
    tolfun: float = _DEFAULTS["tolfun"]
    tolx: float = _DEFAULTS["tolx"]

    @classmethod
    def from_options(cls, algo_opts: Mapping[str, Any]) -> RestartRule:
        """The rule of resolved ``[ALGO]`` values (an option missing takes its default)."""
        given = {**_DEFAULTS, **algo_opts}
        return cls(int(given["restarts"]), float(given["popfactor"]), float(given["tolfun"]),
                   float(given["tolx"]))

    @property
    def enabled(self) -> bool:
        return self.restarts > 0

    def check(self, strategy: Strategy, path: str | None = None) -> None:
        """ConfigError unless ``strategy`` (the first search) can be restarted: it has a
        ``samplesize`` option and measures its spread (loading a file checks the class
        already; this catches an experiment built by hand)."""
        if not strategy.restartable() or "spread" not in strategy.convergence():
            raise ConfigError(not_restartable(strategy.name), path, "ALGO", "restarts")

    def population(self, lam0: int, restart: int) -> int:
        """λ of restart ``restart`` (0 = the first search, λ_0); a population beyond any
        memory saturates at 2^62, which the memory check before the run refuses."""
        try:
            lam = lam0 * self.popfactor ** restart
        except OverflowError:
            lam = math.inf
        return max(2, int(round(min(lam, MAX_POPULATION))))

    @staticmethod
    def window(d: int, lam: int) -> int:
        """Generations of best fitnesses the ``tolfun`` test looks back on."""
        return 10 + math.ceil(30 * d / lam)

    def reasons(self, history: np.ndarray, fitness: np.ndarray, convergence: Mapping[str, float],
                spread0: float, window: int) -> list[str]:
        """The rules the search meets after a generation (empty: go on).  ``history``
        holds its best fitness of each generation so far (the latest last), ``fitness``
        the latest generation's, ``spread0`` its spread at the start."""
        met = []
        if len(history) >= window:
            values = np.concatenate([history[-window:], fitness])
            values = values[np.isfinite(values)]
            if values.size and float(np.ptp(values)) <= self.tolfun:
                met.append("tolfun")
        if convergence.get("spread", math.inf) < self.tolx * spread0:
            met.append("tolx")
        if convergence.get("condition", 0.0) > MAX_CONDITION:
            met.append("condition")
        return met
