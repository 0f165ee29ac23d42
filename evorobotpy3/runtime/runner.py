"""What ``bin/es.py`` does, as library functions: describe, evolve (grids, replications,
resume), post-evaluate.  Nothing here prints; messages go to a callback.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import seeds
from ..config import TIMEOUT_FACTOR, TIMEOUT_FLOOR, Experiment
from ..heldout import HeldOut, file_digest, heldout_episodes, read_heldout
from ..heldout import dumps as heldout_text
from ..machine import machine, machine_key
from ..options import ConfigError
from ..safefiles import JSONFileError, open_regular, printable, read_json_object
from ..task import Task
from ..variants import PAPER_VARIANTS, parse_label, variant_label
from . import runfiles
from .checkpoint import settings_change
from .evaluation import Evaluator, SerialEvaluator
from .evaluators import create_evaluator
from .evoalgo import Progress, Run, RunSummary, step_budget
from .folder import foreign_runs_message, read_run_summary

__all__ = ["PostEvaluation", "RunOutcome", "describe", "evaluate_heldout", "evolve",
           "existing_run_message", "find_genome", "format_value", "grid_cell", "load_genome",
           "parse_variants", "post_evaluate", "post_evaluation_seed", "preflight",
           "write_experiment_ini"]


def parse_variants(text: str, exp: Experiment) -> list[tuple[str, Experiment]]:
    """Turn ``all`` or a comma-separated list of variant labels into experiments.

    ``CMA-ES_swd`` means algo CMA-ES with symmetric = 1 and wdecay = 1; other algorithm
    names (``hillclimber``, ``OpenAI-ES``) are taken as they are.  Each variant is
    :meth:`Experiment.with_algo` of ``exp`` (which [ALGO] values carry over is said there).
    """
    labels = list(PAPER_VARIANTS) if text.strip() == "all" else [
        t.strip() for t in text.split(",") if t.strip()]
    if not labels:
        raise ConfigError("--variants: give 'all' or a comma-separated list such as "
                          "CMA-ES,CMA-ES_s")
    out: list[tuple[str, Experiment]] = []
    given: dict[str, str] = {}
    for label in labels:
        algo, overrides = parse_label(label)
        try:
            variant = exp.with_algo(overrides, algo=algo)
        except ConfigError as err:
            raise ConfigError(f"--variants {label}: {err.message}", err.file, err.section,
                              err.option) from None
        resolved = variant_label(variant.algo, variant.algo_opts)
        if resolved in given:
            raise ConfigError(f"--variants {text.strip()}: {resolved} is listed twice (as "
                              f"'{given[resolved]}' and '{label}'); each variant runs once, "
                              "into its own subfolder: list it once")
        given[resolved] = label
        out.append((resolved, variant))
    return out


def grid_cell(index: int, n_variants: int, n_seeds: int) -> tuple[int, int]:
    """Cell ``index`` of the variants × seeds grid as (variant position, seed position).

    One job-array task per cell, seed-major: cells 0 … n_variants − 1 are the first seed of
    every variant, the next n_variants the second seed, and so on, so a study whose array
    is cut short holds as many seeds of every variant.  Raises ValueError outside
    0 … n_variants × n_seeds − 1.
    """
    cells = n_variants * n_seeds
    if not 0 <= index < cells:
        raise ValueError(f"--array-index {index}: outside the grid of {n_variants} "
                         f"variant(s) × {n_seeds} seed(s); allowed 0 to {cells - 1}")
    seed, variant = divmod(index, n_variants)
    return variant, seed


def describe(exp: Experiment, task: Task) -> list[str]:
    """The resolved experiment, for ``--info``: every option, where its value came from,
    and, for an automatic setting, the value used (``samplesize 0 -> 26``)."""
    lines = [f"experiment   {exp.path}", f"environment  {exp.environment}"]
    lines += [f"             {line}" for line in task.describe()]
    lines.append(f"parameters   {task.nparams}")
    k = exp.strategy_cls.evaluations_per_generation(task.nparams, exp.strategy_opts)
    used = exp.resolved_strategy_options(task.nparams)
    lines.append(f"algorithm    {exp.algo} ({variant_label(exp.algo, exp.algo_opts)})")
    for section, values in (("EXP", exp.exp_opts), ("ALGO", exp.algo_opts),
                            ("POLICY", exp.policy_opts), ("ENV", exp.env_opts)):
        if not values:
            continue
        lines.append(f"[{section}]")
        for name, value in values.items():
            shown = f"{value!s}"
            if section == "ALGO" and name in used and used[name] != value:
                shown += f" -> {format_value(used[name])}"
            elif section == "EXP" and name == "worker_timeout" and value == 0:
                shown += (f" -> {TIMEOUT_FACTOR:g} x the slowest job, at least "
                          f"{TIMEOUT_FLOOR:g} s")
            lines.append(f"  {name:<20} {shown:<14} ({exp.sources.get((section, name), '?')})")
        if section == "ALGO" and exp.unused_opts:
            lines.append(f"  not used by {exp.algo}:")
            for name, value in exp.unused_opts.items():
                lines.append(f"  {name:<20} {value!s:<14} "
                             f"({exp.sources.get(('ALGO', name), '?')}; "
                             f"{exp.unused_reason(name)})")
    budget = step_budget(exp)
    lines.append(f"evaluations  {k} per generation x {task.episodes} episode(s), "
                 f"post-evaluation {task.pepisodes} episode(s)")
    lines.append(f"budget       {budget} environment steps "
                 f"(maxmsteps {exp.algo_opts['maxmsteps']})")
    return lines


def format_value(value: object) -> str:
    """A resolved option value for people: floats with 6 significant digits."""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


@dataclass
class RunOutcome:
    """What happened to one replication."""

    seed: int
    folder: Path
    status: str  # "finished", "skipped", "interrupted"
    summary: RunSummary | None


def _completed_steps(paths: runfiles.RunPaths, exp: Experiment) -> int | None:
    """Steps of the run of ``paths`` if it finished with the settings of ``exp`` (its
    budget may have been smaller), else None."""
    try:
        payload = read_run_summary(paths.json)
    except JSONFileError:
        return None
    if payload.get("finished") is True and payload["fingerprint"] == exp.fingerprint():
        return int(payload.get("steps", 0))
    return None


def existing_run_message(paths: runfiles.RunPaths, exp: Experiment) -> str:
    """What the files already in ``paths`` hold, and what can be done with them: finished
    or not, with the same settings as ``exp`` or which ones differ, and which of
    ``--resume``, ``--force`` or another ``-o`` folder applies."""
    where = f"{paths.folder}: seed {paths.seed}"
    try:
        payload = read_run_summary(paths.json)
    except JSONFileError as err:
        if os.path.lexists(paths.json):
            return (f"{err}; so what seed {paths.seed} holds cannot be checked: repair or "
                    "remove that file, use --force to start the seed again, or use another "
                    "-o folder")
        payload = {}
    checkpoint: dict[str, np.ndarray] = {}
    if paths.checkpoint.exists():
        with contextlib.suppress(ValueError):
            checkpoint = runfiles.load_checkpoint(paths.checkpoint)
    fingerprint = payload.get("fingerprint", str(checkpoint.get("fingerprint", "")))
    saved = payload.get("settings")
    if saved is None and "settings" in checkpoint:
        saved = str(checkpoint["settings"])
    if not fingerprint:
        return (f"{where} has files of an earlier run that cannot be read (no runS.json or "
                f"checkpoint); use another -o folder, or --force to replace them")
    same = fingerprint == exp.fingerprint()
    change = "" if same else settings_change(
        saved if isinstance(saved, str) else json.dumps(saved or {}), exp.settings())
    if payload.get("finished") is True:
        done = int(payload.get("steps", 0))
        if same:
            return (f"{where} finished {done} steps with the same settings; maxmsteps now "
                    f"asks for {step_budget(exp)}: use --resume to extend it, or --force to "
                    "start it again")
        return (f"{where} holds a finished run with other settings ({change}); use another "
                "-o folder, or --force to replace it")
    if not checkpoint:
        return (f"{where} has an unfinished run without a usable checkpoint to resume from; "
                "use another -o folder, or --force to start it again")
    state = (f" (generation {int(checkpoint['gen'])}, {int(checkpoint['steps'])} steps)"
             if "gen" in checkpoint and "steps" in checkpoint else "")
    if same:
        return (f"{where} has an unfinished run{state} with the same settings; use "
                "--resume to continue it, or --force to start it again")
    return (f"{where} has an unfinished run{state} with other settings ({change}); use "
            "another -o folder, or --force to replace it (to continue it with --resume, "
            "restore those settings)")


def _finished(paths: runfiles.RunPaths, exp: Experiment) -> bool:
    """The run of ``paths`` is complete for ``exp`` (same settings, budget reached)."""
    steps = _completed_steps(paths, exp)
    return steps is not None and steps >= step_budget(exp)


def _check_seeds(run_seeds: Sequence[int]) -> None:
    """Every seed a run seed (ValueError otherwise); a range is checked at its ends."""
    if isinstance(run_seeds, range) and run_seeds.step == 1:
        if run_seeds:
            seeds.check_run_seeds(run_seeds[0], len(run_seeds))
        return
    for seed in run_seeds:
        seeds.check_run_seeds(int(seed))


#: The name of a run file of some seed (the outputs of :class:`runfiles.RunPaths`).
_RUN_FILE = re.compile(
    r"^(?:checkpointS|statS|bestS|bestgS|S|runS|heldoutS)(\d+)\.(?:npz|npy|fit|json)$")


def _finished_count(folder: Path, run_seeds: Sequence[int], exp: Experiment) -> int:
    """How many of ``run_seeds`` already finished in ``folder``: only the run summaries the
    folder holds are read, so a large range of seeds costs nothing."""
    try:
        names = [p.name for p in Path(folder).glob("runS*.json")]
    except OSError:
        return 0
    done = 0
    for name in names:
        text = name[len("runS"):-len(".json")]
        if text.isdigit() and int(text) in run_seeds and _finished(
                runfiles.RunPaths(folder, int(text)), exp):
            done += 1
    return done


def _seeds_with_files(folder: Path, run_seeds: Sequence[int],
                      pattern: re.Pattern[str] = _RUN_FILE) -> list[int]:
    """The seeds of ``run_seeds`` that have any run file (or, with another ``pattern``,
    such a file) in ``folder`` (one folder listing, so a large range of seeds costs
    nothing)."""
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    found = set()
    for name in names:
        match = pattern.match(name)
        if match and int(match.group(1)) in run_seeds:
            found.add(int(match.group(1)))
    return sorted(found)


#: The name of a run's lock file.
_LOCK_FILE = re.compile(r"^\.lockS(\d+)$")


def _check_locks(folder: Path, run_seeds: Sequence[int], held: bool) -> None:
    """Refuse (RuntimeError) a lock of ``run_seeds`` that is not a regular file (a link, a
    folder, a FIFO: never followed or opened) and, with ``held``, one a live process
    holds; before anything is written."""
    for seed in _seeds_with_files(folder, run_seeds, _LOCK_FILE):
        paths = runfiles.RunPaths(folder, seed)
        problem = runfiles.lock_problem(paths.lock)
        if problem:
            raise RuntimeError(problem)
        holder = runfiles.lock_holder(paths) if held else None
        if holder:
            raise RuntimeError(runfiles.held_message(paths.lock, seed, holder))


def preflight(exp: Experiment, folder: Path, run_seeds: Sequence[int],
              check_folder: bool = True, resume: bool = False, force: bool = False) -> int:
    """Everything that can fail before evolution starts, checked before anything is
    written: the seeds are run seeds, the task and the strategy can be built from the
    settings (and the strategy's state fits in memory), no seed's earlier files would need
    ``resume`` or ``force`` that were not given, no other process runs one of them, the
    folder holds no run of other settings (:func:`~.folder.foreign_runs_message`), and the
    output folder exists or can be created (its first run creates it), can be written and
    has room for the runs' files.
    ``run_seeds`` may be a large range: only the files the folder holds are read.
    Returns the number of parameters.

    Raises ConfigError (settings, earlier files) or ValueError (seeds, folder)."""
    _check_seeds(run_seeds)
    task = exp.build_task()
    try:
        pending = len(run_seeds) - _finished_count(folder, run_seeds, exp)
        run = Run(exp, task, run_seeds[0] if run_seeds else 1, folder, SerialEvaluator(task))
        if check_folder:
            runfiles.check_output_folder(folder, run.estimated_file_bytes() * pending)
        _check_locks(folder, run_seeds, held=not (resume or force))
        if not (resume or force):
            for seed in _seeds_with_files(folder, run_seeds):
                paths = runfiles.RunPaths(folder, seed)
                if not _finished(paths, exp):
                    raise ConfigError(existing_run_message(paths, exp))
        problem = foreign_runs_message(folder, exp, exclude=run_seeds)
        if problem:
            raise ConfigError(problem)
        return task.nparams
    finally:
        task.close()


def evolve(exp: Experiment, run_seeds: Sequence[int], folder: Path, workers: int = 1,
           resume: bool = False, force: bool = False,
           progress: Callable[[Progress], None] | None = None,
           notify: Callable[[str], None] = lambda _m: None,
           stop: Callable[[], bool] = lambda: False,
           evaluator: Evaluator | None = None) -> Iterator[RunOutcome]:
    """Run the replications ``run_seeds`` into ``folder``; yields one outcome per seed.

    Existing runs are never overwritten silently: a finished run of the same experiment is
    skipped; an interrupted one needs ``resume`` (continue) or ``force`` (start again).
    With ``resume``, finished replications are skipped, the interrupted one continues from
    its checkpoint and those not begun start from the beginning.  Every finished run, a
    skipped one included, gets its held-out evaluation if it lacks a current one
    (:func:`evaluate_heldout`), so running a study's command again completes its folder.
    Each run holds its lock (:class:`runfiles.RunLock`, checked before every save); at its
    first save the folder is checked again for runs of other settings and
    ``experiment.ini`` is written (:class:`_SaveGuard`).
    """
    folder = Path(folder)
    _check_seeds(run_seeds)
    task = exp.build_task()
    own_evaluator = evaluator is None
    if evaluator is None:
        evaluator = create_evaluator(exp, task, workers, notify=notify)
    if not evaluator.is_root:  # MPI ranks other than 0 stay silent
        notify = lambda _m: None  # noqa: E731
    fresh_state = {k: np.array(v, copy=True) for k, v in task.get_state().items()}
    try:
        for seed in run_seeds:
            paths = runfiles.RunPaths(folder, seed)
            if _finished(paths, exp) and not force:
                notify(f"Seed {seed}: already finished in {folder}, skipped")
                evaluator.on_root(_tidy_finished, exp, paths, task.nparams)
                evaluate_heldout(exp, task, evaluator, paths, notify, stop)
                yield RunOutcome(seed, folder, "skipped", None)
                continue
            with contextlib.ExitStack() as held:
                lock = evaluator.on_root(_take_lock, held, paths, notify)
                if evaluator.agree_any(evaluator.is_root and not force
                                       and _finished(paths, exp)):
                    notify(f"Seed {seed}: finished by another job meanwhile, skipped")
                    outcome = RunOutcome(seed, folder, "skipped", None)
                else:
                    guard = _SaveGuard(exp, task.nparams, paths, lock, run_seeds)
                    outcome = _one_run(exp, task, fresh_state, paths, evaluator, resume,
                                       force, progress, notify, stop, guard)
            yield outcome
            if outcome.status == "interrupted":
                return
            evaluate_heldout(exp, task, evaluator, paths, notify, stop)
    finally:
        if own_evaluator:
            evaluator.close()
        task.close()


def _take_lock(held: contextlib.ExitStack, paths: runfiles.RunPaths,
               notify: Callable[[str], None]) -> runfiles.RunLock:
    """Take the run's lock (rank 0, through :meth:`Evaluator.on_root`), released when
    ``held`` closes."""
    paths.folder.mkdir(parents=True, exist_ok=True)
    return held.enter_context(runfiles.RunLock(paths, notify))


def _tidy_finished(exp: Experiment, paths: runfiles.RunPaths, nparams: int) -> None:
    """What a finished run's folder gets when the run is skipped: no temporaries, and the
    folder's experiment.ini (rank 0)."""
    _remove_leftovers(paths)
    _write_folder_ini(exp, paths, nparams)


class _SaveGuard:
    """What happens before each save of a run (rank 0): the run's lock is checked
    (:meth:`runfiles.RunLock.verify`); at the first save, the folder is checked again for
    runs of other settings (another job may have started one since the preflight; the
    seeds of this command are left to their own checks) and ``experiment.ini`` is written,
    so a run that fails before its first save leaves no file."""

    def __init__(self, exp: Experiment, nparams: int, paths: runfiles.RunPaths,
                 lock: runfiles.RunLock | None, run_seeds: Sequence[int]) -> None:
        self.exp, self.nparams, self.paths = exp, nparams, paths
        self.lock, self.run_seeds = lock, run_seeds
        self.first = True

    def __call__(self) -> None:
        if self.lock is not None:
            self.lock.verify()
        if not self.first:
            return
        problem = foreign_runs_message(self.paths.folder, self.exp, exclude=self.run_seeds)
        if problem:
            raise runfiles.RunFileError(f"{problem} (found before the first save of seed "
                                        f"{self.paths.seed}, of which nothing was written)")
        _write_folder_ini(self.exp, self.paths, self.nparams)
        self.first = False


def _write_folder_ini(exp: Experiment, paths: runfiles.RunPaths, nparams: int) -> None:
    """:func:`write_experiment_ini`, a failure as a :class:`runfiles.RunFileError`."""
    try:
        write_experiment_ini(exp, paths.folder, nparams)
    except OSError as err:
        raise runfiles.RunFileError(
            f"{paths.folder / 'experiment.ini'}: cannot write ({err.strerror or err}); "
            f"nothing of seed {paths.seed} was written this time: fix the cause, then run "
            "the same command again (with --resume if it was resuming)") from None


def _remove_leftovers(paths: runfiles.RunPaths) -> None:
    """Remove the temporaries of the run's files and of the folder's experiment.ini that
    a write cut short by SIGKILL left (also when the run itself had finished: the kill may
    have hit its held-out result or the folder's experiment.ini)."""
    for output in (*paths.outputs, paths.folder / "experiment.ini"):
        runfiles.remove_temporaries(output)


def _remove_outputs(paths: runfiles.RunPaths) -> None:
    """Remove the run's files (``--force`` without ``--resume``: the run starts anew)."""
    for stale in paths.outputs:
        stale.unlink(missing_ok=True)


def _one_run(exp: Experiment, task: Task, fresh_state: dict, paths: runfiles.RunPaths,
             evaluator: Evaluator, resume: bool, force: bool,
             progress: Callable[[Progress], None] | None, notify: Callable[[str], None],
             stop: Callable[[], bool], guard: Callable[[], None] = lambda: None
             ) -> RunOutcome:
    """One replication, with the run's lock held; ``guard`` runs before each save."""
    seed, folder = paths.seed, paths.folder
    evaluator.on_root(_remove_leftovers, paths)
    started = any(p.exists() for p in paths.outputs)
    if started and not (resume or force):
        raise ConfigError(existing_run_message(paths, exp))
    if resume and started and not paths.checkpoint.exists() and not force:
        other = _completed_steps(paths, exp) is None and os.path.lexists(paths.json)
        if other:  # files of other settings, or unreadable, and nothing to resume from
            raise ConfigError(existing_run_message(paths, exp))
    if force and not resume:
        evaluator.on_root(_remove_outputs, paths)
    task.set_state(fresh_state)
    evaluator.set_task_state(task.get_state())
    run = Run(exp, task, seed, folder, evaluator, progress)
    run.should_stop = stop
    run.before_save = guard
    if resume and paths.checkpoint.exists():
        run.load_checkpoint()
        notify(f"Seed {seed}: resuming at generation {run.gen}, {run.steps} steps")
        run.earlier_machines = _earlier_machines(paths)
        if run.earlier_machines and evaluator.is_root:
            before = machine_key(run.earlier_machines[-1])
            if before != machine_key(machine()):
                notify(f"Seed {seed}: warning: begun on another machine ({before}); this one "
                       f"is {machine_key(machine())}: the continuation is valid but will not "
                       "be byte-identical to an uninterrupted run there")
    elif resume:
        notify(f"Seed {seed}: no checkpoint in {folder}, starting from the beginning")
    summary = run.run()
    status = "finished" if summary.steps >= run.budget else "interrupted"
    return RunOutcome(seed, folder, status, summary)


def _write_heldout(paths: runfiles.RunPaths, record: HeldOut) -> None:
    """Write ``heldoutS<seed>.json`` (rank 0), a failure as a :class:`runfiles.RunFileError`."""
    try:
        runfiles.write_text(paths.heldout, heldout_text(record))
    except OSError as err:
        raise runfiles.RunFileError(
            f"{paths.heldout}: cannot write ({err.strerror or err}); the run's own files "
            "are intact; fix the cause, then run the same command again") from None


def _heldout_is_current(paths: runfiles.RunPaths, episodes: int) -> bool:
    """Whether ``heldoutS<seed>.json`` scores the run's present ``bestgS`` on ``episodes``
    episodes (a missing, damaged or stale file is not: it is computed again)."""
    try:
        record = read_heldout(paths.heldout)
        return (record.seed == paths.seed and record.episodes == episodes
                and record.genome == paths.bestg.name
                and record.genome_sha256 == file_digest(paths.bestg))
    except (OSError, ValueError):
        return False


def evaluate_heldout(exp: Experiment, task: Task, evaluator: Evaluator,
                     paths: runfiles.RunPaths, notify: Callable[[str], None] = lambda _m: None,
                     stop: Callable[[], bool] = lambda: False) -> HeldOut | None:
    """Evaluate a finished run's final best genome (``bestgS``) on ``[EXP] heldout`` fresh
    episodes and write ``heldoutS<seed>.json`` (see :mod:`evorobotpy3.heldout`); returns
    the result, or None when there is nothing to do: the file is current, held-out
    evaluation is off (``heldout = 0``), the run has no best post-evaluated genome, or a
    stop was requested.  The episodes are jobs of ``evaluator`` (``-w N``, MPI: every rank
    calls this and decides alike); their steps are not part of the run's budget."""
    episodes = heldout_episodes(int(exp.exp_opts.get("heldout", 0)), task.deterministic)
    if episodes == 0:
        return None
    stale = evaluator.is_root and paths.bestg.is_file() and not _heldout_is_current(
        paths, episodes)
    if not evaluator.agree_any(stale) or evaluator.agree_any(stop()):
        return None
    params = load_genome(task, paths.bestg)
    evaluator.set_task_state(task.get_state())
    jobs = [seeds.heldout_seed(paths.seed, t) for t in range(episodes)]
    results = evaluator.evaluate(np.repeat(params[None, :], episodes, axis=0), jobs, 1)
    fitness = tuple(float(r.fitness) if r.invalid == 0 and np.isfinite(r.fitness)
                    else -np.inf for r in results)
    record = HeldOut(paths.seed, paths.bestg.name, file_digest(paths.bestg), fitness,
                     tuple(int(r.steps) for r in results), task.deterministic)
    evaluator.on_root(_write_heldout, paths, record)
    kind = "one episode (deterministic task)" if task.deterministic else (
        f"{episodes} held-out episodes")
    notify(f"Seed {paths.seed}: held-out F {record.mean:.6g} (std {record.std:.3g}) on "
           f"{kind} -> {paths.heldout}")
    return record


def _earlier_machines(paths: runfiles.RunPaths) -> list[dict]:
    """The machines the previous sessions of a run ran on, from its runS.json (``machines``,
    or the provenance's machine of files written before that list existed)."""
    try:
        payload = read_json_object(paths.json, "run summary")
    except ValueError:
        return []
    listed = payload.get("machines")
    if isinstance(listed, list):
        return [m for m in listed if isinstance(m, dict)]
    single = (payload.get("provenance") or {}).get("machine") if isinstance(
        payload.get("provenance"), dict) else None
    return [single] if isinstance(single, dict) else []


@dataclass
class PostEvaluation:
    """Fitness of each test episode of a saved genome."""

    fitness: list[float]
    steps: list[int]

    @property
    def mean(self) -> float:
        return float(np.mean(self.fitness))


def find_genome(path: Path, folder: Path | None = None) -> Path:
    """The genome file ``-g path`` names: inside the ``-o`` folder if it is there, else
    ``path`` itself (so ``-g bestgS1.npy -o runs`` never picks up a stray file of the
    current folder); ValueError if neither exists."""
    path = Path(path)
    if folder is not None and not path.is_absolute() and (Path(folder) / path).exists():
        return Path(folder) / path
    if path.exists():
        return path
    where = f" in {folder} or" if folder is not None and not path.is_absolute() else ""
    raise ValueError(f"{path}: no such genome file{where} as a path")


#: The run seed in the name of a saved genome: bestgS7.npy, bestS7.npy.
_GENOME_SEED = re.compile(r"^bestg?S(\d+)\.npy$")


def post_evaluation_seed(path: Path, given: int | None) -> tuple[int, str]:
    """The run seed whose test episodes ``-p`` uses, and why: ``-s`` when given, else the
    seed in the file's name (``bestgS7.npy`` → 7, so the run's ``bestgfit`` is
    reproduced), else 1."""
    if given is not None:
        return int(given), "-s"
    match = _GENOME_SEED.match(Path(path).name)
    if match:
        return int(match.group(1)), "the seed in the file name; -s overrides"
    return 1, "the default; give -s to choose"


def load_genome(task: Task, path: Path, folder: Path | None = None) -> np.ndarray:
    """Load a saved genome (:func:`find_genome`) and apply its suffix.

    Refused with a ValueError: anything but a 1-D numeric .npy array, pickled objects,
    a wrong length, and NaN or infinite values."""
    candidate = find_genome(path, folder)
    array = runfiles.load_array(candidate)
    if array.ndim != 1:
        raise ValueError(f"{candidate}: a genome is a 1-D array, this one has shape "
                         f"{array.shape}")
    bad = int(np.count_nonzero(~np.isfinite(array.astype(np.float64))))
    if bad:
        raise ValueError(f"{candidate}: {bad} of its {array.size} values are NaN or infinite")
    try:
        return task.split_genome(array.astype(np.float64))
    except ValueError as err:
        raise ValueError(f"{candidate}: {err}") from None


def post_evaluate(exp: Experiment, task: Task, params: np.ndarray, run_seed: int,
                  episodes: int | None = None) -> PostEvaluation:
    """Evaluate ``params`` on the run's fixed test episodes (pepisodes, else episodes)."""
    n = episodes or task.pepisodes or task.episodes
    results = [task.evaluate(params, seeds.test_seed(run_seed, t), 1) for t in range(n)]
    return PostEvaluation([r.fitness for r in results], [r.steps for r in results])


def write_experiment_ini(exp: Experiment, folder: Path, nparams: int | None = None) -> Path:
    """Write the resolved experiment (every value, defaults included) as ``experiment.ini``.

    The file makes a result folder self-describing and re-runnable with ``-f``: it
    describes the folder's runs (a folder holds one experiment, see
    :mod:`~evorobotpy3.runtime.folder`), so an existing one whose values differ (the
    first, comment, line aside) is replaced, and one that matches is left untouched.
    With ``nparams``, each automatic setting carries the value used as a comment
    (``samplesize = 0  # used: 26``); the options of other algorithms that the file gave
    are kept as comments, since this algorithm does not use them.
    """
    target = Path(folder) / "experiment.ini"
    used = exp.resolved_strategy_options(nparams) if nparams else {}
    size = f"; {nparams} parameters" if nparams else ""
    lines = [f"# resolved from {printable(exp.path)} "
             f"({variant_label(exp.algo, exp.algo_opts)}){size}",
             "[EXP]", f"environment = {exp.environment}", f"algo = {exp.algo}"]
    lines += [f"{k} = {v}" for k, v in exp.exp_opts.items()]
    for section, values in (("ALGO", exp.algo_opts), ("POLICY", exp.policy_opts),
                            ("ENV", exp.env_opts)):
        if not values:
            continue
        lines += ["", f"[{section}]"]
        for name, value in values.items():
            line = f"{name} = {value}"
            if section == "ALGO" and name in used and used[name] != value:
                line += f"  # used: {used[name]!r}"
            lines.append(line)
        if section == "ALGO" and exp.unused_opts:
            lines.append(f"# not used by {exp.algo}:")
            lines += [f"# {name} = {value}" for name, value in exp.unused_opts.items()]
    if _same_values(target, lines):
        return target
    runfiles.write_text(target, "\n".join(lines) + "\n")
    return target


def _same_values(target: Path, lines: list[str]) -> bool:
    """Whether the file ``target`` holds ``lines`` past their first (the comment naming
    where they were resolved from, which depends on the path given)."""
    try:
        with open_regular(target, "an experiment.ini", "absent") as handle:
            present = handle.read(1 << 20).decode("utf-8").splitlines()
    except (ValueError, OSError):
        return False
    return present[1:] == lines[1:]

