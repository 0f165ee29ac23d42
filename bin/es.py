#!/usr/bin/env python3
"""Evolve or post-evaluate a controller: the evorobotpy command line (``evorobotpy3-es``
once installed).  ``--help`` lists examples and the ready experiments.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
from pathlib import Path


def _quiet_exit(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


if __name__ == "__main__":  # Ctrl-C while the modules load: exit 130 without a traceback
    signal.signal(signal.SIGINT, _quiet_exit)

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from evorobotpy3.blas import use_one_thread_environment  # noqa: E402  (loads no numpy)

# One BLAS thread unless the user sets the variables, before numpy loads: multi-threaded
# BLAS may round differently, so the numbers would depend on the layout (serial, -w N, MPI).
use_one_thread_environment()

import environments  # noqa: E402  (registers the tasks)
from evorobotpy3 import __version__  # noqa: E402
from evorobotpy3.config import load_experiment  # noqa: E402
from evorobotpy3.options import ConfigError  # noqa: E402
from evorobotpy3.runtime import report, runfiles, runner  # noqa: E402
from evorobotpy3.runtime.evoalgo import Progress  # noqa: E402
from evorobotpy3.runtime.mpi import launched_size, process_is_root, root_decides  # noqa: E402
from evorobotpy3.runtime.workers import check_worker_count  # noqa: E402
from evorobotpy3.safefiles import printable_console  # noqa: E402
from evorobotpy3.seeds import RUN_SEED_MAX  # noqa: E402

PROG = "es.py"

EXAMPLES = """examples:
  es.py -f quickstart.ini -s 1 -w 2              a Hopper learns to hop in a few minutes
  es.py -f halfcheetah.ini --info                every option, its source and the value used
  es.py -f halfcheetah.ini -s 1 -n 10 --resume   seeds 1..10 into results/halfcheetah
  es.py -f hopper.ini --variants all -s 1 -n 10  the paper's 12 variants x 10 seeds
  es.py -f hopper.ini --variants all -s 1 -n 10 --array-index 13   one cell (a job array)
  es.py -f quickstart.ini -p -g bestgS1.npy      post-evaluate seed 1's best genome
  es.py -f quickstart.ini -p -g bestgS1.npy --video results/hopper.gif

ready experiments (-f NAME): {ready}
options of the .ini files: docs/options.md; the commands: README.md, docs/cluster.md
"""

#: False on MPI ranks other than 0: they print nothing (rank 0 reports for all of them).
IS_ROOT = True


def parse_args(argv: list[str]) -> argparse.Namespace:
    ready = ", ".join(sorted(p.name for p in environments.READY_DIR.glob("*.ini")))
    parser = argparse.ArgumentParser(
        prog=PROG, description="Evolve neural controllers with evolution strategies, or "
        "post-evaluate a saved genome.", epilog=EXAMPLES.format(ready=ready),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"evorobotpy3 {__version__}")
    parser.add_argument("-f", "--fileini", required=True,
                        help="experiment .ini: a path, or the name of a ready experiment "
                        "in environments/ (e.g. halfcheetah.ini)")
    parser.add_argument("-s", "--seed", type=int, default=None,
                        help="run seed (default 1; with -p, the seed in the genome file's name, "
                        "so bestgS7.npy is scored on seed 7's test episodes)")
    parser.add_argument("-n", "--nreplications", type=int, default=1,
                        help="replications: seeds s, s+1, ... (default 1)")
    parser.add_argument("-o", "--folder", default=None,
                        help="output folder (default results/NAME for the experiment NAME.ini)")
    parser.add_argument("-w", "--workers", type=int, default=1,
                        help="local worker processes for evaluation (default 1)")
    parser.add_argument("-p", "--postevaluate", action="store_true",
                        help="post-evaluate the genome given with -g instead of evolving")
    parser.add_argument("-g", "--genofile", help="genome file (.npy) for -p, looked up in "
                        "the -o folder first, then as a path")
    parser.add_argument("-r", "--render", action="store_true",
                        help="with -p: show the episode in the simulator's window")
    parser.add_argument("--video", metavar="FILE", help="with -p: write one rendered episode "
                        "to FILE (.mp4 or .gif)")
    parser.add_argument("--info", action="store_true",
                        help="print the resolved experiment and exit")
    parser.add_argument("--resume", action="store_true",
                        help="continue interrupted runs from their checkpoints")
    parser.add_argument("--force", action="store_true",
                        help="start runs again even if files of the same seed exist")
    parser.add_argument("--variants", metavar="LIST",
                        help="'all' (the paper's 12 variants) or labels such as "
                        "CMA-ES,CMA-ES_s,sNES_swd,hillclimber; one subfolder of -o each")
    parser.add_argument("--array-index", type=int, metavar="I",
                        help="run only cell I (from 0) of the variants × seeds grid, seed-major: "
                        "one job-array task each (see docs/cluster.md)")
    parser.add_argument("--remove-checkpoints", action="store_true",
                        help="remove each run's checkpoint once the run has finished (15-23 MB "
                        "per locomotion run; a finished run can then no longer be extended "
                        "with --resume)")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="print only the first and last progress line of each run")
    return parser.parse_args(argv)


def misused_flags(args: argparse.Namespace) -> str | None:
    """The message for flags given without the one they go with, else None."""
    if not args.postevaluate:
        for flag, given in (("--video", args.video), ("-r", args.render),
                            ("-g", args.genofile)):
            if given:
                return (f"{flag} goes with -p (post-evaluate a genome): add -p -g GENOME.npy, "
                        f"or leave {flag} out to evolve")
    elif args.video and args.render:
        return "-r and --video each show one episode: give one of them"
    evolve_only = (("--array-index", args.array_index is not None),
                   ("--variants", args.variants), ("--resume", args.resume),
                   ("--force", args.force), ("--remove-checkpoints", args.remove_checkpoints))
    for flag, given in evolve_only:
        if given and (args.postevaluate or args.info):
            other = "-p" if args.postevaluate else "--info"
            return f"{flag} selects runs to evolve and does nothing with {other}: leave one out"
    return None


def fail(message: str, code: int = 2) -> int:
    if IS_ROOT:
        print(f"{PROG}: {message}", file=sys.stderr)
    return code


def check_arguments(args: argparse.Namespace) -> str | None:
    """The first argument out of its bounds, as a message (None when all are fine)."""
    if args.seed is None and not args.postevaluate:
        args.seed = 1
    if args.seed is not None and not 0 <= args.seed <= RUN_SEED_MAX:
        return f"-s {args.seed}: a run seed is an integer in [0, {RUN_SEED_MAX}]"
    if args.nreplications < 1:
        return f"-n must be at least 1, got {args.nreplications}"
    last = (args.seed or 0) + args.nreplications - 1
    if last > RUN_SEED_MAX:
        return (f"-s {args.seed} -n {args.nreplications}: the last run seed, {last}, is above "
                f"{RUN_SEED_MAX}, the largest")
    if args.workers < 1:
        return f"-w must be at least 1, got {args.workers}"
    if args.workers > 1 and launched_size() == 1 and not (args.info or args.postevaluate):
        try:
            warning = check_worker_count(args.workers)
        except ValueError as err:
            return f"-w {err}"
        if warning and IS_ROOT:
            print(f"{PROG}: warning: -w {warning}", file=sys.stderr, flush=True)
    return None


class Console:
    """Prints the command's lines, the start banner first: the banner waits for the first
    line a run prints, so a command refused before its first run starts prints nothing
    but its one-line error."""

    def __init__(self) -> None:
        self.banner: list[str] = []

    def say(self, text: str) -> None:
        if self.banner:
            print("\n".join(self.banner), flush=True)
            self.banner = []
        print(text, flush=True)


class ProgressPrinter:
    """Prints the progress line, at most once per second (first, last and those of a
    restart always, unless quiet), with "run k of N" and the grid's time left when the
    command runs several runs."""

    def __init__(self, quiet: bool, clock: report.GridClock | None = None,
                 console: Console | None = None) -> None:
        self.quiet = quiet
        self.clock = clock or report.GridClock(1)
        self.say = (console or Console()).say
        self.index = 0  # the run being evolved, from 0, in the command's order
        self.last = 0.0
        self.pending: Progress | None = None

    def __call__(self, progress: Progress) -> None:
        now = time.monotonic()
        if progress.gen == 1 or (not self.quiet and (now - self.last >= 1.0
                                                     or progress.restart is not None)):
            self._print(progress)
            self.last = now
        else:
            self.pending = progress

    def flush(self) -> None:
        if self.pending is not None:
            self._print(self.pending)

    def _print(self, progress: Progress) -> None:
        self.say(progress.line() + self.clock.suffix(self.index, progress))
        self.pending = None


#: The signals that stop a run cleanly: Ctrl-C, a batch system's SIGTERM, and SIGHUP (the
#: terminal or the ssh session closed).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopFlag:
    """SIGINT/SIGTERM/SIGHUP ask the run to stop after the current generation (files
    saved; with -w N a generation still being evaluated is abandoned, and evaluated again
    on --resume); a second signal stops at once (the last save stays intact); later ones
    are ignored while that stop is under way.  ``exit_code`` is the shell's 128 + signal
    number: 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP."""

    def __init__(self, local_workers: bool = False) -> None:
        self.signum: int | None = None
        self.at_once = False
        #: what the stop does, as the first signal's line says it
        self.how = ("stopping now: the generation being evaluated is abandoned (evaluated "
                    "again, same seeds, on --resume), the last completed one is saved"
                    if local_workers else "stopping after this generation")
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        if self.signum is not None:
            if not self.at_once:
                self.at_once = True
                raise KeyboardInterrupt
            return
        self.signum = signum
        if IS_ROOT:
            with contextlib.suppress(OSError):  # after SIGHUP the terminal may be gone
                print(f"{PROG}: {signal.Signals(signum).name}: {self.how}; resume later "
                      "with --resume", file=sys.stderr, flush=True)

    def __call__(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum or signal.SIGINT)


def output_folder(args: argparse.Namespace, exp) -> Path:
    """``-o``, else the experiment's own folder under results/."""
    return Path(args.folder) if args.folder else report.default_folder(exp)


def do_postevaluate(args: argparse.Namespace, exp) -> int:
    if not args.genofile:
        return fail("-p needs a genome file: -g bestgS1.npy")
    task = exp.build_task()
    try:
        path = runner.find_genome(Path(args.genofile), output_folder(args, exp))
        seed, why = runner.post_evaluation_seed(path, args.seed)
        params = runner.load_genome(task, path)
        print(f"{path}: post-evaluated on the test episodes of seed {seed} ({why})", flush=True)
        if args.video or args.render:
            shown = (task.write_video(params, seed, Path(args.video)) if args.video
                     else task.show(params, seed))
            print(f"episode 0 fitness {shown.fitness:.4f} steps {shown.steps}")
            if args.video:
                print(f"video written to {args.video}")
            return 0
        result = runner.post_evaluate(exp, task, params, seed)
    finally:
        task.close()
    for t, (fit, steps) in enumerate(zip(result.fitness, result.steps, strict=True)):
        print(f"episode {t} fitness {fit:.4f} steps {steps}")
    print(f"Post-evaluation: average fitness {result.mean:.4f} total steps {sum(result.steps)}")
    return 0


def do_evolve(args: argparse.Namespace, exp, stop: StopFlag) -> int:
    folder = output_folder(args, exp)
    variants = (runner.parse_variants(args.variants, exp) if args.variants
                else [(None, exp)])
    seeds = range(args.seed, args.seed + args.nreplications)  # started one at a time
    if args.array_index is not None:  # one cell of the grid: a job-array task
        v, s = runner.grid_cell(args.array_index, len(variants), len(seeds))
        variants, seeds = [variants[v]], seeds[s:s + 1]
    targets = [(label, variant, folder / label if label else folder)
               for label, variant in variants]
    created = runfiles.missing_folders(target for _l, _v, target in targets) if IS_ROOT else []
    code = 2
    try:
        code = _evolve_targets(args, folder, targets, seeds, stop)
    finally:
        if code != 0:  # a folder made for runs that wrote nothing is removed again
            runfiles.remove_empty_folders(created)
    return code


def _evolve_targets(args: argparse.Namespace, folder: Path, targets: list, seeds: range,
                    stop: StopFlag) -> int:
    nparams: list[int] = []

    def check_all() -> None:  # every check before anything is written
        for _label, variant, target in targets:
            nparams.append(runner.preflight(variant, target, seeds, resume=args.resume,
                                            force=args.force))

    root_decides(check_all)  # by rank 0 alone, before it starts a run (see root_decides)
    labels = [label for label, _v, _t in targets if label]
    console = Console()
    if nparams:
        console.banner = report.start_banner(targets[0][1], nparams[0], folder, seeds, labels,
                                             args.workers, launched_size())
    clock = report.GridClock(len(targets) * len(seeds))
    printer = ProgressPrinter(args.quiet, clock, console)
    say = console.say
    for position, (label, variant, target) in enumerate(targets):
        # the folder is made when its first run starts; experiment.ini comes with the
        # first save
        printer.index = position * len(seeds)
        if label and nparams:  # (other MPI ranks check nothing and print nothing)
            where = clock.suffix(printer.index).strip()
            say(f"=== {label} -> {target}{f' ({where})' if where else ''}: "
                f"{report.evaluations_text(variant, nparams[position])}")
        interrupted = False
        outcomes = runner.evolve(variant, seeds, target, workers=args.workers,
                                 resume=args.resume, force=args.force, progress=printer,
                                 notify=say, stop=stop)
        with contextlib.closing(outcomes):  # workers stopped here, not at garbage collection
            for number, outcome in enumerate(outcomes):
                printer.flush()
                printer.index = position * len(seeds) + number + 1
                if args.remove_checkpoints and outcome.status != "interrupted" and IS_ROOT:
                    freed = runfiles.remove_checkpoint(runfiles.RunPaths(target, outcome.seed))
                    if freed:
                        say(f"Seed {outcome.seed}: checkpoint removed ({freed / 1e6:.3g} MB)")
                s = outcome.summary
                if s is None:
                    continue
                if outcome.status == "finished":
                    clock.finished(s.wall_time)
                say(f"Seed {s.seed}: {outcome.status} after {s.generations} generations, "
                    f"{s.steps} steps, bestfit {s.bestfit:.6g} bestgfit {s.bestgfit:.6g}, "
                    f"{s.wall_time:.1f} s, files in {target}")
                if outcome.status == "interrupted":
                    interrupted = True
                    break
        if interrupted:
            return fail("interrupted; continue with the same command plus --resume",
                        stop.exit_code)
        if stop():
            return stop.exit_code
    return 0


def main(argv: list[str] | None = None) -> int:
    global IS_ROOT
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stop: StopFlag | None = None
    try:
        IS_ROOT = process_is_root()
        problem = check_arguments(args)  # the same on every MPI rank
        if problem:
            return fail(problem)
        if not IS_ROOT:
            sys.stdout = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115
        misused = misused_flags(args)
        if misused:
            return fail(misused)
        exp = load_experiment(args.fileini, [environments.READY_DIR])
        if args.info:
            task = exp.build_task()
            try:
                print("\n".join(runner.describe(exp, task)))
            finally:
                task.close()
            return 0
        if args.postevaluate:
            return do_postevaluate(args, exp)
        stop = StopFlag(local_workers=args.workers > 1 and launched_size() == 1)
        return do_evolve(args, exp, stop)
    except ConfigError as err:
        return fail(str(err))
    except (ValueError, RuntimeError, NotImplementedError, OSError) as err:
        return fail(str(err))
    except KeyboardInterrupt:
        code = stop.exit_code if stop is not None else 130
        return fail("interrupted at once; the files of the last save are intact", code)


def cli() -> int:
    """:func:`main` as the command runs it: once it has returned, the work is done and
    the stop signals are ignored, so a late signal cannot interrupt the exit."""
    printable_console()
    code = main()
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    return code


def console() -> int:
    """The installed command ``evorobotpy3-es``: the same as ``python bin/es.py``."""
    os.environ.setdefault("PYTHONHASHSEED", "0")
    return cli()


if __name__ == "__main__":
    sys.exit(console())
