"""Running observation normalisation with the evorobotpy protocol.

The normaliser keeps cumulative sums of raw observations — ``sum``, ``sumsq`` (initialised
to 0.01 per input) and ``count`` (initialised to 0.01) — and the vectors the network
applies, ``mean`` (initially 0) and ``std`` (initially 1).  Data is not added while the
policy runs: an evaluation collects the statistics of its raw observations in a
:class:`ObservationStats` and returns them as one vector ``[sum(n), sumsq(n), count]``; the
generation loop adds the vectors of a generation in a fixed order with
:meth:`Normalizer.update`, which also refreshes ``mean``/``std``:

    mean = sum / count,   var = max(sumsq / count − mean², 0.01),   std = √var

so ``std ≥ 0.1``.  ``mean`` and ``std`` are updated in place, so a network holding them
sees every refresh.  ``[mean, std]`` (2·n values) is what is appended to a saved genome.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["VARIANCE_FLOOR", "Normalizer", "ObservationStats"]

#: Lower bound of the variance used for the standard deviation (so std >= 0.1).
VARIANCE_FLOOR = 0.01
#: Initial value of ``sumsq`` (per input) and ``count`` (avoids a division by zero).
INITIAL_SUMSQ = 0.01
INITIAL_COUNT = 0.01

_STATE_KEYS = ("norm_sum", "norm_sumsq", "norm_count", "norm_mean", "norm_std")


class ObservationStats:
    """Sums of raw observations collected during one evaluation (all start at zero)."""

    def __init__(self, ninputs: int) -> None:
        self.ninputs = int(ninputs)
        self.sum = np.zeros(self.ninputs)
        self.sumsq = np.zeros(self.ninputs)
        self.count = 0.0

    def add(self, observations: np.ndarray) -> None:
        """Add a batch of raw observations, shape (nrobots, ninputs): one count per row."""
        obs = np.asarray(observations, dtype=np.float64).reshape(-1, self.ninputs)
        self.sum += obs.sum(axis=0)
        self.sumsq += np.einsum("ij,ij->j", obs, obs)
        self.count += obs.shape[0]

    def vector(self) -> np.ndarray:
        """The statistics as ``[sum, sumsq, count]`` (length 2·ninputs + 1)."""
        return np.concatenate([self.sum, self.sumsq, [self.count]])


class Normalizer:
    """Cumulative observation statistics and the mean/std vectors derived from them."""

    def __init__(self, ninputs: int) -> None:
        if ninputs < 1:
            raise ValueError("a normaliser needs at least one input")
        self.ninputs = int(ninputs)
        self.sum = np.zeros(self.ninputs)
        self.sumsq = np.zeros(self.ninputs)
        self.count = np.zeros(1)
        self.mean = np.zeros(self.ninputs)
        self.std = np.ones(self.ninputs)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: sum 0, sumsq 0.01, count 0.01, mean 0, std 1."""
        self.sum[:] = 0.0
        self.sumsq[:] = INITIAL_SUMSQ
        self.count[0] = INITIAL_COUNT
        self.mean[:] = 0.0
        self.std[:] = 1.0

    def stats_size(self) -> int:
        """Length of a statistics vector ``[sum, sumsq, count]``."""
        return 2 * self.ninputs + 1

    def update(self, stats: np.ndarray) -> None:
        """Add a statistics vector ``[sum, sumsq, count]`` and refresh mean/std."""
        stats = np.asarray(stats, dtype=np.float64).ravel()
        if stats.size != self.stats_size():
            raise ValueError(f"normalisation statistics need {self.stats_size()} values, "
                             f"got {stats.size}")
        if not np.all(np.isfinite(stats)):
            raise ValueError("normalisation statistics must be finite")
        n = self.ninputs
        self.sum += stats[:n]
        self.sumsq += stats[n:2 * n]
        self.count[0] += stats[2 * n]
        self.refresh()

    def refresh(self) -> None:
        """Recompute mean and std (in place) from the cumulative sums."""
        count = self.count[0]
        np.divide(self.sum, count, out=self.mean)
        var = self.sumsq / count - self.mean * self.mean
        np.maximum(var, VARIANCE_FLOOR, out=var)
        np.sqrt(var, out=self.std)

    def vectors(self) -> np.ndarray:
        """``[mean, std]`` (2·ninputs values), the suffix of a saved genome."""
        return np.concatenate([self.mean, self.std])

    def load_vectors(self, vectors: np.ndarray) -> None:
        """Install a saved ``[mean, std]``; the cumulative sums are left unchanged."""
        vectors = np.asarray(vectors, dtype=np.float64).ravel()
        n = self.ninputs
        if vectors.size != 2 * n:
            raise ValueError(f"normalisation vectors need {2 * n} values, got {vectors.size}")
        if not np.all(np.isfinite(vectors)) or np.any(vectors[n:] <= 0.0):
            raise ValueError("normalisation vectors must be finite with positive std")
        self.mean[:] = vectors[:n]
        self.std[:] = vectors[n:]

    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of all arrays (sums and the current mean/std)."""
        return {"norm_sum": self.sum.copy(), "norm_sumsq": self.sumsq.copy(),
                "norm_count": self.count.copy(), "norm_mean": self.mean.copy(),
                "norm_std": self.std.copy()}

    def set_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Install arrays produced by :meth:`get_state` (in place)."""
        missing = [k for k in _STATE_KEYS if k not in state]
        if missing:
            raise ValueError("normaliser state lacks " + ", ".join(missing))
        for key, target in zip(_STATE_KEYS, (self.sum, self.sumsq, self.count, self.mean,
                                             self.std), strict=True):
            value = np.asarray(state[key], dtype=np.float64).ravel()
            if value.size != target.size:
                raise ValueError(f"normaliser state '{key}' has {value.size} values, "
                                 f"expected {target.size}")
            target[:] = value
