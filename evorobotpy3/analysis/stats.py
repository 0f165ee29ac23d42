"""The statistics of the paper's §3, as thin wrappers over scipy (Dunn's test written here).

* more than two groups: Kruskal–Wallis H test, then Dunn's post hoc test with a p-value
  correction (Holm by default) over all pairs;
* two groups: two-sided Mann–Whitney U test;
* association: Spearman's rank correlation ρ.

The wrappers fix the conventions (two-sided, which correction, what happens with
constant data) in one place, so that tables and tests use exactly the same numbers.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats as scipy_stats

__all__ = [
    "ALPHA",
    "Summary",
    "GroupTest",
    "summarize",
    "mann_whitney",
    "kruskal_wallis",
    "dunn",
    "spearman",
    "wilcoxon_paired",
    "compare_groups",
]

ALPHA = 0.05
"""The significance threshold of the paper."""

CORRECTIONS = ("holm", "bonferroni")


@dataclass(frozen=True)
class Summary:
    """Count, mean and standard deviation of a sample (NaN mean/std when empty)."""

    n: int
    mean: float
    std: float


def summarize(values: Sequence[float], ddof: int = 0) -> Summary:
    """Mean and std of the finite values; ``ddof=0`` is numpy's (and evorobotpy's) default."""
    data = np.asarray(values, dtype=float)
    data = data[np.isfinite(data)]
    if data.size == 0:
        return Summary(0, math.nan, math.nan)
    std = float(np.std(data, ddof=ddof)) if data.size > ddof else math.nan
    return Summary(int(data.size), float(np.mean(data)), std)


def _constant(*samples: np.ndarray) -> bool:
    joined = np.concatenate(samples)
    return joined.size == 0 or bool(np.all(joined == joined[0]))


def mann_whitney(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Two-sided Mann–Whitney U test: (U of ``a``, p).  Identical data give p = 1."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size == 0 or y.size == 0:
        raise ValueError("Mann–Whitney U test needs two non-empty samples")
    if _constant(x, y):
        return float(x.size * y.size / 2.0), 1.0
    result = scipy_stats.mannwhitneyu(x, y, alternative="two-sided")
    return float(result.statistic), float(result.pvalue)


def wilcoxon_paired(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank test of paired samples (``a[i]`` with ``b[i]``): p.

    Pairs with a non-finite member are dropped; zero differences are dropped as Wilcoxon
    proposed (scipy's default); no pairs left, or no non-zero difference, give p = 1."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise ValueError("the Wilcoxon signed-rank test needs pairs: samples of one length")
    keep = np.isfinite(x) & np.isfinite(y)
    diff = y[keep] - x[keep]
    if not np.any(diff != 0):
        return 1.0
    return float(scipy_stats.wilcoxon(diff, alternative="two-sided").pvalue)


def kruskal_wallis(samples: Sequence[Sequence[float]]) -> tuple[float, float]:
    """Kruskal–Wallis H test over the samples: (H, p).  Identical data give H = 0, p = 1."""
    arrays = [np.asarray(sample, dtype=float) for sample in samples]
    if len(arrays) < 2 or any(array.size == 0 for array in arrays):
        raise ValueError("Kruskal–Wallis test needs at least two non-empty samples")
    if _constant(*arrays):
        return 0.0, 1.0
    result = scipy_stats.kruskal(*arrays)
    return float(result.statistic), float(result.pvalue)


def dunn(samples: Sequence[Sequence[float]], correction: str = "holm") -> np.ndarray:
    """Dunn's post hoc test: the k×k matrix of corrected p-values (1 on the diagonal).

    Ranks of the pooled samples (ties averaged), z = |R̄_i − R̄_j| / √((N(N+1)/12 −
    Σ(t³ − t)/(12(N − 1)))(1/n_i + 1/n_j)) with Glantz's tie correction, two-sided normal
    p-values, then ``correction`` (Holm or Bonferroni) over all k(k−1)/2 pairs at once.
    This is what scikit-posthocs' ``posthoc_dunn`` computes, in the same order of
    operations (``tests/analysis/test_stats.py`` checks the two agree exactly); written
    here on scipy because that package pulls in pandas, statsmodels and seaborn (~160 MB)
    for these few lines.  Identical data give p = 1 everywhere.
    """
    if correction not in CORRECTIONS:
        raise ValueError(f"unknown correction '{correction}' (use {' or '.join(CORRECTIONS)})")
    arrays = [np.asarray(sample, dtype=float) for sample in samples]
    if len(arrays) < 2 or any(array.size == 0 for array in arrays):
        raise ValueError("Dunn's test needs at least two non-empty samples")
    k = len(arrays)
    if _constant(*arrays):
        return np.ones((k, k))
    pooled = np.concatenate(arrays)
    n = pooled.size
    ranks = scipy_stats.rankdata(pooled)
    lengths = np.array([array.size for array in arrays], dtype=float)
    bounds = np.cumsum([0, *lengths.astype(int)])
    means = np.array([ranks[bounds[i]:bounds[i + 1]].sum() / lengths[i] for i in range(k)])
    _, counts = np.unique(ranks, return_counts=True)
    tie_sum = np.sum(counts**3 - counts)
    ties = (tie_sum if tie_sum else 0) / (12.0 * (n - 1))
    upper = np.triu_indices(k, 1)
    diff = np.abs(means[upper[0]] - means[upper[1]])
    spread = 1.0 / lengths[upper[0]] + 1.0 / lengths[upper[1]]
    z = diff / np.sqrt((n * (n + 1.0) / 12.0 - ties) * spread)
    p = _corrected(2.0 * scipy_stats.norm.sf(np.abs(z)), correction)
    table = np.ones((k, k))
    table[upper] = p
    table[(upper[1], upper[0])] = p
    return table


def _corrected(p: np.ndarray, correction: str) -> np.ndarray:
    """Holm's step-down or Bonferroni's correction of the p-values ``p`` (clipped to 1)."""
    m = p.size
    if correction == "bonferroni":
        return np.minimum(p * m, 1.0)
    order = np.argsort(p)
    stepped = np.maximum.accumulate(p[order] * np.arange(m, 0, -1))
    out = np.empty(m)
    out[order] = np.minimum(stepped, 1.0)
    return out


def spearman(x: Sequence[float], y: Sequence[float]) -> tuple[float, float, int]:
    """Spearman's ρ between paired samples: (ρ, two-sided p, n).

    Pairs with a non-finite member are dropped; fewer than 3 pairs or a constant sample
    give NaN ρ and p (the coefficient is undefined).
    """
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if a.shape != b.shape:
        raise ValueError("Spearman's ρ needs two samples of the same length")
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    n = int(a.size)
    if n < 3 or np.all(a == a[0]) or np.all(b == b[0]):
        return math.nan, math.nan, n
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        result = scipy_stats.spearmanr(a, b)
    return float(result.statistic), float(result.pvalue), n


@dataclass(frozen=True)
class GroupTest:
    """The outcome of comparing named groups of values.

    ``method`` is 'kruskal-dunn', 'mann-whitney' or 'none' (fewer than two groups).
    ``statistic``/``pvalue`` are the omnibus test's (Kruskal–Wallis H, or Mann–Whitney
    U for two groups); ``pairwise`` maps each unordered pair (sorted labels) to its p.
    """

    method: str
    labels: tuple[str, ...]
    statistic: float
    pvalue: float
    pairwise: dict[tuple[str, str], float] = field(default_factory=dict)
    correction: str | None = None

    def p(self, a: str, b: str) -> float:
        """The pairwise p-value of groups ``a`` and ``b`` (NaN if not compared)."""
        key = (a, b) if a <= b else (b, a)
        return self.pairwise.get(key, math.nan)

    def differ(self, a: str, b: str, alpha: float = ALPHA) -> bool:
        """True if ``a`` and ``b`` differ significantly.

        For Kruskal–Wallis + Dunn this needs both the omnibus test and the pair's corrected
        p-value below ``alpha``; for pairwise Mann–Whitney the pair's p-value alone.
        """
        pair = self.p(a, b)
        if not pair < alpha:
            return False
        return self.method != "kruskal-dunn" or self.pvalue < alpha


def _pairs(labels: Sequence[str]) -> list[tuple[int, int]]:
    return [(i, j) for i in range(len(labels)) for j in range(i + 1, len(labels))]


def _key(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a <= b else (b, a)


def compare_groups(groups: Mapping[str, Sequence[float]], method: str = "auto",
                   correction: str = "holm") -> GroupTest:
    """Compare groups as the paper does.

    ``method='auto'`` uses Kruskal–Wallis + Dunn (``correction``) for more than two
    groups and the Mann–Whitney U test for two.  ``'mann-whitney'`` compares every pair
    with uncorrected two-sided Mann–Whitney tests (the paper's Rosenbrock analysis);
    ``'kruskal-dunn'`` forces the omnibus route.  Empty groups are ignored.
    """
    data = {label: np.asarray(values, dtype=float) for label, values in groups.items()}
    data = {label: values[np.isfinite(values)] for label, values in data.items()}
    labels = tuple(sorted(label for label, values in data.items() if values.size))
    if len(labels) < 2:
        return GroupTest("none", labels, math.nan, math.nan)
    if method == "auto":
        method = "mann-whitney" if len(labels) == 2 else "kruskal-dunn"
    samples = [data[label] for label in labels]
    if method == "mann-whitney":
        pairwise = {}
        for i, j in _pairs(labels):
            pairwise[_key(labels[i], labels[j])] = mann_whitney(samples[i], samples[j])[1]
        statistic, pvalue = (mann_whitney(samples[0], samples[1]) if len(labels) == 2
                             else (math.nan, math.nan))
        return GroupTest("mann-whitney", labels, statistic, pvalue, pairwise)
    if method == "kruskal-dunn":
        statistic, pvalue = kruskal_wallis(samples)
        matrix = dunn(samples, correction)
        pairwise = {_key(labels[i], labels[j]): float(matrix[i, j]) for i, j in _pairs(labels)}
        return GroupTest("kruskal-dunn", labels, statistic, pvalue, pairwise, correction)
    raise ValueError(f"unknown test '{method}' (use auto, kruskal-dunn or mann-whitney)")
