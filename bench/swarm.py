"""Speed of the xdisc swarm simulator with the fused C controller, both simulation modes.

Env steps per second (one step = every robot sensed, the network run, every robot moved) of
swarm aggregation and swarm foraging with 10 robots, one core, controller parameters drawn
from N(0, 1) and from the Xavier initialisation:

* **reference against corrected**, measured side by side: in every round each episode (seeds
  1..E) runs in one mode, then in the other, the order alternating between episodes and
  rounds, so both see the same minutes of the machine; per round the ratio of the two
  modes' env steps/s (CPU time of this process, ``time.process_time``); the median and range
  over the rounds.  (The two modes follow different trajectories from the same seeds: they are
  different simulators; foraging episodes can end early.)
* a baseline in the same run: the reference mode stepped from Python through its step API
  with the numpy network of evorobotpy3.policy.net (what a pure-Python controller loop costs);
* robot-steps per second with 10, 30 and 100 robots, both modes.

    python bench/swarm.py            # full: 20 x 1000 steps per measurement, 5 rounds
    python bench/swarm.py --quick    # 2 x 250 steps, 2 rounds (a few seconds; CI)
    python bench/swarm.py --against 331fbe7    # this tree's xdisc against commit 331fbe7's
    python bench/swarm.py --against 331fbe7 --simulation reference --nrobots 100 --params xavier

``--against REF`` compares two builds of xdisc on the machine's load of the moment: it extracts
``setup.py`` and ``xdisc/`` of the git ref REF into a temporary directory (``git archive``),
compiles them there (``setup.py build_ext --inplace``, which needs Cython in this environment;
``--build-dir`` keeps and reuses the build), and runs this tree's xdisc and that one in two
long-lived worker processes, each importing its own xdisc through ``sys.path``. They are driven
in lockstep: every episode (``--params``, default N(0,1); ``--nrobots``, default 10) runs on one
build, then on the other,
the order alternating between repeats, so both see the same minutes of the machine. Both run
``--simulation`` (default corrected; builds from before the reference mode only have the
corrected one).  The last line gives each task's env steps/s of both builds and their ratio
(this tree / REF), and the steps each ran (builds whose sensing differs follow different
trajectories: foraging episodes end when every battery is empty, so their lengths differ).
"""

from __future__ import annotations

import argparse
import importlib.util
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
if __name__ == "__main__" and len(sys.argv) > 2 and sys.argv[1] == "--worker":
    sys.path.insert(0, sys.argv[2])         # a worker of --against: the xdisc of that tree

import numpy as np  # noqa: E402

from evorobotpy3.policy.net import Network  # noqa: E402
from xdisc import NINPUTS, Simulator  # noqa: E402

MODES = ("corrected", "reference")
#: reference mode / corrected mode, the issue's target (median over rounds)
TARGET_RATIO = 0.95


def network(task: str, nrobots: int) -> Network:
    return Network(NINPUTS[task], 4, nhiddens=10, bias=1, architecture=2, afunction=2,
                   out_type=2, nrobots=nrobots)


def params_of(task: str, kind: str, nrobots: int = 10) -> np.ndarray:
    net = network(task, nrobots)
    if kind == "xavier":
        return net.init_params(1)
    return np.random.default_rng(1).standard_normal(net.nparams)


def best_time(run, repeats: int) -> tuple[float, float, int]:
    """(min CPU seconds, min wall seconds, steps) over ``repeats`` calls of ``run``."""
    cpu, wall, steps = [], [], 0
    for _ in range(repeats):
        t0, w0 = time.process_time(), time.perf_counter()
        steps = run()
        cpu.append(time.process_time() - t0)
        wall.append(time.perf_counter() - w0)
    return min(cpu), min(wall), steps


def fused_rate(task: str, kind: str, nrobots: int, episodes: int, maxsteps: int,
               repeats: int, simulation: str) -> dict[str, float]:
    """Fused evaluation of ``episodes`` episodes (seeds 1..episodes) in one mode.

    Each episode is timed ``repeats`` times and its minimum kept; the rate is the total
    steps over the sum of these minima (the machine is shared: a minimum per short piece
    filters other processes out better than a minimum over long runs).
    """
    sim = Simulator(task, nrobots=nrobots, maxsteps=maxsteps, simulation=simulation)
    params = params_of(task, kind, nrobots)
    sim.evaluate(params, [0])                       # warm-up (page faults, clocks)
    cpu = wall = 0.0
    steps = 0
    for seed in range(1, episodes + 1):
        c, w, n = best_time(lambda s=seed: sim.evaluate(params, [s])[1], repeats)
        cpu, wall, steps = cpu + c, wall + w, steps + n
    return {"steps": steps, "env_steps_per_s": steps / cpu, "env_steps_per_s_wall": steps / wall,
            "robot_steps_per_s": steps * nrobots / cpu}


def modes_side_by_side(task: str, kind: str, episodes: int, maxsteps: int,
                       rounds: int) -> dict[str, Any]:
    """Reference against corrected, interleaved (module docstring): per round both modes'
    env steps/s and their ratio; the median and range of the ratio over the rounds."""
    sims = {m: Simulator(task, nrobots=10, maxsteps=maxsteps, simulation=m) for m in MODES}
    params = params_of(task, kind)
    for sim in sims.values():
        sim.evaluate(params, [0])                   # warm-up (page faults, clocks)
    rates: dict[str, list[float]] = {m: [] for m in MODES}
    steps = {m: 0 for m in MODES}
    for rnd in range(rounds):
        cpu = {m: 0.0 for m in MODES}
        done = {m: 0 for m in MODES}
        for seed in range(1, episodes + 1):
            order = MODES if (seed + rnd) % 2 == 0 else MODES[::-1]
            for m in order:
                t0 = time.process_time()
                n = sims[m].evaluate(params, [seed])[1]
                cpu[m] += time.process_time() - t0
                done[m] += n
        for m in MODES:
            rates[m].append(done[m] / cpu[m])
            steps[m] = done[m]
    ratio = np.array(rates["reference"]) / np.array(rates["corrected"])
    return {"corrected_env_steps_per_s": round(float(np.median(rates["corrected"]))),
            "reference_env_steps_per_s": round(float(np.median(rates["reference"]))),
            "ratio_reference_vs_corrected": {"median": round(float(np.median(ratio)), 3),
                                             "min": round(float(ratio.min()), 3),
                                             "max": round(float(ratio.max()), 3)},
            "rounds": rounds, "steps_per_round": steps}


def python_loop_rate(task: str, kind: str, episodes: int, maxsteps: int,
                     repeats: int) -> float:
    """Baseline: the step API of the reference mode driven from Python by the numpy network
    (same timing rule as :func:`fused_rate`)."""
    sim = Simulator(task, nrobots=10, maxsteps=maxsteps, simulation="reference")
    net = network(task, 10)
    net.set_params(params_of(task, kind))

    def run(seed: int) -> int:
        obs = sim.reset(seed)
        net.reset(10)
        steps = 0
        for _ in range(maxsteps):
            obs, _, done = sim.step(net.forward(obs))
            steps += 1
            if done:
                break
        return steps

    cpu, steps = 0.0, 0
    for seed in range(1, episodes + 1):
        c, _, n = best_time(lambda s=seed: run(s), repeats)
        cpu, steps = cpu + c, steps + n
    return steps / cpu


# ---------------------------------------------------------------- --against REF
def worker(tree: str) -> None:
    """``--worker TREE``: run episodes of TREE's xdisc on request, one JSON line each way.

    Requests: ``{"cmd": "setup", "task", "nrobots", "maxsteps", "params", "simulation",
    "options"}`` (``options``: more Simulator keywords; answer ``{"xdisc": path}``; a build
    without simulation modes runs its only one),
    ``{"cmd": "run", "seed"}`` (answer ``{"cpu", "wall", "steps", "fitness"}``: this
    process's CPU seconds and wall seconds of ``Simulator.evaluate`` on that seed, and the
    episode's fitness).
    """
    import xdisc

    where = Path(xdisc.__file__).resolve()
    if not where.is_relative_to(Path(tree).resolve()):
        raise RuntimeError(f"the worker for {tree} imported xdisc from {where}")
    sim, params = None, None
    for line in sys.stdin:
        req = json.loads(line)
        if req["cmd"] == "setup":
            kwargs = {"nrobots": req["nrobots"], "maxsteps": req["maxsteps"]}
            kwargs.update(req.get("options", {}))
            if "simulation" in req:
                kwargs["simulation"] = req["simulation"]
            try:
                sim = Simulator(req["task"], **kwargs)
            except TypeError:                       # a build from before the modes
                kwargs.pop("simulation", None)
                sim = Simulator(req["task"], **kwargs)
            params = np.asarray(req["params"], dtype=np.float64)
            answer: dict[str, Any] = {"xdisc": str(where.parent)}
        elif req["cmd"] == "run" and sim is not None:
            t0, w0 = time.process_time(), time.perf_counter()
            fit, steps = sim.evaluate(params, [req["seed"]])
            answer = {"cpu": time.process_time() - t0, "wall": time.perf_counter() - w0,
                      "steps": steps, "fitness": float(fit[0])}
        else:
            raise ValueError(f"bad request {req!r}")
        print(json.dumps(answer), flush=True)


class Worker:
    """A long-lived ``--worker`` process importing the xdisc of ``tree``."""

    def __init__(self, tree: Path) -> None:
        self.tree = tree
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker",
                                      str(tree)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)

    def ask(self, **request: Any) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker for {self.tree} stopped (exit code "
                               f"{self.proc.wait()})")
        return json.loads(line)

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=60)


def build_ref(ref: str, build_dir: Path | None) -> tuple[str, Path]:
    """Extract ``setup.py`` and ``xdisc/`` of git ``ref`` and compile them in place.

    Into ``build_dir`` (kept; reused when it already holds that commit's build) or a new
    temporary directory.  Returns (commit, directory).
    """
    found = subprocess.run(["git", "rev-parse", "--verify", f"{ref}^{{commit}}"], cwd=ROOT,
                           capture_output=True, text=True)
    if found.returncode != 0:
        raise ValueError(f"--against {ref}: not a commit of this repository")
    commit = found.stdout.strip()
    dest = build_dir if build_dir is not None else Path(tempfile.mkdtemp(prefix="xdisc-"))
    stamp = dest / ".xdisc-commit"        # written once the build succeeded
    ours = dest / ".xdisc-build"          # written before anything else: the folder is ours
    # (a folder holding only the stamp is a build from before the marker existed)
    if stamp.exists() and stamp.read_text().strip() == commit:
        return commit, dest
    dest.mkdir(parents=True, exist_ok=True)
    if any(dest.iterdir()) and not (ours.exists() or stamp.exists()):
        raise ValueError(f"--build-dir {dest} is not empty and holds no build of ours")
    ours.touch()
    if importlib.util.find_spec("Cython") is None:
        raise ValueError(f"--against {ref} compiles that commit's xdisc and needs Cython in "
                         "this environment: pip install cython")
    stamp.unlink(missing_ok=True)
    shutil.rmtree(dest / "xdisc", ignore_errors=True)
    archive = subprocess.run(["git", "archive", "--format=tar", commit, "setup.py", "xdisc"],
                             cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(dest, filter="data")
    print(f"building xdisc of {ref} ({commit[:10]}) in {dest} ...", file=sys.stderr, flush=True)
    done = subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"], cwd=dest,
                          capture_output=True, text=True)
    if done.returncode != 0:
        log = dest / "build.log"
        log.write_text(done.stdout + done.stderr)
        last = (done.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise ValueError(f"building xdisc of {ref} in {dest} failed: {last} (full output: {log})")
    stamp.write_text(commit + "\n")
    return commit, dest


def against(ref: str, build_dir: Path | None, episodes: int, maxsteps: int,
            repeats: int, simulation: str = "corrected", nrobots: int = 10,
            kind: str = "normal") -> dict[str, Any]:
    """Env steps/s of this tree's xdisc and of ``ref``'s, in lockstep (module docstring)."""
    commit, tree = build_ref(ref, build_dir)
    out: dict[str, Any] = {"ref": ref, "commit": commit, "episodes": episodes,
                           "maxsteps": maxsteps, "repeats": repeats, "simulation": simulation,
                           "nrobots": nrobots, "params": kind}
    workers = {"this": Worker(ROOT), "ref": Worker(tree)}
    try:
        for task in ("aggregation", "foraging"):
            params = params_of(task, kind, nrobots).tolist()
            for wk in workers.values():
                wk.ask(cmd="setup", task=task, nrobots=nrobots, maxsteps=maxsteps, params=params,
                       simulation=simulation)
                wk.ask(cmd="run", seed=0)                     # warm-up
            cpu = {name: 0.0 for name in workers}
            steps = {name: 0 for name in workers}
            for seed in range(1, episodes + 1):
                best: dict[str, float] = {}
                for rep in range(repeats):
                    order = ("this", "ref") if (seed + rep) % 2 == 0 else ("ref", "this")
                    for name in order:
                        answer = workers[name].ask(cmd="run", seed=seed)
                        best[name] = min(best.get(name, np.inf), answer["cpu"])
                        if rep == 0:
                            steps[name] += answer["steps"]
                for name in workers:
                    cpu[name] += best[name]
            rate = {name: steps[name] / cpu[name] for name in workers}
            out[task] = {"env_steps_per_s": round(rate["this"]),
                         "ref_env_steps_per_s": round(rate["ref"]),
                         "ratio": round(rate["this"] / rate["ref"], 3),
                         "steps": steps["this"], "ref_steps": steps["ref"]}
    finally:
        for wk in workers.values():
            wk.close()
        if build_dir is None:
            shutil.rmtree(tree, ignore_errors=True)
    return out


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--worker":
        worker(sys.argv[2])
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short measurements (CI)")
    parser.add_argument("--against", metavar="REF",
                        help="compare this tree's xdisc with the one of git ref REF, "
                             "interleaved; the last line gives the ratios")
    parser.add_argument("--build-dir", type=Path, metavar="DIR",
                        help="with --against: build REF in DIR and keep it (reused next time)")
    parser.add_argument("--simulation", choices=MODES, default="corrected",
                        help="with --against: the mode both builds run (default corrected)")
    parser.add_argument("--nrobots", type=int, default=10, metavar="N",
                        help="with --against: robots per swarm (default 10)")
    parser.add_argument("--episodes", type=int, metavar="E",
                        help="with --against: episodes per task (default 20; --quick 2)")
    parser.add_argument("--params", choices=("normal", "xavier"), default="normal",
                        help="with --against: controller parameters, N(0,1) or Xavier "
                             "(default normal)")
    args = parser.parse_args()
    episodes, maxsteps, repeats = (2, 250, 2) if args.quick else (20, 1000, 5)
    if args.against:
        try:
            if args.nrobots < 2:
                raise ValueError(f"--nrobots {args.nrobots}: the swarm tasks need >= 2 robots")
            if args.episodes is not None:
                if args.episodes < 1:
                    raise ValueError(f"--episodes {args.episodes}: must be >= 1")
                episodes = args.episodes
            res = against(args.against, args.build_dir, episodes, maxsteps, repeats,
                          args.simulation, args.nrobots, args.params)
        except ValueError as exc:
            print(f"swarm.py: {exc}", file=sys.stderr)
            sys.exit(2)
        label = "N(0,1)" if args.params == "normal" else "Xavier"
        print(f"{'task':12s} {'this tree':>12s} {args.against:>12s} {'ratio':>6s}  "
              f"(env steps/s, {label} parameters, {args.nrobots} robots, {args.simulation}, "
              "interleaved)")
        for task in ("aggregation", "foraging"):
            r = res[task]
            print(f"{task:12s} {r['env_steps_per_s']:12,d} {r['ref_env_steps_per_s']:12,d} "
                  f"{r['ratio']:6.3f}")
        print(json.dumps({"quick": args.quick, "against": res}))
        return
    base_episodes, base_steps = (1, 250) if args.quick else (2, 1000)
    rounds = 2 if args.quick else 5

    results: dict[str, object] = {"quick": args.quick, "episodes": episodes,
                                  "maxsteps": maxsteps}
    print(f"{'task':12s} {'params':7s} {'corrected':>10s} {'reference':>10s} "
          f"{'ref/corr':>8s} {'(range)':>13s} {'python loop':>12s} {'x loop':>7s}  "
          "(env steps/s, CPU time)")
    medians = []
    for task in ("aggregation", "foraging"):
        for kind in ("normal", "xavier"):
            r = modes_side_by_side(task, kind, episodes, maxsteps, rounds)
            base = python_loop_rate(task, kind, base_episodes, base_steps, repeats)
            ratio = r["ratio_reference_vs_corrected"]
            medians.append(ratio["median"])
            r["python_loop_env_steps_per_s"] = round(base)
            r["reference_vs_python_loop"] = round(r["reference_env_steps_per_s"] / base, 1)
            results[f"{task}_{kind}"] = r
            print(f"{task:12s} {kind:7s} {r['corrected_env_steps_per_s']:10,d} "
                  f"{r['reference_env_steps_per_s']:10,d} {ratio['median']:8.3f} "
                  f"({ratio['min']:.3f}-{ratio['max']:.3f}) {base:12,.0f} "
                  f"{r['reference_vs_python_loop']:7.1f}")
    scaling: dict[str, int] = {}
    for task in ("aggregation", "foraging"):
        for n in (10, 30, 100):
            for mode in MODES:
                r = fused_rate(task, "normal", n, max(1, episodes // 4), maxsteps, repeats, mode)
                scaling[f"{task}_{n}_{mode}"] = round(r["robot_steps_per_s"])
                print(f"{task:12s} {n:3d} robots, {mode:9s}: {r['robot_steps_per_s']:12,.0f} "
                      f"robot-steps/s ({r['env_steps_per_s']:,.0f} env steps/s)")
    results["robot_steps_per_s_normal"] = scaling
    results["reference_at_least_95_percent"] = (None if args.quick else   # too short
                                                bool(min(medians) >= TARGET_RATIO))
    print(json.dumps(results))


if __name__ == "__main__":
    main()
