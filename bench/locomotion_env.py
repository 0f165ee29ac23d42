"""Steps per second of our locomotion envs against pybullet-envs-gymnasium, in one run.

For each robot it times, interleaved so that machine load hits all alike:
ours-v0 and peer-v0 (the same physics, observation and reward: the fair comparison),
ours-v5, and the physics floor (torques + stepSimulation only, on our env's world).
Random actions in [-1, 1] (seed 12345), 10 episodes x 1000 steps with termination ignored
(a reset every 1000 steps, included in the time), median of 3 runs, each on a fresh env.

When the policy module exists it also times one full generation of the halfcheetah
experiment (environments/halfcheetah.ini) with the network in the loop and reports the share
of the time spent inside ``stepSimulation``.

Usage: ``python bench/locomotion_env.py [--quick]``; the last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import pybullet

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from environments import locomotion  # noqa: E402


def _peer_classes() -> dict[str, type]:
    """The peer's raw v0 classes, or {} when pybullet-envs-gymnasium is not installed."""
    try:
        from pybullet_envs_gymnasium.gym_locomotion_envs import (
            HalfCheetahBulletEnv,
            HopperBulletEnv,
        )
    except ImportError:
        return {}
    return {"HalfCheetah": HalfCheetahBulletEnv, "Hopper": HopperBulletEnv}


def steps_per_second(make_env, actions: np.ndarray, episodes: int, physics_only: bool) -> float:
    """Wall-clock steps/s of ``episodes`` x len(actions) steps on a fresh env."""
    env = make_env()
    env.reset(seed=0)
    step = env.step
    if physics_only:
        cid, body, joints, max_torque = env._client, env._robot, env._actuated, env._max_torque

        def step(a):  # noqa: F811  (the physics floor: torques + one stepSimulation)
            forces = [m * min(max(x, -1.0), 1.0)
                      for m, x in zip(max_torque, a.tolist(), strict=True)]
            pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL,
                                               forces=forces, physicsClientId=cid)
            pybullet.stepSimulation(physicsClientId=cid)

    start = time.perf_counter()
    for episode in range(episodes):
        env.reset(seed=episode)
        for a in actions:
            step(a)
    elapsed = time.perf_counter() - start
    env.close()
    return episodes * len(actions) / elapsed


def bench_envs(steps: int, episodes: int, repeats: int) -> dict[str, dict[str, float]]:
    """Median steps/s per (robot, implementation) and the ours/peer ratio."""
    peers = _peer_classes()
    robots = {
        "HalfCheetah": (locomotion.HalfCheetahStandardEnv, locomotion.HalfCheetahEvolutionEnv),
        "Hopper": (locomotion.HopperStandardEnv, locomotion.HopperEvolutionEnv),
    }
    results: dict[str, dict[str, float]] = {}
    for robot, (ours_v0, ours_v5) in robots.items():
        actions = np.random.default_rng(12345).uniform(
            -1, 1, (steps, ours_v0.model.act_dim)).astype(np.float32)
        impls = {"ours_v0": (ours_v0, False), "ours_v5": (ours_v5, False),
                 "physics": (ours_v0, True)}
        if robot in peers:
            impls["peer_v0"] = (peers[robot], False)
        runs: dict[str, list[float]] = {name: [] for name in impls}
        for _ in range(repeats):
            for name, (cls, physics_only) in impls.items():
                runs[name].append(steps_per_second(cls, actions, episodes, physics_only))
        row = {name: round(statistics.median(values), 1) for name, values in runs.items()}
        if "peer_v0" in row:
            row["ratio_v0"] = round(row["ours_v0"] / row["peer_v0"], 3)
        row["python_share_ours_v0"] = round(1.0 - row["ours_v0"] / row["physics"], 3)
        results[robot] = row
    return results


def bench_generation(quick: bool) -> dict[str, float | str]:
    """One generation of environments/halfcheetah.ini with the policy, physics share."""
    try:
        from evorobotpy3 import config, evoalgo, policy  # noqa: F401
    except ImportError as error:
        return {"skipped": f"framework not available: {error}"}
    return _time_generation(quick)


def _time_generation(quick: bool) -> dict[str, float | str]:
    """Time one evaluation generation through the policy task; wraps stepSimulation."""
    import environments  # noqa: F401  (registers the envs and tasks)
    from evorobotpy3 import config
    from evorobotpy3.registry import get_task_spec

    ini = os.path.join(ROOT, "environments", "halfcheetah.ini")
    experiment = config.load(ini)
    spec = get_task_spec(experiment.environment)
    task = spec.factory(experiment.environment, experiment.env, experiment.policy)
    genome = task.initial_genome(1)
    n_evals = 2 * (4 + int(3 * np.log(task.nparams)))  # xNES_s: 2 lambda evaluations
    if quick:
        n_evals = 2
    rng = np.random.default_rng(0)
    physics_time = 0.0
    original = pybullet.stepSimulation

    def timed_step(*args, **kwargs):
        nonlocal physics_time
        t0 = time.perf_counter()
        original(*args, **kwargs)
        physics_time += time.perf_counter() - t0

    pybullet.stepSimulation = timed_step
    try:
        steps = 0
        start = time.perf_counter()
        for k in range(n_evals):
            candidate = genome + 0.1 * rng.standard_normal(genome.size)
            result = task.evaluate(candidate, seed=k, episodes=task.episodes)
            steps += result.steps
        elapsed = time.perf_counter() - start
    finally:
        pybullet.stepSimulation = original
        task.close()
    return {"evaluations": n_evals, "episodes_per_eval": task.episodes, "steps": steps,
            "seconds": round(elapsed, 3), "steps_per_s": round(steps / elapsed, 1),
            "physics_share": round(physics_time / elapsed, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few seconds (CI)")
    args = parser.parse_args()
    if args.quick:
        envs = bench_envs(steps=300, episodes=2, repeats=1)
    else:
        envs = bench_envs(steps=1000, episodes=10, repeats=3)
    for robot, row in envs.items():
        print(f"{robot:12s} " + "  ".join(f"{k}={v}" for k, v in row.items()))
    try:
        generation = bench_generation(args.quick)
    except Exception as error:  # the framework is young: report, do not hide the env figures
        generation = {"skipped": f"{type(error).__name__}: {error}"}
    print("generation   " + "  ".join(f"{k}={v}" for k, v in generation.items()))
    print(json.dumps({"envs": envs, "generation": generation, "quick": args.quick}))


if __name__ == "__main__":
    main()
