"""xNES: exponential natural evolution strategy with symmetric sampling and weight decay.

Paper Algorithm A3; Glasmachers, Schaul, Sun, Wierstra & Schmidhuber (GECCO 2010) and
Wierstra et al. (JMLR 15, 2014, Algorithm 5).  The search distribution is
N(θ, σ² B Bᵀ) with det B = 1.

Update rule, one generation (fitness maximised)::

    s_j ~ N(0, I),  candidates θ + σ B s_j                           (j = 1..λ)
    plain:     utilities u_j of the λ ranks;  a_j = b_j = u_j
    symmetric: candidates θ ± σ B s_j (rows 2j, 2j+1), utilities of the 2λ ranks;
               a_j = u(+s_j) − u(−s_j),  b_j = u(+s_j) + u(−s_j)
    G_δ = Σ a_j s_j
    G_M = Σ b_j (s_j s_jᵀ − I) = Sᵀ diag(b) S − (Σ b) I
    G_σ = tr(G_M)/d,   G_B = G_M − G_σ I
    θ ← θ + η_θ σ B G_δ
    σ ← σ exp(½ η_σ G_σ)
    B ← B expm(½ η_B G_B)
    wdecay = 1: θ ← θ − η_θ·0.005·θ          (Algorithm A3 lines 15–16)

We read the "− 0.005 θ" inside line 14 of Algorithm A3 as the conditional decay of lines
15–16 written twice (otherwise plain xNES would decay too), and sample θ + σ B s as in
the textbook (line 5 writes Bᵀ, line 14 B; the two only differ by the orientation of B).
Defaults (Table 6): σ0 = 1, B0 = I, η_θ = 1, η_σ = η_B = min(1/d, 0.25) (the textbook
would use (9 + 3 ln d)/(5 d √d)); textbook utilities with the −1/λ baseline.

Fast exact matrix exponential: G_B = Sᵀ diag(b) S − c I has rank ≤ λ plus a multiple of
the identity (λ rows even for symmetric sampling, thanks to the fold).  With the thin QR
Sᵀ = Q R and the eigendecomposition R diag(b) Rᵀ = V diag(ν) Vᵀ of a λ×λ matrix,
expm(t G_B) = e^(−tc) (I + W diag(e^(tν) − 1) Wᵀ) with W = Q V, so
B expm(t G_B) = e^(−tc) (B + (B W) diag(e^(tν) − 1) Wᵀ) costs O(d²λ) and no dense expm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .denseops import gemm_update
from .esbase import ASKED, DIRECTIONS, STEPS, NaturalES
from .esoptions import (
    ETA_THETA,
    VARIANT_OPTIONS,
    auto_nes_rate,
    nes_rate,
    positive_rate,
    rates_option,
    utilities_option,
)
from .sampling import gaussian_directions
from .strategy import IDENTITY, THETA, StateField

__all__ = ["XNES", "lowrank_expm_factors", "times_lowrank_expm"]


def lowrank_expm_factors(s: np.ndarray, b: np.ndarray, t: float
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Factors (W, f) with expm(t Sᵀ diag(b) S) = I + W diag(f) Wᵀ, exactly.

    ``s`` is k×d (rows s_j), ``b`` has k entries of any sign.  W is d×r with orthonormal
    columns spanning the rows of S (r = min(k, d)); f = expm1(t ν) for the eigenvalues ν
    of the r×r matrix R diag(b) Rᵀ.  Cost O(d k²).
    """
    q, r = np.linalg.qr(np.asarray(s, dtype=np.float64).T)
    small = (r * np.asarray(b, dtype=np.float64)) @ r.T
    small = 0.5 * (small + small.T)
    nu, v = np.linalg.eigh(small)
    return q @ v, np.expm1(t * nu)


def times_lowrank_expm(m: np.ndarray, s: np.ndarray, b: np.ndarray, c: float, t: float,
                       overwrite: bool = False) -> np.ndarray:
    """Return M · expm(t (Sᵀ diag(b) S − c I)) in O(d² k) (M is n×d, float64).

    With ``overwrite`` the product is written into ``m`` (C-contiguous) in one BLAS pass.
    """
    w, f = lowrank_expm_factors(s, b, t)
    out = m if overwrite else np.array(m, dtype=np.float64, order="C", copy=True)
    mw = (w.T @ out.T).T                      # M W, computed in the faster orientation
    scale = float(np.exp(-t * c))
    return gemm_update(out, mw * f, w, alpha=scale, beta=scale)


class XNES(NaturalES):
    """Exponential NES; state: ``theta``, ``sigma``, the shape matrix ``B``, pending samples."""

    name = "xNES"
    step_option = "sigma0"
    options = (
        *VARIANT_OPTIONS,
        positive_rate("sigma0", 1.0, "initial global step size σ (A0 = I: σ = 1, B = I)"),
        ETA_THETA,
        nes_rate("eta_sigma", "learning rate η_σ of the global step size"),
        nes_rate("eta_B", "learning rate η_B of the shape matrix B"),
        utilities_option("nes"),
        rates_option("η_σ = η_B = (9 + 3 ln d)/(5 d √d)"),
    )
    state = (THETA,
             StateField("sigma", (), "positive", init=lambda es: es.opts["sigma0"]),
             StateField("B", ("d", "d"), "finite", init=IDENTITY),
             DIRECTIONS, STEPS, ASKED)

    def __init__(self, x0: np.ndarray, opts: Mapping[str, Any] | float | None = None,
                 **front: Any) -> None:
        super().__init__(x0, opts, **front)
        self.eta_B = auto_nes_rate(self.opts["eta_B"], self.d, self.opts["rates"],
                                   self.textbook_eta_sigma)

    @staticmethod
    def textbook_eta_sigma(d: int) -> float:
        """(9 + 3 ln d)/(5 d √d), also η_B (Wierstra et al. 2014, Table 1, xNES)."""
        return (9.0 + 3.0 * math.log(d)) / (5.0 * d * math.sqrt(d))

    def _computed_options(self) -> dict[str, Any]:
        return {**super()._computed_options(), "eta_B": self.eta_B}

    def convergence(self) -> dict[str, float]:
        """``spread`` = σ · max_i ‖B_i‖ (coordinate i has standard deviation σ‖B_i‖)."""
        return {"spread": float(self.sigma) * float(np.sqrt(np.max(np.einsum(
            "ij,ij->i", self.B, self.B))))}

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        s = gaussian_directions(rng, self.lam, self.d)
        self.steps = s @ self.B.T                         # rows B s_j
        return self._candidates(s, self.steps, self.sigma)

    def tell(self, fitness: np.ndarray) -> None:
        a, b = self._folded_weights(fitness, self.utility_table, self.utility_offset)
        s, y = self.directions, self.steps
        d = self.d
        if not self.B.flags.c_contiguous:
            self.B = np.ascontiguousarray(self.B)
        sum_b = float(b.sum())
        grad_sigma = (float(b @ np.einsum("ij,ij->i", s, s)) - d * sum_b) / d
        self.theta = self.theta + (self.eta_theta * self.sigma) * (a @ y)   # B G_δ = Σ a_j B s_j
        self.sigma *= float(np.exp(0.5 * self.eta_sigma * grad_sigma))
        # G_B = Sᵀ diag(b) S − (Σb + G_σ) I
        self.B = times_lowrank_expm(self.B, s, b, sum_b + grad_sigma, 0.5 * self.eta_B,
                                    overwrite=True)
        self._decay(self.eta_theta)
