"""CMA-ES with optional symmetric (mirrored) sampling and weight decay (paper Algorithm A1),
and, as an option, active CMA-ES.

(μ/μ_w, λ)-CMA-ES with cumulative step-size adaptation, rank-one and rank-μ covariance
updates, as in Hansen's tutorial (arXiv:1604.00772, "The CMA Evolution Strategy: A
Tutorial", Table 1 and eqs. 39–58).  The paper's Algorithm A1 says "≈" or "as in [13]"
for its constants; we use the tutorial's values.  ``active = 0`` (the default) is the
paper's algorithm, without negative weights; ``active = 1`` is the tutorial's default,
active CMA-ES (below).

Update rule, one generation (k candidates, fitness maximised)::

    z_j ~ N(0, I),  y_j = B D z_j,  x_j = θ + σ y_j                     (j = 1..λ)
    symmetric = 1: candidates θ + σ y_j and θ − σ y_j (rows 2j, 2j+1), k = 2λ
    w = log-rank weights of the k candidates (best μ = ⌊k/2⌋ positive, Σw = 1)
    mirrored: each pair folds to  a_j = w(+) − w(−)  and  b_j = w(+) + w(−)
    plain:    a_j = b_j = w_j
    y_w = Σ a_j y_j,  z_w = Σ a_j z_j
    θ   ← θ + c_m σ y_w
    p_σ ← (1 − c_σ) p_σ + √(c_σ(2 − c_σ) μ_eff) B z_w                 (= C^-1/2 y_w)
    h_σ = ‖p_σ‖ / √(1 − (1 − c_σ)^(2g)) < (1.4 + 2/(d+1)) E‖N(0,I)‖    (g = generations)
    p_c ← (1 − c_c) p_c + h_σ √(c_c(2 − c_c) μ_eff) y_w
    C   ← (1 − c1 − c_μ Σw + c1 (1 − h_σ) c_c (2 − c_c)) C + c1 p_c p_cᵀ + c_μ Σ b_j y_j y_jᵀ
    σ   ← σ exp((c_σ / d_σ)(‖p_σ‖ / E‖N(0,I)‖ − 1))
    wdecay = 1: θ ← θ − σ·0.005·θ    (σ after its update; Algorithm A1 lines 15–16)

A mirrored population is ranked as one population of 2λ: μ = λ and the weights, μ_eff
and every constant derived from them are those of a population of 2λ.  Because
(−y)(−y)ᵀ = y yᵀ, the rank-μ term only sees how much weight each pair received.  The σ
update is not corrected for the downward bias of mirrored selection (Brockhoff et al.,
PPSN 2010): under random selection the folded step has (1 − (μ_eff − 1)/(k − 1)) of the
squared length it is normalised for (0.74 at d = 30), so σ drifts down where selection
is weak; the paper does not correct it either.

Active CMA-ES (``active = 1``; tutorial §"Active CMA-ES", eqs. 46–53; pycma's default):
the log-rank formula ln((k+1)/2) − ln i is continued past μ, where it is negative, and
the negative part is scaled to sum −α with α = min(1 + c1/c_μ, 1 + 2 μ_eff⁻/(μ_eff + 2),
(1 − c1 − c_μ)/(d c_μ)) (:func:`active_alpha`), so Σw = 1 − α.  The centre and both
paths use only the positive weights, as above; the rank-μ term adds the negative ones,
each multiplied by d/‖C^-1/2 y_j‖² = d/‖z_j‖², so no single long vector can make C lose
positive-definiteness.  With mirrored pairs the fold is the same: the pair's outer
product y yᵀ carries b_j = w⁺(+) + w⁺(−) − (d/‖z_j‖²)(|w⁻(+)| + |w⁻(−)|), both members
having the same Mahalanobis norm.  A pair with both members in the worse half (a
direction of high curvature) so takes variance away, a pair with both in the better half
adds it, and a pair split across the halves (the linear part of f) mostly cancels: the
fold computes exactly the update of the 2λ candidates ranked as one population.  With
``active = 1`` the rates follow pycma's defaults where they differ from the tutorial's
Table 1: c_μ carries pycma's ¼ (:data:`ACTIVE_RANK_MU_OFFSET`) and c_σ has d + μ_eff + 3 in
its denominator, not + 5 (:data:`ACTIVE_CS_DENOMINATOR_OFFSET`; see :func:`cma_constants`).

Deliberate differences from the reference implementation (the ``cmaes.py`` of the paper's
own code, github PaoloP84/evorobotpy3), where it departs from the tutorial: the rank-μ
term uses y = (x − θ)/σ (the reference used x − θ, which scales the term by σ²); h_σ uses
the generation count; the symmetric eigendecomposition ``eigh`` is refreshed lazily, every
1/(10 d (c1 + c_μ)) generations (tutorial, §B.2), rather than a full ``eig`` each
generation.  Only two d×d matrices are kept: C and its eigenvectors B (D is a vector).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..options import ConfigError, Option
from .denseops import gemm_update
from .esbase import ASKED, DIRECTIONS, STEPS, GaussianES
from .esoptions import VARIANT_OPTIONS, positive_rate
from .ranking import cma_log_table, cma_negative_table, fold_pairs, rank_values
from .sampling import gaussian_directions
from .strategy import IDENTITY, THETA, StateError, StateField

__all__ = ["ACTIVE_CS_DENOMINATOR_OFFSET", "ACTIVE_RANK_MU_OFFSET", "CMAES", "active_alpha",
           "cma_constants"]


def _auto_or_unit(value: float) -> str | None:
    if value == -1 or 0.0 <= value <= 1.0:
        return None
    return f"must be -1 (tutorial formula) or in [0, 1], got {value}"


def _auto_or_positive(value: float) -> str | None:
    if value == -1 or value > 0.0:
        return None
    return f"must be -1 (tutorial formula) or > 0, got {value}"


def _tutorial(name: str, doc: str, check: Any = _auto_or_unit,
              allowed: str = "-1 (auto) or a number in [0, 1]") -> Option:
    return Option(name, float, -1.0, doc + "; -1 = Hansen's tutorial formula (arXiv:1604.00772)",
                  check=check, allowed=allowed)


#: Added to μ_eff − 2 + 1/μ_eff in c_μ by active CMA-ES, as pycma's default does.
ACTIVE_RANK_MU_OFFSET = 0.25
#: d + μ_eff + this is the denominator of c_σ in active CMA-ES: pycma's default (and Hansen's
#: 2006 review's); the tutorial's Table 1 has 5.
ACTIVE_CS_DENOMINATOR_OFFSET = 3.0


def cma_constants(d: int, mueff: float, opts: Mapping[str, Any]) -> dict[str, float]:
    """The strategy constants of the tutorial (arXiv:1604.00772, Table 1), with overrides.

    ``opts`` values of -1 select the formula:
    c_σ = (μ_eff + 2)/(d + μ_eff + 5); d_σ = 1 + 2 max(0, √((μ_eff − 1)/(d + 1)) − 1) + c_σ;
    c_c = (4 + μ_eff/d)/(d + 4 + 2 μ_eff/d); c1 = 2/((d + 1.3)² + μ_eff);
    c_μ = min(1 − c1, 2 (μ_eff − 2 + 1/μ_eff)/((d + 2)² + μ_eff)).

    ``active = 1`` takes pycma's defaults where they differ from the tutorial's Table 1:
    c_σ = (μ_eff + 2)/(d + μ_eff + :data:`ACTIVE_CS_DENOMINATOR_OFFSET`) (3 instead of 5,
    as in Hansen's "The CMA evolution strategy: a comparing review", 2006; d_σ then uses
    this c_σ) and :data:`ACTIVE_RANK_MU_OFFSET` added to μ_eff − 2 + 1/μ_eff in c_μ.
    """
    def pick(name: str, formula: float) -> float:
        value = float(opts.get(name, -1.0))
        return formula if value == -1 else value

    active = bool(opts.get("active"))
    cs_offset = ACTIVE_CS_DENOMINATOR_OFFSET if active else 5.0
    cs = pick("cs", (mueff + 2.0) / (d + mueff + cs_offset))
    damps = pick("damps", 1.0 + 2.0 * max(0.0, np.sqrt((mueff - 1.0) / (d + 1.0)) - 1.0) + cs)
    cc = pick("cc", (4.0 + mueff / d) / (d + 4.0 + 2.0 * mueff / d))
    c1 = pick("c1", 2.0 / ((d + 1.3) ** 2 + mueff))
    rank_mu = mueff - 2.0 + 1.0 / mueff
    if active:
        rank_mu += ACTIVE_RANK_MU_OFFSET
    cmu = pick("cmu", min(1.0 - c1, 2.0 * rank_mu / ((d + 2.0) ** 2 + mueff)))
    return {"cs": cs, "damps": damps, "cc": cc, "c1": c1, "cmu": cmu}


def active_alpha(d: int, c1: float, cmu: float, mueff: float,
                 negative_table: np.ndarray) -> float:
    """Σ|w⁻|, the total weight of active CMA-ES's negative update (tutorial, eq. 53).

    The smallest of α_μ⁻ = 1 + c1/c_μ (the weights then cause no decay of C: c1 + c_μ Σw
    = 0), α_μeff⁻ = 1 + 2 μ_eff⁻/(μ_eff + 2) (μ_eff⁻ of the negative weights) and
    α_posdef⁻ = (1 − c1 − c_μ)/(d c_μ) (C stays positive definite: every negative vector
    is rescaled to the squared Mahalanobis norm d); 0 without negative ranks or without
    a rank-μ update (c_μ = 0).
    """
    total = float(np.sum(negative_table))
    if total <= 0.0 or cmu <= 0.0:
        return 0.0
    w = np.asarray(negative_table, dtype=np.float64) / total
    mueff_minus = 1.0 / float(np.sum(w * w))
    return float(min(1.0 + c1 / cmu, 1.0 + 2.0 * mueff_minus / (mueff + 2.0),
                     max(0.0, 1.0 - c1 - cmu) / (d * cmu)))


class CMAES(GaussianES):
    """CMA-ES (μ/μ_w, λ) with the paper's symmetric and weight-decay variants, and active
    CMA-ES (``active = 1``: negative weights in the covariance update, see the module doc).

    State: centre ``theta``, step size ``sigma``, covariance ``C`` with its lazily updated
    eigendecomposition C = B diag(D²) Bᵀ, paths ``ps``/``pc``, the generation counter and
    the generation of the last decomposition, and the directions of the pending ask.
    """

    name = "CMA-ES"
    step_option = "sigma0"
    options = (
        *VARIANT_OPTIONS,
        positive_rate("sigma0", 0.5, "initial step size σ0 (Table 6 StepSize)"),
        positive_rate("eta_theta", 1.0, "learning rate c_m of the centre θ (Table 6 η_θ)"),
        Option("mu", int, 0, "parents μ; 0 = half of the evaluated population", low=0),
        _tutorial("cs", "cumulation rate c_σ of the step-size path (Table 6 η_σ; with "
                  "active = 1 the formula is pycma's, +3 in the denominator)"),
        _tutorial("damps", "damping d_σ of the step-size update", check=_auto_or_positive,
                  allowed="-1 (auto) or a number > 0"),
        _tutorial("cc", "cumulation rate c_c of the covariance path"),
        _tutorial("c1", "learning rate c1 of the rank-one update"),
        _tutorial("cmu", "learning rate c_μ of the rank-μ update (with active = 1 the "
                  "formula carries pycma's +¼)"),
        Option("eigen_gap", float, 0.0,
               "generations between eigendecompositions; 0 = 1/(10 d (c1 + c_μ)) (tutorial)",
               low=0.0, allowed="0 (auto) or a number > 0"),
        Option("active", int, 0,
               "1 = active CMA-ES: the candidates ranked after the best μ get negative "
               "weights in the covariance update (tutorial's default, pycma's CMA_active); "
               "0 = the paper's CMA-ES", choices=(0, 1), legacy=0),
    )
    state = (
        THETA,
        StateField("sigma", (), "positive", init=lambda es: es.opts["sigma0"]),
        StateField("C", ("d", "d"), "finite", init=IDENTITY),
        StateField("B", ("d", "d"), "finite", init=IDENTITY),
        StateField("D", ("d",), "positive", init=1.0),
        StateField("ps", ("d",), "finite"),
        StateField("pc", ("d",), "finite"),
        StateField("generation", (), "nonnegative", dtype=int, init=0),
        StateField("eigen_generation", (), "nonnegative", dtype=int, init=0),
        DIRECTIONS,
        STEPS,
        ASKED,
    )
    tell_counter = "generation"

    @classmethod
    def revision(cls, opts: Mapping[str, Any]) -> int:
        """1 for active CMA-ES: its c_σ became pycma's (+3) after its first release; the
        paper's algorithm (``active = 0``) never changed."""
        return 1 if opts.get("active") else 0

    def __init__(self, x0: np.ndarray, opts: Mapping[str, Any] | float | None = None,
                 **front: Any) -> None:
        super().__init__(x0, opts, **front)
        o = self.opts
        d = self.d
        if o["mu"] > self.k:
            raise ConfigError(f"mu = {o['mu']} exceeds the {self.k} candidates per generation",
                              section="ALGO", option="mu")
        self.mu = o["mu"] if o["mu"] else self.k // 2
        base = None if not o["mu"] else float(np.log(self.mu + 0.5))
        self.weight_table = cma_log_table(self.k, self.mu, base)
        w = self.weight_table[: self.mu] / self.weight_table.sum()
        self.mueff = float(1.0 / np.sum(w * w))
        consts = cma_constants(d, self.mueff, o)
        self.cs, self.damps, self.cc = consts["cs"], consts["damps"], consts["cc"]
        self.c1, self.cmu = consts["c1"], consts["cmu"]
        if self.c1 + self.cmu > 1.0:
            raise ConfigError(f"c1 + cmu = {self.c1 + self.cmu:g} must not exceed 1",
                              section="ALGO", option="cmu")
        self.active = bool(o["active"])
        #: active CMA-ES: magnitudes of the negative weights by rank, and their total Σ|w⁻|
        self.negative_table = cma_negative_table(self.k, self.mu, base)
        self.alpha_neg = (active_alpha(d, self.c1, self.cmu, self.mueff, self.negative_table)
                          if self.active else 0.0)
        self.cm = float(o["eta_theta"])
        self.chin = float(np.sqrt(d) * (1.0 - 1.0 / (4.0 * d) + 1.0 / (21.0 * d * d)))
        rate = self.c1 + self.cmu
        self.eigen_every = (o["eigen_gap"] if o["eigen_gap"] > 0
                            else (1.0 / (10.0 * d * rate) if rate > 0 else np.inf))

    def _computed_options(self) -> dict[str, Any]:
        return {**super()._computed_options(), "mu": self.mu, "cs": self.cs,
                "damps": self.damps, "cc": self.cc, "c1": self.c1, "cmu": self.cmu,
                "eigen_gap": float(self.eigen_every)}

    def check_state(self, state: Mapping[str, np.ndarray]) -> None:
        """The last decomposition is not later than the generation count, and C has a
        positive diagonal (variances)."""
        if int(state["eigen_generation"]) > int(state["generation"]):
            raise StateError("eigen_generation", f"{int(state['eigen_generation'])} is later "
                             f"than the generation count {int(state['generation'])}")
        diagonal = np.diagonal(state["C"])
        if not np.all(diagonal > 0):
            raise StateError("C", "a covariance matrix has a positive diagonal; "
                             f"{int(np.sum(~(diagonal > 0)))} of its {diagonal.size} "
                             "diagonal values are not")

    def convergence(self) -> dict[str, float]:
        """``spread`` = σ · max(√C_ii, |p_c,i|) (the TolX test of Auger and Hansen's IPOP);
        ``condition`` = (max D / min D)², the condition number of C."""
        scale = max(float(np.sqrt(np.max(np.diagonal(self.C)))), float(np.max(np.abs(self.pc))))
        return {"spread": float(self.sigma) * scale,
                "condition": float((np.max(self.D) / np.min(self.D)) ** 2)}

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        z = gaussian_directions(rng, self.lam, self.d)
        self.steps = (z * self.D) @ self.B.T          # rows B D z_j
        return self._candidates(z, self.steps, self.sigma)

    def _negative_weights(self, fitness: np.ndarray) -> np.ndarray:
        """Active CMA-ES: the magnitude of each direction's negative weight, after rescaling.

        The k candidates' negative weights (:data:`negative_table` by rank, summing to
        :attr:`alpha_neg`) are folded like the positive ones: both members of a mirrored
        pair share the outer product y yᵀ, so their weights add.  Each is multiplied by
        d/‖C^-1/2 y_j‖² = d/‖z_j‖² (tutorial, eq. 46), computed with the decomposition the
        direction was sampled from."""
        values = self.alpha_neg * rank_values(np.asarray(fitness, dtype=np.float64).ravel(),
                                              self.negative_table)
        per_direction = fold_pairs(values)[1] if self.symmetric else values
        z = self.directions
        return per_direction * (self.d / np.einsum("ij,ij->i", z, z))

    def tell(self, fitness: np.ndarray) -> None:
        a, b = self._folded_weights(fitness, self.weight_table)
        if self.active:
            b = b - self._negative_weights(fitness)
        z, y = self.directions, self.steps
        yw = a @ y
        zw = a @ z
        d = self.d
        self.theta = self.theta + (self.cm * self.sigma) * yw
        self.ps = (1.0 - self.cs) * self.ps + np.sqrt(self.cs * (2.0 - self.cs) * self.mueff) * (
            self.B @ zw)
        self.generation += 1
        norm_ps = float(np.sqrt(self.ps @ self.ps))
        correction = np.sqrt(1.0 - (1.0 - self.cs) ** (2 * self.generation))
        hsig = norm_ps / correction < (1.4 + 2.0 / (d + 1.0)) * self.chin
        self.pc = (1.0 - self.cc) * self.pc
        if hsig:
            self.pc += np.sqrt(self.cc * (2.0 - self.cc) * self.mueff) * yw
        # Σ_j w_j: 1 for the paper's weights, 1 − Σ|w⁻| with negative ones (tutorial eq. 47)
        decay = (1.0 - self.c1 - self.cmu if not self.active
                 else 1.0 - self.c1 - self.cmu * (1.0 - self.alpha_neg))
        if not hsig:
            decay += self.c1 * self.cc * (2.0 - self.cc)
        selected = np.flatnonzero(b)
        low_rank = np.vstack([np.sqrt(self.c1) * self.pc,
                              np.sqrt(self.cmu * np.abs(b[selected]))[:, None] * y[selected]])
        if not self.C.flags.c_contiguous:
            self.C = np.ascontiguousarray(self.C)
        if self.active:      # rows of negative weight enter with their sign on one side
            signed = low_rank.copy()
            signed[1:][b[selected] < 0] *= -1.0
            gemm_update(self.C, low_rank.T, signed.T, alpha=1.0, beta=decay)
        else:
            gemm_update(self.C, low_rank.T, low_rank.T, alpha=1.0, beta=decay)
        self.sigma *= float(np.exp((self.cs / self.damps) * (norm_ps / self.chin - 1.0)))
        self._decay(self.sigma)
        if self.generation - self.eigen_generation >= self.eigen_every:
            self._decompose()

    def _decompose(self) -> None:
        """Refresh B and D from C (symmetric eigendecomposition, lower triangle)."""
        self.eigen_generation = self.generation
        self.B = None  # type: ignore[assignment]  # release before LAPACK allocates the new one
        eigenvalues, self.B = np.linalg.eigh(self.C)
        floor = max(float(eigenvalues[-1]), 1.0) * 1e-20
        self.D = np.sqrt(np.maximum(eigenvalues, floor))
