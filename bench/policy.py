"""Benchmark of the policy network's forward pass and of the rollout overhead.

Measures, in the same run, **CPU time of this process** (``time.process_time``; minimum over
repeats), so that other jobs sharing the cores inflate the figures less than wall time would:

* µs per forward of the 26-50-6 MLP (HalfCheetah: bias, normc, linear outputs, normalisation,
  clip, action noise) for one robot — ours (:class:`evorobotpy3.policy.net.Network`) and a naive
  numpy implementation that allocates its temporaries on every call (the baseline);
* µs per forward of the 14-10-4 fully recurrent net (swarm aggregation) for 10 robots — ours
  and a naive per-call-allocating implementation;
* when the locomotion environments are importable: µs per HalfCheetah environment step
  (``evorobotpy3/HalfCheetahBulletEnv-v0``: the same physics as v5, but it never terminates,
  so every episode has the full length), and the share of a rollout step spent outside the
  environment (``PolicyTask.evaluate`` versus a bare ``env.step`` loop over the same number
  of steps).  Target: ≤ 5 %.

``python bench/policy.py [--quick]``; the last line printed is a JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import timeit
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evorobotpy3.policy.net import Network  # noqa: E402


def per_call_us(fn, number: int, repeat: int) -> float:
    """Minimum over ``repeat`` runs of the mean CPU µs of ``number`` calls."""
    return min(timeit.repeat(fn, number=number, repeat=repeat,
                             timer=time.process_time)) / number * 1e6


def mlp_case(number: int, repeat: int) -> dict[str, float]:
    net = Network(26, 6, nhiddens=50, bias=1, out_type=3, winit=1, action_noise=1,
                  action_noise_range=0.01, normalize=1, clip=1)
    params = net.init_params(1)
    net.set_params(params)
    rng = np.random.default_rng(0)
    net.normalizer.update(np.concatenate([rng.normal(size=26), 5 + rng.random(26), [3.0]]))
    net.reset(1, np.random.default_rng(1))
    obs = rng.normal(size=(1, 26))

    mean, std = net.normalizer.mean.copy(), net.normalizer.std.copy()
    b = params[:56]
    w1 = params[56:56 + 1300].reshape(50, 26)
    w2 = params[1356:].reshape(6, 50)
    noise_rng = np.random.default_rng(1)
    x = obs[0]

    def naive() -> np.ndarray:
        y = np.clip((x - mean) / std, -5.0, 5.0)
        h = np.tanh(w1 @ y + b[:50])
        return w2 @ h + b[50:] + 0.01 * noise_rng.standard_normal(6)

    ours = per_call_us(lambda: net.forward(obs), number, repeat)
    base = per_call_us(naive, number, repeat)
    return {"mlp_forward_us": ours, "mlp_naive_us": base, "mlp_speedup": base / ours}


def swarm_case(number: int, repeat: int) -> dict[str, float]:
    ni, nh, no, n = 14, 10, 4, 10
    net = Network(ni, no, nhiddens=nh, bias=1, architecture=2, nrobots=n)
    params = net.init_params(2)
    net.set_params(params)
    net.reset(n)
    obs = np.random.default_rng(3).random((n, ni))
    bias = params[:nh + no]
    w = params[nh + no:].reshape(nh + no, ni + nh + no)
    state = np.zeros((n, nh + no))

    def naive() -> np.ndarray:
        nonlocal state
        full = np.concatenate([obs, state], axis=1)
        state = np.tanh(full @ w.T + bias)
        return state[:, nh:].copy()

    ours = per_call_us(lambda: net.forward(obs), number, repeat)
    base = per_call_us(naive, number, repeat)
    return {"fr10_forward_us": ours, "fr10_naive_us": base, "fr10_speedup": base / ours}


def rollout_case(steps: int, repeat: int) -> dict[str, float]:
    """HalfCheetah: env step cost and the policy's share of a rollout step."""
    try:
        import gymnasium

        import environments  # noqa: F401  (registers evorobotpy3/HalfCheetahBulletEnv-v0)
        from evorobotpy3.policy.policy import PolicyTask
    except ImportError as err:
        return {"rollout_skipped": str(err)}
    opts = dict(episodes=1, pepisodes=3, maxsteps=steps, nhiddens=50, bias=1, out_type=3,
                winit=1, action_noise=1, normalize=1, clip=1)
    with warnings.catch_warnings():   # gymnasium: "v0 is out of date, consider v5"
        warnings.simplefilter("ignore", DeprecationWarning)
        task = PolicyTask("evorobotpy3/HalfCheetahBulletEnv-v0", {}, opts)
        env = gymnasium.make("evorobotpy3/HalfCheetahBulletEnv-v0")
    genome = task.initial_genome(1) * 0.0       # (almost) zero actions, as below
    zero = np.zeros(env.action_space.shape, dtype=np.float32)

    def bare() -> int:
        env.reset(seed=5)
        n = 0
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(zero)
            n += 1
            if term or trunc:
                break
        return n

    bare_s, policy_s, n_bare, n_policy = [], [], 0, 0
    for _ in range(repeat):
        t0 = time.process_time()
        n_bare = bare()
        bare_s.append(time.process_time() - t0)
        t0 = time.process_time()
        n_policy = task.evaluate(genome, 5, 1).steps
        policy_s.append(time.process_time() - t0)
    env.close()
    task.close()
    step_us = min(bare_s) / n_bare * 1e6
    rollout_us = min(policy_s) / n_policy * 1e6
    return {"halfcheetah_step_us": step_us, "rollout_step_us": rollout_us,
            "policy_overhead_pct": 100.0 * (rollout_us - step_us) / step_us,
            "rollout_steps": n_policy}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few seconds (CI)")
    args = parser.parse_args()
    number, repeat = (2000, 5) if args.quick else (20000, 15)
    result: dict[str, object] = {"quick": args.quick, "timer": "process_time"}
    result.update(mlp_case(number, repeat))
    result.update(swarm_case(number, repeat))
    result.update(rollout_case(300 if args.quick else 1000, 3 if args.quick else 7))
    for key, value in result.items():
        if isinstance(value, float):
            print(f"{key:24s} {value:10.2f}")
    print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v)
                      for k, v in result.items()}))


if __name__ == "__main__":
    main()
