"""Held-out F of finished runs under another experiment's settings: a transfer table.

A controller evolved in one simulator is a claim about that simulator.  To see whether it
holds in another (``simulation = reference`` against ``corrected``, another field of view,
another arena), each finished run's final best genome (``bestgS<seed>.npy``) is scored
under the settings of a second ``.ini`` file on the very episodes of its own held-out
evaluation (``heldoutS<seed>.json``: the same count, the seeds of
:func:`evorobotpy3.seeds.heldout_seed`), so the two columns differ only by the settings.
Scored under the run's own settings, the table reproduces ``heldoutS`` exactly (tested).

Written: ``transfer.csv`` (one row per run: both held-out F) and ``transfer.md`` (per
variant the two means, the paired Wilcoxon signed-rank test of own against other; between
the variants the tests of the paper, Mann–Whitney for two and Kruskal–Wallis with Dunn for
more, under each setting).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import seeds
from ..analysis import results, stats
from ..config import Experiment
from ..task import Task
from . import runfiles
from .runner import load_genome

__all__ = ["TransferRow", "TransferError", "transfer_rows", "transfer_csv", "transfer_table"]


class TransferError(ValueError):
    """Runs that cannot be scored under the given settings; the message names the folder."""


@dataclass(frozen=True)
class TransferRow:
    """One run: its held-out F under its own settings (from ``heldoutS``) and under the
    other experiment's (computed), on the same episodes."""

    task: str
    variant: str
    seed: int
    episodes: int
    own: float
    other: float


def _fitness(task: Task, params: np.ndarray, seed: int, episodes: int) -> float:
    """Mean fitness of ``params`` on the run seed's first ``episodes`` held-out episodes,
    each one job of one episode, as :func:`~evorobotpy3.runtime.runner.evaluate_heldout`
    runs them (−inf if any episode was invalid)."""
    values = []
    for t in range(episodes):
        result = task.evaluate(params, seeds.heldout_seed(seed, t), 1)
        values.append(float(result.fitness) if result.invalid == 0
                      and math.isfinite(result.fitness) else -math.inf)
    return math.fsum(values) / len(values)


def transfer_rows(other: Experiment, folders: Iterable[Path | str],
                  notify: Callable[[str], None] = lambda _m: None) -> list[TransferRow]:
    """Score every finished run with a current held-out result in ``folders`` (variant or
    task folders, as for ``compare.py``) under ``other``'s settings.

    Raises TransferError when a task's runs are of another environment than ``other`` or
    when a run has no current ``heldoutS`` (its episodes are what is compared);
    :class:`~evorobotpy3.analysis.results.ResultsError` for unreadable folders."""
    rows: list[TransferRow] = []
    environment = other.environment
    for task_results in results.load_tasks(folders):
        for variant in task_results.variants:
            for run in variant.runs:
                if run.environment != environment:
                    raise TransferError(
                        f"{variant.folder}: its runs are of environment '{run.environment}', "
                        f"the settings given are of '{environment}'")
                if run.heldout is None:
                    raise TransferError(
                        f"{variant.folder}: seed {run.seed} has no current held-out result "
                        f"({run.heldout_problem or 'missing'}); run es.py ... --resume in "
                        "that folder to compute it")
        task = other.build_task()
        try:
            for variant in task_results.variants:
                for run in variant.runs:
                    genome = variant.folder / f"bestgS{run.seed}.npy"
                    try:
                        params = load_genome(task, genome)
                    except ValueError as err:
                        raise TransferError(f"{err} (under the settings given)") from None
                    value = _fitness(task, params, run.seed, run.heldout.episodes)
                    rows.append(TransferRow(task_results.name, variant.label, run.seed,
                                            run.heldout.episodes, run.heldout.mean, value))
                    notify(f"{task_results.name} {variant.label} seed {run.seed}: held-out F "
                           f"{run.heldout.mean:.6g} own, {value:.6g} under the settings given")
        finally:
            task.close()
    if not rows:
        raise TransferError("no finished runs in " + ", ".join(str(f) for f in folders))
    return rows


def transfer_csv(rows: Sequence[TransferRow]) -> str:
    """One line per run: task, variant, seed, episodes, both held-out F and their difference."""
    lines = ["task,variant,seed,episodes,heldout_own,heldout_other,other_minus_own"]
    for r in rows:
        lines.append(f"{r.task},{r.variant},{r.seed},{r.episodes},{r.own!r},{r.other!r},"
                     f"{r.other - r.own!r}")
    return "\n".join(lines) + "\n"


def _p(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{value:.4g}"


def _mean_std(values: Sequence[float]) -> str:
    summary = stats.summarize(values)
    return f"{summary.mean:.4f} ± {summary.std:.4f}"


def transfer_table(rows: Sequence[TransferRow], own: str, other: str) -> str:
    """The Markdown summary: per task and variant both means (± std over the runs, ddof 0),
    the mean change and the paired Wilcoxon signed-rank p; then the between-variant tests
    under each setting.  ``own``/``other`` name the two settings in the headers."""
    out = [f"# Held-out F under the runs' own settings ({own}) and under {other}", ""]
    for task in sorted({r.task for r in rows}):
        mine = [r for r in rows if r.task == task]
        labels = sorted({r.variant for r in mine})
        out += [f"## {task}", "",
                f"| variant | n | {own} | {other} | change | Wilcoxon p (paired) |",
                "|---|---|---|---|---|---|"]
        groups_own, groups_other = {}, {}
        for label in labels:
            runs = [r for r in mine if r.variant == label]
            a = [r.own for r in runs]
            b = [r.other for r in runs]
            groups_own[label], groups_other[label] = a, b
            change = float(np.mean(np.subtract(b, a)))
            out.append(f"| {label} | {len(runs)} | {_mean_std(a)} | {_mean_std(b)} | "
                       f"{change:+.4f} | {_p(stats.wilcoxon_paired(a, b))} |")
        out.append("")
        for name, groups in ((own, groups_own), (other, groups_other)):
            test = stats.compare_groups(groups)
            if test.method == "none":
                continue
            pairs = "; ".join(f"{a} vs {b} p = {_p(p)}" for (a, b), p in
                              sorted(test.pairwise.items()))
            omnibus = ("" if test.method == "mann-whitney"
                       else f"Kruskal–Wallis p = {_p(test.pvalue)}, Dunn ({test.correction}): ")
            out.append(f"* between variants under {name} ({test.method}): {omnibus}{pairs}")
        out.append("")
    out.append("Each run's final best genome on the episodes of its own held-out "
               "evaluation (heldoutS<seed>.json), under both settings; std over runs, ddof 0.")
    return "\n".join(out) + "\n"


def write_transfer(rows: Sequence[TransferRow], folder: Path, own: str, other: str
                   ) -> list[Path]:
    """Write ``transfer.csv`` and ``transfer.md`` into ``folder`` (each replaced atomically)."""
    folder.mkdir(parents=True, exist_ok=True)
    written = [folder / "transfer.csv", folder / "transfer.md"]
    runfiles.write_text(written[0], transfer_csv(rows))
    runfiles.write_text(written[1], transfer_table(rows, own, other))
    return written
