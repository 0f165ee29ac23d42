"""The generation loop shared by every algorithm (written once, here).

One generation::

    X   = strategy.ask(sampling_rng(seed, gen))        # k × d candidates
    R   = evaluator.evaluate(X, candidate seeds, episodes)
    strategy.tell(fitness)                              # the update, weight decay included
    best-so-far bookkeeping; post-evaluation of the generation's best on fixed test seeds
    (collecting normalisation data within a 1 % episode budget); normaliser refresh;
    stat row; progress callback; periodic atomic save of the run files and checkpoint

The budget counts environment steps of every episode, post-evaluation included
(evorobotpy's ``maxmsteps``); it is checked before each generation, so the last one may
overshoot.  All randomness is a pure function of (run seed, generation, index), which is
what makes a resumed run, or a run on any number of workers, bit-identical.
"""

from __future__ import annotations

import os
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import seeds
from ..blas import single_blas_thread
from ..config import SAVE_COST_SHARE, SAVE_EVERY_GENERATIONS, Experiment
from ..machine import machine, machine_key
from ..options import ConfigError
from ..statrow import AVGFIT, BESTSAM, STAT_WIDTH, WEIGHTSIZE, format_row
from ..strategies.strategy import Strategy
from ..task import Task
from ..variants import variant_label
from . import checkpoint, runfiles
from .evaluation import Evaluator, StopRequested
from .provenance import provenance
from .restarts import RestartRule

__all__ = ["MEMORY_STATE_COPIES", "NORM_EPISODE_SHARE", "Progress", "Run", "RunSummary",
           "available_memory", "check_memory", "hms", "step_budget"]

#: The memory a run needs is this many times its strategy's state (the state, the copy a
#: save takes, the archive being built and its bytes), plus one generation's candidates.
MEMORY_STATE_COPIES = 4

#: Share of the generation's evaluation episodes that post-evaluation may spend collecting
#: observation statistics (evorobotpy: 1 %).
NORM_EPISODE_SHARE = 0.01


@dataclass
class Progress:
    """What the loop reports after each generation (the bin/ script formats it).

    ``eta`` is the estimated time left in seconds (None until it can be estimated): the
    steps left divided by the rate measured since the end of this session's first
    generation, so start-up (process spawning, first compilations) is not counted."""

    seed: int
    gen: int
    steps: int
    budget: int
    bestfit: float
    bestgfit: float
    bestsam: float
    avgfit: float
    weightsize: float
    elapsed: float
    invalid: int
    eta: float | None = None
    #: set in the generation after which a restart began: its number, samplesize, rules
    restart: tuple[int, int, tuple[str, ...]] | None = None

    def line(self) -> str:
        """evorobotpy's progress line (the fields of ``S<seed>.fit``), plus the elapsed time,
        the estimate of the time left and, when there were any, the invalid episodes."""
        row = np.array([self.steps, self.bestfit, self.bestgfit, self.bestsam, self.avgfit,
                        self.weightsize])
        eta = "-" if self.eta is None else hms(max(self.eta, 0.0))
        text = (f"{_head(self.seed, self.gen, self.steps, self.budget)} "
                f"{format_row(row, self.budget)} elapsed {hms(self.elapsed)} eta {eta}")
        if self.invalid:
            text += f" invalid-episodes {self.invalid}"
        if self.restart is not None:
            number, lam, rules = self.restart
            text += f" restart {number} ({', '.join(rules)}): samplesize {lam}"
        return text


def _head(seed: int, gen: int, steps: int, budget: int) -> str:
    """``Seed 1 (45.2%) gen 12``: the share of the budget may pass 100 % (the budget is
    checked before each generation, and the last one runs to its end)."""
    return f"Seed {seed} ({100.0 * steps / budget:.1f}%) gen {gen}"


@dataclass
class RunSummary:
    """Final numbers of a run."""

    seed: int
    generations: int
    steps: int
    bestfit: float
    bestgfit: float
    wall_time: float
    folder: Path
    resumed: bool


def step_budget(exp: Experiment) -> int:
    """The run's budget in environment steps (``maxmsteps`` millions)."""
    return int(round(exp.algo_opts["maxmsteps"] * 1e6))


def available_memory() -> int:
    """Bytes of memory this process can still get: the kernel's MemAvailable (Linux),
    else the physical memory, capped by an address-space limit (``ulimit -v``)."""
    avail = 0
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        avail = 0
    if not avail:
        try:
            avail = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError):
            avail = 1 << 62
    soft, _hard = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        avail = min(avail, int(soft))
    return avail


def check_memory(exp: Experiment, task: Task, overrides: dict[str, Any] | None = None) -> None:
    """Refuse, before anything is allocated, a strategy whose state at the task's number of
    parameters does not fit in the memory available (ConfigError naming the file and the
    option that sets the size, with what it would need).  ``overrides``: options of a
    later search (restarts: its larger samplesize) in place of the file's."""
    d = int(task.nparams)
    cls = exp.strategy_cls
    opts = {**exp.strategy_opts, **(overrides or {})}
    state = cls.state_nbytes(d, opts)
    candidates = 8 * d * cls.evaluations_per_generation(d, opts)
    need = MEMORY_STATE_COPIES * state + candidates
    avail = available_memory()
    if need <= avail:
        return
    shapes = cls.state_shapes(d, opts)
    big = max(shapes, key=lambda k: int(np.prod(shapes[k], dtype=object)), default="")
    what = f" (its largest, {big}, is {' x '.join(map(str, shapes[big]))})" if big else ""
    section, option = (getattr(task, "size_options", ()) or ((None, None),))[0]
    if overrides:
        section, option = "ALGO", "restarts"
        what += f" at the last restart's samplesize {overrides['samplesize']}"
    raise ConfigError(f"{exp.algo} on {d} parameters would need about {_gb(need)} of memory: "
                      f"{MEMORY_STATE_COPIES} x its state of {_gb(state)}{what} plus "
                      f"{_gb(candidates)} of candidates; {_gb(avail)} are available",
                      exp.path, section, option)


def _gb(nbytes: int) -> str:
    return f"{nbytes / 1e9:.3g} GB"


def hms(seconds: float) -> str:
    """A duration for people: ``4m05s``, ``2h03m04s``."""
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"


class Run:
    """One replication: an experiment, a seed, an output folder and an evaluator.

    The loop's state is the attributes :data:`checkpoint.LOOP` names (``gen``, ``steps``,
    ``bestfit``, ``stat``, ...): they start at their declared initial values and are what the
    checkpoint saves and ``--resume`` restores, with the strategy's and the task's state."""

    def __init__(self, exp: Experiment, task: Task, seed: int, folder: str | Path,
                 evaluator: Evaluator, progress: Callable[[Progress], None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.exp = exp
        self.task = task
        self.seed = int(seed)
        self.paths = runfiles.RunPaths(folder, seed)
        self.evaluator = evaluator
        self.progress = progress
        self.clock = clock
        self.budget = step_budget(exp)
        check_memory(exp, task)  # before the initial genome and the strategy are allocated
        self.strategy: Strategy = exp.build_strategy(task.initial_genome(seeds.init_seed(seed)))
        self.restart_rule = RestartRule.from_options(exp.algo_opts)
        if self.restart_rule.enabled:
            self.restart_rule.check(self.strategy, exp.path)
            #: λ of the first search, and the spread every search starts from (σ0)
            self.lam0 = int(self.strategy.resolved["samplesize"])
            self.spread0 = float(self.strategy.convergence()["spread"])
            check_memory(exp, task, {"samplesize": self.restart_rule.population(
                self.lam0, self.restart_rule.restarts)})
        self.restarted: tuple[int, int, tuple[str, ...]] | None = None
        checkpoint.initialise(self)  # gen, steps, bestfit, ...: the loop's state
        self.stat_interval = int(exp.algo_opts.get("statinterval", 1))
        self.resumed = False
        #: generation of the last successful save (0 = none yet)
        self.saved_gen = 0
        #: polled after every generation; True stops the run cleanly (files saved).
        self.should_stop: Callable[[], bool] = lambda: False
        #: called (rank 0) before each save writes anything: the runner checks its lock and
        #: writes experiment.ini with the first save; an exception stops the run unsaved.
        self.before_save: Callable[[], None] = lambda: None
        #: the machines (provenance.machine records) earlier sessions of a resumed run ran
        #: on, as its previous runS.json listed them
        self.earlier_machines: list[dict[str, Any]] = []

    # ----------------------------------------------------------------- state / resume
    def _checkpoint_arrays(self, elapsed: float) -> dict[str, np.ndarray]:
        """The checkpoint's members now (``elapsed``: the run's wall time so far)."""
        loop = checkpoint.loop_values(self, elapsed=elapsed)
        return checkpoint.arrays(self.seed, self.exp, loop, self.strategy.state_dict(),
                                 self.task.get_state())

    def load_checkpoint(self) -> None:
        """Restore the whole run state from the checkpoint file (``--resume``).

        Refused, with a ValueError naming the reason, when the file is damaged, of another
        format version, of another seed, written with other settings (the changed options
        are named) or holds a state this run cannot be in (see :func:`checkpoint.restore`);
        nothing changes then."""
        values, task_state, strategy = checkpoint.restore(
            self.paths.checkpoint, self.seed, self.exp, self._strategy_for, self.task,
            self.stat_interval, self.restart_rule.restarts)
        self.strategy = strategy
        checkpoint.install(self, values)
        if task_state:
            self.task.set_state(task_state)
        self.evaluator.set_task_state(self.task.get_state())
        self.resumed = True
        self.saved_gen = self.gen

    def _strategy_for(self, values: dict[str, Any]) -> Strategy:
        """The strategy of the search a checkpoint's loop ``values`` were in (fresh, its
        state not loaded yet)."""
        restart = len(values["restart_gens"])
        return self._search(restart) if restart else self.strategy

    def _search(self, restart: int) -> Strategy:
        """A fresh strategy for restart ``restart`` >= 1: its own initial genome, the
        population of that restart."""
        x0 = self.task.initial_genome(seeds.restart_seed(self.seed, restart))
        lam = self.restart_rule.population(self.lam0, restart)
        return self.exp.build_strategy(x0, {"samplesize": lam})

    def _after_generation(self, fitness: np.ndarray, bestsam: float) -> None:
        """Restarts: record the generation's best fitness in the tolfun window and, when
        the search has converged and restarts are left, begin the next search."""
        rule = self.restart_rule
        if len(self.restart_gens) >= rule.restarts:
            return
        # the window of the current search, from its population
        window = rule.window(self.task.nparams, int(self.strategy.resolved["samplesize"]))
        self.restart_history.append(bestsam)
        del self.restart_history[:-window]
        met = rule.reasons(np.asarray(self.restart_history), fitness,
                           self.strategy.convergence(), self.spread0, window)
        if not met:
            return
        self.restart_gens.append(self.gen)
        number = len(self.restart_gens)
        self.strategy = self._search(number)
        self.restart_history = []
        self.restarted = (number, rule.population(self.lam0, number), tuple(met))

    def estimated_file_bytes(self) -> int:
        """Disk space the run's files need at the end of the budget, with room for the
        temporary copy of each atomic write (checked before the run starts; with restarts,
        the strategy's state at the last restart's population, and a full tolfun window)."""
        state = sum(np.asarray(v).nbytes for v in self._checkpoint_arrays(0.0).values())
        rule = self.restart_rule
        if rule.enabled:
            cls, d = self.exp.strategy_cls, self.task.nparams
            last = {**self.exp.strategy_opts,
                    "samplesize": rule.population(self.lam0, rule.restarts)}
            state += (cls.state_nbytes(d, last) - cls.state_nbytes(d, self.exp.strategy_opts)
                      + 8 * (rule.window(d, self.lam0) + rule.restarts))
        per_gen = self.strategy.evaluations_per_generation(self.task.nparams,
                                                           self.exp.strategy_opts)
        # episodes are assumed to last a tenth of their maximum on average (early robots fall)
        episode = max(1, int(getattr(self.task, "maxsteps", 1)) // 10)
        steps_per_gen = max(1, per_gen * self.task.episodes * episode)
        rows = self.budget // steps_per_gen // self.stat_interval + 2
        genomes = 2 * 8 * (self.task.nparams + self.task.genome_suffix().size)
        return int(2 * (state + 2 * 8 * STAT_WIDTH * rows + 2 * genomes) + 65536)

    # ----------------------------------------------------------------- files
    def save(self, elapsed: float, finished: bool) -> None:
        """Write every run file (rank 0 only), each atomically, the checkpoint first.

        A failed write (full disk, folder removed, …) raises :class:`runfiles.RunFileError`;
        files already on disk stay as the previous save left them.  Under MPI the outcome
        is collective (:meth:`Evaluator.on_root`): when rank 0 fails every rank stops, so
        none is left waiting for it in the next generation's all-gather."""
        self.evaluator.on_root(self._write_run_files, elapsed, finished)
        self.saved_gen = self.gen

    def _write_run_files(self, elapsed: float, finished: bool) -> None:
        """The writes of :meth:`save` (rank 0)."""
        self.before_save()
        p = self.paths
        stat = list(self.stat)
        if finished and self.gen % self.stat_interval:
            stat.append(self.last_row)  # the last generation is always in statS
        writes = [(p.checkpoint, lambda: runfiles.save_checkpoint(
            p.checkpoint, self._checkpoint_arrays(elapsed))),
            (p.stat, lambda: runfiles.save_array(
                p.stat, np.asarray(stat, dtype=np.float64).ravel()))]
        if self.bestsol.size:
            writes.append((p.best, lambda: runfiles.save_array(p.best, self.bestsol)))
        if self.bestgsol.size:
            writes.append((p.bestg, lambda: runfiles.save_array(p.bestg, self.bestgsol)))
        writes += [(p.fit, lambda: runfiles.write_text(p.fit, self.fit_line() + "\n")),
                   (p.json, lambda: runfiles.write_json(
                       p.json, self.summary_payload(elapsed, finished)))]
        for target, write in writes:
            try:
                write()
            except OSError as err:
                raise runfiles.RunFileError(
                    f"{target}: cannot write ({err.strerror or err}); "
                    f"{self._kept(target != p.checkpoint)}; fix the cause, then continue "
                    "with --resume") from None

    def _kept(self, checkpoint_written: bool) -> str:
        """What a save cut short leaves on disk: the checkpoint is written first, and it
        is what ``--resume`` continues from."""
        parts = [f"the checkpoint of generation {self.gen} is written"] if (
            checkpoint_written) else []
        if self.saved_gen:
            parts.append(f"the files of generation {self.saved_gen} are intact")
        else:
            parts.append("no other file had been saved yet" if checkpoint_written
                         else "no generation had been saved yet")
        return " and ".join(parts)

    def fit_line(self) -> str:
        """The S<seed>.fit line: the fields of the progress line up to ``weightsize`` (no
        times: the file is reproducible), then the task's extras."""
        row = self.last_row.copy()
        row[0], row[1], row[2] = self.steps, self.bestfit, self.bestgfit
        line = (f"{_head(self.seed, self.gen, self.steps, self.budget)} "
                f"{format_row(row, self.budget)}")
        extras = self.task.fit_extras(self.bestfit, self.bestgfit)
        return f"{line} {extras}" if extras else line

    def summary_payload(self, elapsed: float, finished: bool) -> dict[str, Any]:
        """Contents of runS<seed>.json: the settings as given (``options``) and as used
        (``options_resolved``: automatic values replaced by the numbers computed), the
        options of other algorithms that were not used, the counters, the outcome, the
        provenance (versions, commit, command line, machine) and ``machines``: every
        distinct machine (CPU and BLAS kernel) the run has been computed on, over its
        sessions (more than one: the files are not those an uninterrupted run on either
        would have written)."""
        extras_text = self.task.fit_extras(self.bestfit, self.bestgfit).split()
        extras = {extras_text[i]: float(extras_text[i + 1])
                  for i in range(0, len(extras_text) - 1, 2)}
        return {
            "seed": self.seed, "environment": self.exp.environment, "algo": self.exp.algo,
            "variant": variant_label(self.exp.algo, self.exp.algo_opts),
            "options": self.exp.algo_opts,
            "options_resolved": {**self.exp.algo_opts, **self.strategy.resolved},
            "options_not_used": self.exp.unused_opts,
            "policy": self.exp.policy_opts,
            "env": self.exp.env_opts, "nparams": self.task.nparams,
            "generations": self.gen, "steps": self.steps, "budget": self.budget,
            "wall_time": round(elapsed, 3), "finished": finished,
            "bestfit": float(self.bestfit), "bestgfit": float(self.bestgfit),
            "invalid_episodes": self.invalid, "extras": extras,
            "fingerprint": self.exp.fingerprint(), "settings": self.exp.settings(),
            "ini": self.exp.path, "provenance": provenance(),
            "machines": _distinct([*self.earlier_machines, machine()]),
            **self._restarts_record(),
        }

    def _restarts_record(self) -> dict[str, Any]:
        """runS.json's ``restarts`` (only with ``[ALGO] restarts``): after which
        generation each began, with its samplesize."""
        if not self.restart_rule.enabled:
            return {}
        rule = self.restart_rule
        return {"restarts": [{"after_generation": g,
                              "samplesize": rule.population(self.lam0, r)}
                             for r, g in enumerate(self.restart_gens, start=1)]}

    # ----------------------------------------------------------------- the loop
    def run(self) -> RunSummary:
        """Evolve until the step budget is spent; returns the final summary.

        BLAS runs one thread throughout (as in worker processes and under ``bin/es.py``):
        multi-threaded BLAS may sum in another order, and the strategy's numbers would then
        depend on the machine's thread count."""
        with single_blas_thread():
            return self._run()

    def _run(self) -> RunSummary:
        start = self.clock()
        last_save = start
        save_cost = 0.0
        saveeach = self.exp.algo_opts["saveeach"] * 60.0
        rate_from: tuple[float, int] | None = None  # (time, steps) after the first generation
        while self.steps < self.budget:
            try:
                self.generation()
            except StopRequested:  # the batch was abandoned: the state is the last generation's
                break
            now = self.clock()
            elapsed = self.elapsed_before + now - start
            eta = None
            if rate_from is None:
                rate_from = (now, self.steps)
            elif self.steps > rate_from[1] and now > rate_from[0]:
                rate = (self.steps - rate_from[1]) / (now - rate_from[0])
                eta = max(self.budget - self.steps, 0) / rate
            if self.progress is not None and self.evaluator.is_root:
                last = self.last_row
                self.progress(Progress(self.seed, self.gen, self.steps, self.budget,
                                       self.bestfit, self.bestgfit, float(last[BESTSAM]),
                                       float(last[AVGFIT]), float(last[WEIGHTSIZE]), elapsed,
                                       self.invalid, eta, self.restarted))
            self.restarted = None
            since = now - last_save
            due = (not self.saved_gen or since >= saveeach
                   or self.gen - self.saved_gen >= SAVE_EVERY_GENERATIONS
                   or save_cost <= SAVE_COST_SHARE * since)
            # one collective call under MPI: any rank's stop request stops every rank, and
            # rank 0's clock decides whether a save is due (each rank's own clock would make
            # the ranks save, a collective call, at different generations)
            stop, due = self.evaluator.agree_each((self.should_stop(),
                                                   self.evaluator.is_root and due))
            if stop:
                break
            if due and self.steps < self.budget:
                self.save(elapsed, finished=False)
                last_save = self.clock()
                save_cost = last_save - now
        finished = self.steps >= self.budget
        elapsed = self.elapsed_before + self.clock() - start
        if self.gen > self.saved_gen or finished:
            self.save(elapsed, finished=finished)
        return RunSummary(self.seed, self.gen, self.steps, self.bestfit, self.bestgfit,
                          elapsed, self.paths.folder, self.resumed)

    def generation(self) -> None:
        """Run one generation (ask, evaluate, tell, post-evaluate, bookkeeping).

        A candidate whose evaluation was invalid has fitness −inf: it is never the best,
        and when no candidate of the generation is valid there is no post-evaluation and
        nothing becomes a best genome.  Raises StopRequested, with the run's state still
        that of the previous generation, when the evaluator abandons the batch."""
        task, strategy = self.task, self.strategy
        candidates = strategy.ask(seeds.sampling_rng(self.seed, self.gen))
        ids = strategy.seed_ids
        job_seeds = seeds.candidate_seeds(self.seed, self.gen, ids.tolist())
        # a stop request may abandon this batch (nothing of the generation is kept yet),
        # never the post-evaluation below (the strategy has been told by then)
        results = self.evaluator.evaluate(candidates, job_seeds, task.episodes,
                                          stop_check=self.should_stop)
        fitness = self._finite_or_worst(results)
        self.steps += int(sum(r.steps for r in results))
        strategy.tell(fitness)

        best = int(np.argmax(fitness))
        bestsam = float(fitness[best])
        best_genome = np.concatenate([candidates[best], task.genome_suffix()])
        if bestsam > self.bestfit:
            self.bestfit = bestsam
            self.bestsol = best_genome
        norm_stats = None
        if task.pepisodes > 0 and bestsam > -np.inf:
            collect = []
            if task.normalizes:
                self.norm_budget += NORM_EPISODE_SHARE * len(candidates) * task.episodes
            for _ in range(task.pepisodes):
                take = task.normalizes and self.norm_collected < self.norm_budget
                self.norm_collected += int(take)
                collect.append(take)
            tests = np.repeat(candidates[best][None, :], task.pepisodes, axis=0)
            test_results = self.evaluator.evaluate(
                tests, [seeds.test_seed(self.seed, t) for t in range(task.pepisodes)], 1,
                collect)
            self.steps += int(sum(r.steps for r in test_results))
            gfit = float(np.mean(self._finite_or_worst(test_results)))
            collected = [r.norm_stats for r in test_results if r.norm_stats is not None]
            if collected:
                norm_stats = np.sum(collected, axis=0)
        else:
            gfit = bestsam
        if gfit > self.bestgfit:
            self.bestgfit = gfit
            self.bestgsol = best_genome
        if norm_stats is not None:
            task.update_normalization(norm_stats)
            self.evaluator.set_task_state(task.get_state())
        self.gen += 1
        finite = fitness[np.isfinite(fitness)]
        self.last_row = np.array([self.steps, self.bestfit, self.bestgfit, bestsam,  # STAT_COLUMNS
                                  float(np.mean(finite)) if finite.size else -np.inf,
                                  float(np.mean(np.abs(strategy.center)))])
        if self.gen % self.stat_interval == 0:
            self.stat.append(self.last_row)
        if self.restart_rule.enabled:
            self._after_generation(fitness, bestsam)

    def _finite_or_worst(self, results: list) -> np.ndarray:
        """Fitnesses of ``results``; an invalid one (flagged by the task, or NaN or
        infinite) becomes −inf (ranked last by every strategy, never better than a best so
        far) and is counted as an invalid episode when the task has not counted it."""
        fitness = np.array([r.fitness for r in results], dtype=np.float64)
        flagged = np.array([r.invalid for r in results], dtype=np.int64)
        bad = ~np.isfinite(fitness)
        self.invalid += int(flagged.sum() + np.count_nonzero(bad & (flagged == 0)))
        fitness[bad | (flagged > 0)] = -np.inf
        return fitness


def _distinct(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``records`` without repeats of a :func:`provenance.machine_key`, in order."""
    seen, out = set(), []
    for record in records:
        key = machine_key(record)
        if key not in seen:
            seen.add(key)
            out.append(record)
    return out
