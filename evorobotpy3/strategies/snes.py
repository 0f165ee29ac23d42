"""sNES: separable natural evolution strategy with symmetric sampling and weight decay.

Paper Algorithm A2; Schaul, Glasmachers & Schmidhuber (GECCO 2011) and Wierstra et al.
(JMLR 15, 2014, Algorithm 6).  The search distribution is N(θ, diag(σ²)).  O(dλ) per
generation.

Update rule, one generation (fitness maximised)::

    s_j ~ N(0, I)                                                   (j = 1..λ)
    plain:     candidates θ + σ ⊙ s_j, utilities u_j;  a_j = b_j = u_j
    symmetric: candidates θ + σ ⊙ s_j and θ − σ ⊙ s_j (rows 2j, 2j+1), utilities of the
               2λ ranks;  a_j = u(+s_j) − u(−s_j),  b_j = u(+s_j) + u(−s_j)
    ∇θ = Σ a_j s_j,   ∇σ = Σ b_j (s_j² − 1)
    θ ← θ + η_θ σ ⊙ ∇θ
    σ ← σ ⊙ exp(½ η_σ ∇σ)
    wdecay = 1: θ ← θ − η_θ·0.005·θ          (Algorithm A2 lines 15–16)

The symmetric fold is exactly the plain rule applied to the 2λ population with directions
±s_j, since (−s)² = s².  Defaults (Table 6): σ_i = 1, η_θ = 1, η_σ = min(1/d, 0.25) (the
textbook value would be (3 + ln d)/(5√d)), and the linear utilities over the best half
whose rank increment is 1/(λ/2) (Table 6 "StepSize"); ``utilities = nes`` selects the
textbook shaping with the −1/λ baseline.  Unlike the paper's own implementation, the
centre step is scaled by σ, as in the paper's Algorithm A2 and the textbook.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .esbase import ASKED, DIRECTIONS, NaturalES
from .esoptions import (
    ETA_THETA,
    VARIANT_OPTIONS,
    nes_rate,
    positive_rate,
    rates_option,
    utilities_option,
)
from .sampling import gaussian_directions
from .strategy import THETA, StateField

__all__ = ["SNES"]


class SNES(NaturalES):
    """Separable NES; state: centre ``theta``, per-coordinate ``sigma``, pending directions."""

    name = "sNES"
    step_option = "sigma0"
    options = (
        *VARIANT_OPTIONS,
        positive_rate("sigma0", 1.0, "initial σ_i of every coordinate (Table 6)"),
        ETA_THETA,
        nes_rate("eta_sigma", "learning rate η_σ of the standard deviations"),
        utilities_option("linear", "Table 6"),
        rates_option("η_σ = (3 + ln d)/(5√d)",
                     "; the textbook sNES also takes utilities = nes"),
    )
    state = (THETA,
             StateField("sigma", ("d",), "positive", init=lambda es: es.opts["sigma0"]),
             DIRECTIONS, ASKED)

    @staticmethod
    def textbook_eta_sigma(d: int) -> float:
        """(3 + ln d)/(5√d) (Wierstra et al. 2014, Table 1, SNES)."""
        return (3.0 + math.log(d)) / (5.0 * math.sqrt(d))

    def __init__(self, x0: np.ndarray, opts: Mapping[str, Any] | float | None = None,
                 **front: Any) -> None:
        super().__init__(x0, opts, **front)
        #: scratch space for the squared directions of tell (not state: rewritten each time)
        self._squares: np.ndarray | None = None

    def convergence(self) -> dict[str, float]:
        """``spread`` = max σ_i."""
        return {"spread": float(np.max(self.sigma))}

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        s = gaussian_directions(rng, self.lam, self.d)
        return self._candidates(s, s, self.sigma)

    def tell(self, fitness: np.ndarray) -> None:
        a, b = self._folded_weights(fitness, self.utility_table, self.utility_offset)
        s = self.directions
        grad_theta = a @ s
        if self._squares is None or self._squares.shape != s.shape:
            self._squares = np.empty_like(s)
        np.square(s, out=self._squares)        # a buffer kept between generations
        grad_sigma = b @ self._squares - float(b.sum())     # Σ b_j (s_j² − 1)
        self.theta = self.theta + self.eta_theta * (self.sigma * grad_theta)
        self.sigma = self.sigma * np.exp((0.5 * self.eta_sigma) * grad_sigma)
        self._decay(self.eta_theta)
