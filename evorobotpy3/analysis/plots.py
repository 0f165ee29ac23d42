"""The paper's figures (5: convergence, 6: violins, 7: |w| against performance) and the
evorobotpy single-run/folder plots, drawn with matplotlib.  The command-line tools select
the Agg backend; figures are closed once saved.

Figures are saved as PNG and PDF without dates in their metadata, so the same runs give
the same files.  Curves of several runs are put on a common step grid by holding each
run's last recorded value (the best-so-far fitness is a step function of the steps).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from ..statrow import BESTFIT, BESTGFIT, STEPS
from ..variants import OTHERS, base_of, family_of
from .results import Metric, TaskResults

__all__ = [
    "step_grid",
    "hold_on_grid",
    "Curve",
    "convergence_curves",
    "variant_colour",
    "save_figure",
    "plot_convergence",
    "plot_violins",
    "plot_scatter",
    "plot_stat_file",
    "plot_stat_files",
    "plot_final_values",
]

_FAMILY_COLOURS = {"CMA-ES": "#d62728", "sNES": "#2ca02c", "xNES": "#1f77b4",
                   OTHERS: "#7f7f7f"}
_SUFFIX_SHADE = {"": 0.0, "_s": 0.35, "_wd": 0.55, "_swd": 0.7}
_EXTRA_COLOURS = ("#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf", "#ff7f0e")


def variant_colour(label: str) -> str:
    """A fixed colour per variant: red/green/blue per family (as in the paper), lighter
    for _s, _wd, _swd; other algorithms get distinct fixed colours by name."""
    family = family_of(label)
    if family == OTHERS:
        index = sum(label.encode()) % len(_EXTRA_COLOURS)
        return _EXTRA_COLOURS[index]
    shade = _SUFFIX_SHADE[label[len(base_of(label)):]]
    rgb = np.array(mcolors.to_rgb(_FAMILY_COLOURS[family]))
    return mcolors.to_hex(rgb + (1.0 - rgb) * shade)


def step_grid(final_steps: Sequence[float], points: int = 200) -> np.ndarray:
    """``points`` equally spaced step counts from 0 to the longest run's final count."""
    last = max((float(s) for s in final_steps if math.isfinite(s)), default=0.0)
    return np.linspace(0.0, last, points)


def hold_on_grid(steps: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The value recorded last at or before each grid point (NaN before the first record).

    After a run's end its final value is held, because a best-so-far value no longer
    changes.  Non-finite records are ignored.
    """
    steps, values = np.asarray(steps, dtype=float), np.asarray(values, dtype=float)
    keep = np.isfinite(steps) & np.isfinite(values)
    steps, values = steps[keep], values[keep]
    order = np.argsort(steps, kind="stable")
    steps, values = steps[order], values[order]
    index = np.searchsorted(steps, grid, side="right") - 1
    held = np.full(grid.shape, np.nan)
    valid = index >= 0
    held[valid] = values[index[valid]]
    return held


@dataclass(frozen=True)
class Curve:
    """One variant's runs on the step grid: mean, std, lowest value and number of runs."""

    mean: np.ndarray
    std: np.ndarray
    minimum: np.ndarray
    runs: int


def convergence_curves(task: TaskResults, metric: Metric, points: int = 200
                       ) -> tuple[np.ndarray, dict[str, Curve]]:
    """Per variant, the performance of its runs on a common step grid.

    Performance is ``metric.sign × bestgfit`` from the stat files; mean, std and minimum
    at a grid point use the runs that have a record there (NaN where none has).
    """
    stats_by_variant = {variant.label: [run.stat() for run in variant.runs]
                        for variant in task.variants}
    finals = [rows[-1, STEPS] for rows_list in stats_by_variant.values()
              for rows in rows_list if len(rows)]
    grid = step_grid(finals, points)
    curves = {}
    for label, rows_list in stats_by_variant.items():
        held = [hold_on_grid(rows[:, STEPS], metric.sign * rows[:, BESTGFIT], grid)
                for rows in rows_list if len(rows)]
        if not held:
            continue
        stack = np.vstack(held)
        has = np.any(np.isfinite(stack), axis=0)
        mean, std, minimum = (np.full(grid.shape, np.nan) for _ in range(3))
        mean[has] = np.nanmean(stack[:, has], axis=0)
        std[has] = np.nanstd(stack[:, has], axis=0)
        minimum[has] = np.nanmin(stack[:, has], axis=0)
        curves[label] = Curve(mean, std, minimum, len(held))
    return grid, curves


def save_figure(figure: plt.Figure, stem: Path, formats: Sequence[str] = ("png", "pdf")
                ) -> list[Path]:
    """Save ``figure`` as ``stem.png``/``stem.pdf`` with no dates embedded; close it."""
    written = []
    metadata = {"png": {"Software": None}, "pdf": {"CreationDate": None, "Producer": None,
                                                   "Creator": None}}
    for extension in formats:
        path = stem.parent / f"{stem.name}.{extension}"
        figure.savefig(path, dpi=150, metadata=metadata.get(extension))
        written.append(path)
    plt.close(figure)
    return written


def _axis_label(metric: Metric) -> str:
    return ("F_rosen (best post-evaluated)" if metric.lower_is_better
            else "best post-evaluated fitness")


def plot_convergence(task: TaskResults, metric: Metric, stem: Path, log_scale: bool | None = None,
                     points: int = 200) -> list[Path]:
    """Figure 5: mean ± std of the best post-evaluated performance against steps.

    On a log axis mean − std is often ≤ 0; there the band's lower edge is the lowest run
    at that point instead (max(mean − std, lowest run)), so the band stays within the data.
    """
    grid, curves = convergence_curves(task, metric, points)
    log_scale = metric.log_scale if log_scale is None else log_scale
    figure, axes = plt.subplots(figsize=(7, 4.5))
    for label, curve in curves.items():
        colour = variant_colour(label)
        low, high = curve.mean - curve.std, curve.mean + curve.std
        if log_scale:
            low = np.fmax(low, curve.minimum)
        axes.plot(grid, curve.mean, color=colour, label=f"{label} (n={curve.runs})",
                  linewidth=1.4)
        axes.fill_between(grid, low, high, color=colour, alpha=0.15, linewidth=0)
    if log_scale:
        axes.set_yscale("log")
    axes.set_xlabel("steps")
    axes.set_ylabel(_axis_label(metric))
    axes.set_title(f"{task.name}: convergence (mean ± std over runs)")
    axes.grid(True, alpha=0.3)
    if curves:
        axes.legend(fontsize=8, loc="best")
    figure.tight_layout()
    return save_figure(figure, stem)


def _log_values(samples: list[np.ndarray]) -> tuple[list[np.ndarray], str]:
    """log10 of the samples for a log-scale measure; zeros (an exact optimum) are drawn
    at a tenth of the smallest positive value, which the axis label says."""
    positive = np.concatenate([s[s > 0] for s in samples]) if samples else np.array([])
    floor = float(positive.min()) / 10.0 if positive.size else 1e-300
    clipped = any(np.any(s <= 0) for s in samples)
    note = f" (≤ 0 drawn at {floor:.1e})" if clipped else ""
    return [np.log10(np.maximum(s, floor)) for s in samples], note


def plot_violins(task: TaskResults, metric: Metric, stem: Path, log_scale: bool | None = None
                 ) -> list[Path]:
    """Figure 6: the distribution of final performance per variant (white line: median).

    Each run is also drawn as a dot; variants whose runs are all equal get dots only.  For
    a log-scale measure the violins show log10 of the values.
    """
    labels, samples = [], []
    for variant in task.variants:
        values = [metric.performance(run) for run in variant.runs]
        values = [v for v in values if math.isfinite(v)]
        if values:
            labels.append(variant.label)
            samples.append(np.asarray(values))
    log_scale = metric.log_scale if log_scale is None else log_scale
    ylabel = metric.name if metric.lower_is_better else "performance F"
    if log_scale and samples:
        samples, note = _log_values(samples)
        ylabel = f"log10 {ylabel}{note}"
    figure, axes = plt.subplots(figsize=(max(4.0, 0.8 * len(labels) + 2), 4.5))
    positions = np.arange(1, len(labels) + 1)
    spread = [i for i, s in enumerate(samples) if len(s) > 1 and np.ptp(s) > 0]
    if spread:
        parts = axes.violinplot([samples[i] for i in spread], positions=positions[spread],
                                showmedians=True, showextrema=False)
        for body, i in zip(parts["bodies"], spread, strict=True):
            body.set_facecolor(variant_colour(labels[i]))
            body.set_edgecolor("black")
            body.set_alpha(0.85)
        parts["cmedians"].set_color("white")
        parts["cmedians"].set_linewidth(2)
    for i, sample in enumerate(samples):
        jitter = np.linspace(-0.08, 0.08, len(sample)) if len(sample) > 1 else np.zeros(1)
        axes.scatter(positions[i] + jitter, sample, s=9, color="black", zorder=3)
    axes.set_xticks(positions, labels, rotation=45, ha="right")
    axes.set_ylabel(ylabel)
    axes.set_title(f"{task.name}: final performance")
    axes.grid(True, axis="y", alpha=0.3)
    figure.tight_layout()
    return save_figure(figure, stem)


def plot_scatter(task: TaskResults, metric: Metric, stem: Path, rho: float, pvalue: float,
                 log_scale: bool | None = None) -> list[Path]:
    """Figure 7: |w| against performance for every finished run, with Spearman ρ.

    A log-scale measure gets a symmetric-log axis (linear below its smallest positive
    value), so that exact zeros stay visible.
    """
    figure, axes = plt.subplots(figsize=(6, 4.5))
    everything = []
    for variant in task.variants:
        points = [(run.param_size, metric.performance(run)) for run in variant.runs
                  if run.param_size is not None]
        if points:
            sizes, performances = zip(*points, strict=True)
            everything += performances
            axes.scatter(sizes, performances, s=18, color=variant_colour(variant.label),
                         edgecolors="black", linewidths=0.3, label=variant.label)
    log_scale = metric.log_scale if log_scale is None else log_scale
    positive = [v for v in everything if v > 0]
    if log_scale and positive:
        axes.set_yscale("symlog", linthresh=min(positive))
        if min(everything) >= 0:
            axes.set_ylim(bottom=0, top=max(positive) * 10)
    axes.set_xlabel("|w| (mean absolute parameter of bestgS)")
    axes.set_ylabel(metric.name if metric.lower_is_better else "performance F")
    rho_text = "—" if not math.isfinite(rho) else f"{rho:.3f}"
    p_text = "—" if not math.isfinite(pvalue) else f"{pvalue:.3g}"
    axes.set_title(f"{task.name}: Spearman ρ = {rho_text} (p = {p_text})")
    axes.grid(True, alpha=0.3)
    if axes.collections:
        axes.legend(fontsize=7, loc="best", ncol=2)
    figure.tight_layout()
    return save_figure(figure, stem)


def plot_stat_file(rows: np.ndarray, title: str, path: Path) -> Path:
    """evorobotpy's ``plotstat.py FILE``: bestfit (red) and bestgfit (blue) against steps."""
    figure, axes = plt.subplots(figsize=(7, 4.5))
    axes.plot(rows[:, STEPS], rows[:, BESTFIT], color="red", label="fit")
    axes.plot(rows[:, STEPS], rows[:, BESTGFIT], color="blue", label="gfit")
    axes.set_xlabel("steps")
    axes.set_ylabel("fitness")
    axes.set_title(title)
    axes.grid(True, alpha=0.3)
    axes.legend()
    figure.tight_layout()
    return save_figure(figure, path.parent / path.stem, formats=("png",))[0]


def plot_stat_files(curves: Sequence[tuple[str, np.ndarray]], title: str, path: Path) -> Path:
    """evorobotpy's ``plotstat.py`` on a folder: bestgfit against steps, one line a file."""
    figure, axes = plt.subplots(figsize=(7, 4.5))
    colours = plt.get_cmap("tab10")
    for index, (name, rows) in enumerate(curves):
        axes.plot(rows[:, STEPS], rows[:, BESTGFIT], color=colours(index % 10), label=name)
    axes.set_xlabel("steps")
    axes.set_ylabel("best post-evaluated fitness (gfit)")
    axes.set_title(title)
    axes.grid(True, alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    return save_figure(figure, path.parent / path.stem, formats=("png",))[0]


def plot_final_values(seeds: Sequence[int], values: Sequence[float], title: str,
                      path: Path) -> Path:
    """``plotave.py``: final bestgfit per seed, with the mean and ± std band."""
    figure, axes = plt.subplots(figsize=(6, 4))
    data = np.asarray(values, dtype=float)
    mean, std = float(np.mean(data)), float(np.std(data))
    axes.axhspan(mean - std, mean + std, color="tab:blue", alpha=0.15, label="± std")
    axes.axhline(mean, color="tab:blue", label=f"mean {mean:.2f}")
    axes.scatter(list(seeds), data, color="black", zorder=3, label="runs")
    axes.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes.set_xlabel("seed")
    axes.set_ylabel("final bestgfit")
    axes.set_title(title)
    axes.grid(True, alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    return save_figure(figure, path.parent / path.stem, formats=("png",))[0]
