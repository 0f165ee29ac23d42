"""CPU time of one ask+tell (no evaluations) of our strategies against their peers, per d.

Peers, each at its library's defaults with our λ = 4 + ⌊3 ln d⌋ and σ0:
pycma 4.x (CMA-ES, active by default) for our CMA-ES; evosax 0.3 (JAX, jitted ask and
tell) for sNES (``SNES``), OpenAI-ES (``Open_ES``: 2 × 20 mirrored candidates, Adam 0.01,
σ = 0.02, as ours) and xNES (``xNES``, at d ≤ 953: its update forms a λ×d×d tensor).
CMA-ES, pycma and xNES keep d×d matrices and stop at d = 5000; sNES and OpenAI-ES go on
to d = 20000.

One CPU thread for everything measured: the process is pinned to one core
(``os.sched_setaffinity``), BLAS runs one thread (threadpoolctl) and XLA is told to use one
(``XLA_FLAGS`` set before jax loads).  The figure is process CPU time of ask + tell per
generation (the dummy sphere fitness is computed outside the timed region; evosax's
arrays are waited for with ``block_until_ready``; its jit compilation happens before).
Enough generations to include the lazily amortised eigendecompositions of both CMA-ES
codes.  Rounds are interleaved (every optimiser once per round, so all see the same
machine load); each figure is the median over rounds with its range, and each ratio
ours/peer is taken within a round, then summarised the same way.  The JSON names the CPU
and the BLAS kernel that ran (:func:`evorobotpy3.machine.blas_kernels`).

evosax and jax are not dependencies of evorobotpy3: without them the bench says in one
line what to install and reports the peers it has.

``snes_draw`` and ``openaies_draw`` time numpy drawing the directions of one ask alone
(``rng.standard_normal``, float64): the floor of those two strategies, since the run files
must stay byte-identical; evosax draws float32 normals with JAX (x64 off, its default), and
the ``*_draw_over_evosax`` ratios show how much of its lead that draw is.

Targets: CMA-ES ≤ pycma at every d; sNES and OpenAI-ES ≤ evosax at d = 5000 and 20000;
xNES ≤ 25 ms and sNES ≤ 1 ms at d = 1656.

    python bench/es_update.py            # d = 406, 953, 1656, 5000, 20000 (about 20 min)
    python bench/es_update.py --quick    # d = 406, 953 (under a minute; CI)
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false "
                                   "intra_op_parallelism_threads=1")

import argparse  # noqa: E402  (XLA_FLAGS must be set before anything can load jax)
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from evorobotpy3.machine import blas_kernels, machine  # noqa: E402
from evorobotpy3.strategies.cmaes import CMAES  # noqa: E402
from evorobotpy3.strategies.openaies import OpenAIES  # noqa: E402
from evorobotpy3.strategies.sampling import gaussian_directions  # noqa: E402
from evorobotpy3.strategies.snes import SNES  # noqa: E402
from evorobotpy3.strategies.strategy import default_samplesize  # noqa: E402
from evorobotpy3.strategies.xnes import XNES  # noqa: E402

#: The largest d at which the strategies with d×d matrices (and pycma) run.
MATRIX_D_MAX = 5000
#: The largest d at which evosax's xNES runs (it builds a λ×d×d array every tell).
EVOSAX_XNES_D_MAX = 953
#: The dimensions of a full run and of --quick.
FULL_DIMS = (406, 953, 1656, 5000, 20000)
QUICK_DIMS = (406, 953)
#: What to install for the evosax peers.
EVOSAX_HINT = "pip install jax jaxlib evosax"

#: Each timer: (d, generations) -> mean CPU seconds per ask+tell.
Timer = Callable[[int, int], float]


def pin_to_one_core(cpu: int | None) -> int:
    """Pin this process (and every thread it starts) to one core; returns its number."""
    allowed = sorted(os.sched_getaffinity(0))
    core = allowed[-1] if cpu is None else cpu
    os.sched_setaffinity(0, {core})
    return core


def time_ours(cls: type, opts: dict[str, Any]) -> Timer:
    def timer(d: int, gens: int) -> float:
        es = cls(np.full(d, 1.0), opts)
        cpu = 0.0
        for g in range(gens):
            rng = np.random.default_rng([1, g])
            c0 = time.process_time()
            x = es.ask(rng)
            c1 = time.process_time()
            f = -np.einsum("ij,ij->i", x, x)
            c2 = time.process_time()
            es.tell(f)
            cpu += (c1 - c0) + (time.process_time() - c2)
        return cpu / gens
    return timer


def time_draw(cls: type) -> Timer:
    """The floor under ``cls``'s ask: numpy drawing its directions alone (the same
    float64 standard normals from the same generator, which byte-identical runs need)."""
    def timer(d: int, gens: int) -> float:
        rows = cls(np.zeros(d), {}).dimensions["pairs" if cls is OpenAIES else "lam"]
        cpu = 0.0
        for g in range(gens):
            rng = np.random.default_rng([1, g])
            c0 = time.process_time()
            gaussian_directions(rng, rows, d)
            cpu += time.process_time() - c0
        return cpu / gens
    return timer


def time_pycma(d: int, gens: int) -> float:
    """pycma's ask+tell with its default options (active CMA) at our λ and σ0 = 0.5."""
    import cma

    es = cma.CMAEvolutionStrategy(np.full(d, 1.0), 0.5, {"popsize": default_samplesize(d),
                                                         "seed": 1, "verbose": -9})
    cpu = 0.0
    for _ in range(gens):
        c0 = time.process_time()
        x = es.ask()
        c1 = time.process_time()
        f = [float(v @ v) for v in x]
        c2 = time.process_time()
        es.tell(x, f)
        cpu += (c1 - c0) + (time.process_time() - c2)
    return cpu / gens


def evosax_timer(name: str) -> Timer:
    """An evosax strategy's jitted ask+tell (compiled before the timed generations)."""
    import jax
    import jax.numpy as jnp
    import optax
    from evosax.algorithms import SNES as EvosaxSNES
    from evosax.algorithms import Open_ES, xNES

    def build(d: int) -> Any:
        if name == "openaies":
            return Open_ES(2 * OpenAIES.resolve({})["samplesize"], jnp.zeros(d),
                           optimizer=optax.adam(0.01),
                           std_schedule=optax.constant_schedule(0.02))
        return (EvosaxSNES if name == "snes" else xNES)(default_samplesize(d), jnp.zeros(d))

    built: dict[int, Any] = {}       # one object per d: jax compiles its ask/tell once

    def timer(d: int, gens: int) -> float:
        if d not in built:
            built[d] = build(d)
        algo = built[d]
        params = algo.default_params
        key = jax.random.key(1)
        state = algo.init(key, jnp.full(d, 1.0), params)
        for _ in range(2):      # compile ask and tell (twice: tell's state types settle)
            x, state = algo.ask(key, state, params)
            state, _ = algo.tell(key, x, jnp.sum(x * x, axis=1), state, params)
        jax.block_until_ready(state)
        cpu = 0.0
        for _ in range(gens):
            key, ask_key, tell_key = jax.random.split(key, 3)
            c0 = time.process_time()
            x, state = algo.ask(ask_key, state, params)
            x.block_until_ready()
            c1 = time.process_time()
            f = jnp.sum(x * x, axis=1).block_until_ready()
            c2 = time.process_time()
            state, _ = algo.tell(tell_key, x, f, state, params)
            jax.block_until_ready(state)
            cpu += (c1 - c0) + (time.process_time() - c2)
        return cpu / gens
    return timer


def peers_available() -> dict[str, str | None]:
    """Version of each peer library (cma, evosax, jax), None when it cannot be imported;
    evosax counts as missing without jax."""
    from importlib import metadata

    found: dict[str, str | None] = {}
    for module in ("cma", "jax", "evosax"):
        try:
            __import__(module)
            found[module] = metadata.version(module)
        except (ImportError, metadata.PackageNotFoundError):
            found[module] = None
    if found["jax"] is None:
        found["evosax"] = None
    return found


def generations(d: int, quick: bool) -> dict[str, int]:
    """Generations per round: CMA-ES codes over two eigendecomposition gaps (one at
    d ≥ 5000 and with --quick), the others a fixed number."""
    gap = CMAES(np.zeros(min(d, MATRIX_D_MAX)), {}).eigen_every
    one_gap = quick or d >= MATRIX_D_MAX
    cma = max(5, math.ceil(gap) + 1 if one_gap else 2 * math.ceil(gap) + 1)
    light = 20 if quick else (60 if d < 20000 else 30)
    return {"pycma": cma, "cmaes": cma, "xnes": max(5, min(cma, 20)),
            "evosax_xnes": max(5, min(cma, 20)), "snes": light, "evosax_snes": light,
            "openaies": light, "evosax_openaies": light, "snes_draw": light,
            "openaies_draw": light}


def timers_at(d: int, peers: dict[str, str | None], quick: bool) -> dict[str, Timer]:
    """The optimisers measured at dimension d (evosax's xNES only at the smallest d of
    --quick: it is slow)."""
    out: dict[str, Timer] = {}
    if d <= MATRIX_D_MAX:
        out["pycma"] = time_pycma   # required: main() stops without cma
        out["cmaes"] = time_ours(CMAES, {})
        out["xnes"] = time_ours(XNES, {})
        if peers["evosax"] and d <= (QUICK_DIMS[0] if quick else EVOSAX_XNES_D_MAX):
            out["evosax_xnes"] = evosax_timer("xnes")
    out["snes"] = time_ours(SNES, {})
    out["openaies"] = time_ours(OpenAIES, {})
    out["snes_draw"] = time_draw(SNES)
    out["openaies_draw"] = time_draw(OpenAIES)
    if peers["evosax"]:
        out["evosax_snes"] = evosax_timer("snes")
        out["evosax_openaies"] = evosax_timer("openaies")
    return out


#: ratio name -> (ours, peer)
RATIOS = {"cmaes_over_pycma": ("cmaes", "pycma"), "xnes_over_evosax": ("xnes", "evosax_xnes"),
          "snes_over_evosax": ("snes", "evosax_snes"),
          "openaies_over_evosax": ("openaies", "evosax_openaies"),
          "snes_draw_over_evosax": ("snes_draw", "evosax_snes"),
          "openaies_draw_over_evosax": ("openaies_draw", "evosax_openaies")}


def summary(values: list[float], scale: float = 1.0) -> dict[str, float]:
    """Median and range of ``values`` (times ``scale``)."""
    v = np.asarray(values) * scale
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def measure(d: int, rounds: int, peers: dict[str, str | None], quick: bool
            ) -> dict[str, Any]:
    """Every optimiser at d, ``rounds`` interleaved rounds: medians, ranges and ratios."""
    timers = timers_at(d, peers, quick)
    gens = generations(d, quick)
    cpu: dict[str, list[float]] = {name: [] for name in timers}
    for _ in range(rounds):
        for name, timer in timers.items():
            cpu[name].append(timer(d, gens[name]))
    row: dict[str, Any] = {"lambda": default_samplesize(d), "rounds": rounds,
                           "generations": {n: gens[n] for n in timers}}
    row["cpu_ms"] = {name: summary(values, 1e3) for name, values in cpu.items()}
    row["ratios"] = {key: summary([a / b for a, b in zip(cpu[ours], cpu[peer], strict=True)])
                     for key, (ours, peer) in RATIOS.items() if ours in cpu and peer in cpu}
    return row


def targets(results: dict[str, dict[str, Any]]) -> dict[str, bool]:
    """The targets of the module docstring that these results can decide."""
    out: dict[str, bool] = {}
    cma = [r["ratios"]["cmaes_over_pycma"]["median"] for r in results.values()
           if "cmaes_over_pycma" in r["ratios"]]
    if cma:
        out["cmaes_le_pycma_all_d"] = all(v <= 1.0 for v in cma)
    for d in ("5000", "20000"):
        for name in ("snes", "openaies"):
            ratio = results.get(d, {}).get("ratios", {}).get(f"{name}_over_evosax")
            if ratio:
                out[f"{name}_le_evosax_d{d}"] = ratio["median"] <= 1.0
    if "1656" in results:
        ms = results["1656"]["cpu_ms"]
        out["xnes_1656_le_25ms"] = ms["xnes"]["median"] <= 25.0
        out["snes_1656_le_1ms"] = ms["snes"]["median"] <= 1.0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only d = 406 and 953")
    parser.add_argument("--dims", type=int, nargs="*", help="override the list of d")
    parser.add_argument("--rounds", type=int, default=None,
                        help="interleaved rounds (default 5; 3 with --quick)")
    parser.add_argument("--cpu", type=int, default=None,
                        help="the core to pin to (default: the last one allowed)")
    args = parser.parse_args()
    from _requires import require  # bench/_requires.py: the script's folder

    require("cma")
    dims = args.dims or list(QUICK_DIMS if args.quick else FULL_DIMS)
    rounds = args.rounds or (3 if args.quick else 5)
    core = pin_to_one_core(args.cpu)
    peers = peers_available()
    if peers["evosax"] is None:
        print(f"evosax peers skipped (not installed): {EVOSAX_HINT}", flush=True)
    warnings.filterwarnings("ignore")
    results: dict[str, dict[str, Any]] = {}
    with threadpool_limits(1):
        for d in dims:
            row = measure(d, rounds, peers, args.quick)
            results[str(d)] = row
            ms = row["cpu_ms"]
            print(f"d={d:5d} λ={row['lambda']:2d} CPU ms (median of {rounds} rounds): "
                  + "  ".join(f"{n} {v['median']:.3f}" for n, v in ms.items())
                  + " | " + "  ".join(f"{k} {v['median']:.2f} [{v['min']:.2f}, {v['max']:.2f}]"
                                      for k, v in row["ratios"].items()), flush=True)
    print(json.dumps({"bench": "es_update", "threads": 1, "pinned_core": core,
                      "timer": "process_time", "cpu": machine()["cpu"],
                      "blas": blas_kernels(), "peers": peers, "per_d": results,
                      "targets": targets(results)}))


if __name__ == "__main__":
    main()
