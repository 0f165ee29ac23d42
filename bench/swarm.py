"""Speed of the xdisc swarm simulator with the fused C controller (issue 6).

Env steps per second (one step = every robot sensed, the network run, every robot moved) of
swarm aggregation and swarm foraging with 10 robots, 20 episodes x 1000 steps, one core,
controller parameters drawn from N(0, 1) and from the Xavier initialisation; robot-steps per
second with 10, 30 and 100 robots.  Compared with (a) the reference C++ simulator's figures
measured on this machine (aggregation 78,000 / 86,000, foraging 24,000 / 46,000 env steps/s for
N(0,1) / Xavier; target >= 3x: 250,000 and 100,000 with N(0,1)) and (b) a baseline measured in
the same run: the same simulator stepped from Python through its step API with the numpy
network of evorobotpy3.policy.net (what a pure-Python controller loop costs).

The machine is shared, so every episode is timed several times and its minimum kept, in CPU
time of this process (``time.process_time``; wall-clock figures are reported too).

    python bench/swarm.py            # full: 20 x 1000 steps per measurement, 5 repeats
    python bench/swarm.py --quick    # 2 x 250 steps, 2 repeats (a few seconds; CI)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from evorobotpy3.policy.net import Network  # noqa: E402
from xdisc import NINPUTS, Simulator  # noqa: E402

REFERENCE = {("aggregation", "normal"): 78_000, ("aggregation", "xavier"): 86_000,
             ("foraging", "normal"): 24_000, ("foraging", "xavier"): 46_000}
# the targets with N(0,1) parameters (about 3x the reference for aggregation; the
# foraging figure is the 100,000, i.e. more than 3 x 24,000)
TARGET = {"aggregation": 250_000, "foraging": 100_000}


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
               repeats: int) -> dict[str, float]:
    """Fused evaluation of ``episodes`` episodes (seeds 1..episodes).

    Each episode is timed ``repeats`` times and its minimum kept; the rate is the total
    steps over the sum of these minima (the machine is shared: a minimum per short piece
    filters other processes out better than a minimum over long runs).
    """
    sim = Simulator(task, nrobots=nrobots, maxsteps=maxsteps)
    params = params_of(task, kind, nrobots)
    sim.evaluate(params, [0])                       # warm-up (page faults, clocks)
    cpu = wall = 0.0
    steps = 0
    for seed in range(1, episodes + 1):
        c, w, n = best_time(lambda s=seed: sim.evaluate(params, [s])[1], repeats)
        cpu, wall, steps = cpu + c, wall + w, steps + n
    return {"steps": steps, "env_steps_per_s": steps / cpu, "env_steps_per_s_wall": steps / wall,
            "robot_steps_per_s": steps * nrobots / cpu}


def python_loop_rate(task: str, kind: str, episodes: int, maxsteps: int,
                     repeats: int) -> float:
    """Baseline: the step API driven from Python by the numpy network (same timing rule)."""
    sim = Simulator(task, nrobots=10, maxsteps=maxsteps)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short measurements (CI)")
    args = parser.parse_args()
    episodes, maxsteps, repeats = (2, 250, 2) if args.quick else (20, 1000, 5)
    base_episodes, base_steps = (1, 250) if args.quick else (2, 1000)

    results: dict[str, object] = {"quick": args.quick, "episodes": episodes,
                                  "maxsteps": maxsteps}
    print(f"{'task':12s} {'params':7s} {'env steps/s':>12s} {'wall':>10s} {'x ref':>6s} "
          f"{'python loop':>12s} {'x loop':>7s}")
    for task in ("aggregation", "foraging"):
        for kind in ("normal", "xavier"):
            r = fused_rate(task, kind, 10, episodes, maxsteps, repeats)
            base = python_loop_rate(task, kind, base_episodes, base_steps, repeats)
            ref = REFERENCE[(task, kind)]
            key = f"{task}_{kind}"
            results[key] = {"env_steps_per_s": round(r["env_steps_per_s"]),
                            "env_steps_per_s_wall": round(r["env_steps_per_s_wall"]),
                            "reference": ref,
                            "ratio_vs_reference": round(r["env_steps_per_s"] / ref, 2),
                            "python_loop_env_steps_per_s": round(base),
                            "ratio_vs_python_loop": round(r["env_steps_per_s"] / base, 1)}
            print(f"{task:12s} {kind:7s} {r['env_steps_per_s']:12,.0f} "
                  f"{r['env_steps_per_s_wall']:10,.0f} {r['env_steps_per_s'] / ref:6.2f} "
                  f"{base:12,.0f} {r['env_steps_per_s'] / base:7.1f}")
    scaling = {}
    for task in ("aggregation", "foraging"):
        for n in (10, 30, 100):
            r = fused_rate(task, "normal", n, max(1, episodes // 4), maxsteps, repeats)
            scaling[f"{task}_{n}"] = round(r["robot_steps_per_s"])
            print(f"{task:12s} {n:3d} robots: {r['robot_steps_per_s']:12,.0f} robot-steps/s "
                  f"({r['env_steps_per_s']:,.0f} env steps/s)")
    results["robot_steps_per_s_normal"] = scaling
    agg, forage = results["aggregation_normal"], results["foraging_normal"]
    met = (agg["env_steps_per_s"] >= TARGET["aggregation"]  # type: ignore[index]
           and forage["env_steps_per_s"] >= TARGET["foraging"])  # type: ignore[index]
    results["target_met"] = None if args.quick else bool(met)   # quick runs are too short
    print(json.dumps(results))


if __name__ == "__main__":
    main()
