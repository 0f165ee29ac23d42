"""Time of one ask+tell (no evaluations) of CMA-ES, sNES and xNES, next to pycma.

For each d the four optimisers run side by side in this process on a dummy sphere
fitness (computed outside the timed region), at the same λ = 4 + ⌊3 ln d⌋ and σ0.  The
figure is the mean time per generation over enough generations to include the lazily
amortised eigendecompositions of both CMA-ES implementations (at least two gaps, one at
d = 5000), so it is the steady-state cost.  BLAS runs single-threaded (threadpoolctl) to
make the comparison fair and the noise small on a shared machine.

Targets (issue 3): CMA-ES ≤ pycma at every d; xNES ≤ 25 ms and sNES ≤ 1 ms at d = 1656.

    python bench/es_update.py            # d = 406, 953, 1656, 5000 (a few minutes)
    python bench/es_update.py --quick    # d = 406, 953 (seconds; CI)
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from evorobotpy3.cmaes import CMAES
from evorobotpy3.snes import SNES
from evorobotpy3.strategy import default_samplesize
from evorobotpy3.xnes import XNES


def _time_ours(cls: type, d: int, gens: int, seed: int = 1) -> float:
    es = cls(np.full(d, 1.0), {})
    total = 0.0
    for g in range(gens):
        rng = np.random.default_rng([seed, g])
        t0 = time.perf_counter()
        x = es.ask(rng)
        t1 = time.perf_counter()
        f = -np.einsum("ij,ij->i", x, x)
        t2 = time.perf_counter()
        es.tell(f)
        t3 = time.perf_counter()
        total += (t1 - t0) + (t3 - t2)
    return total / gens


def _time_pycma(d: int, lam: int, gens: int, seed: int = 1) -> float:
    import cma

    es = cma.CMAEvolutionStrategy(np.full(d, 1.0), 0.5,
                                  {"popsize": lam, "seed": seed, "verbose": -9})
    total = 0.0
    for _ in range(gens):
        t0 = time.perf_counter()
        x = es.ask()
        t1 = time.perf_counter()
        f = [float(v @ v) for v in x]
        t2 = time.perf_counter()
        es.tell(x, f)
        t3 = time.perf_counter()
        total += (t1 - t0) + (t3 - t2)
    return total / gens


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only d = 406 and 953")
    parser.add_argument("--dims", type=int, nargs="*", help="override the list of d")
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (default 1)")
    args = parser.parse_args()
    dims = args.dims or ([406, 953] if args.quick else [406, 953, 1656, 5000])
    warnings.filterwarnings("ignore")
    results = {}
    with threadpool_limits(args.threads):
        for d in dims:
            lam = default_samplesize(d)
            gap = CMAES(np.zeros(d), {}).eigen_every
            gens = math.ceil(gap) + 1 if d >= 5000 else 2 * math.ceil(gap) + 1
            gens = max(gens, 5)
            row = {"lambda": lam, "generations": gens}
            row["pycma_s"] = _time_pycma(d, lam, gens)
            row["cmaes_s"] = _time_ours(CMAES, d, gens)
            row["xnes_s"] = _time_ours(XNES, d, max(5, min(gens, 20)))
            row["snes_s"] = _time_ours(SNES, d, 50)
            row["cmaes_over_pycma"] = row["cmaes_s"] / row["pycma_s"]
            results[str(d)] = row
            print(f"d={d:5d} λ={lam:2d} gens={gens:3d}  pycma {row['pycma_s'] * 1e3:9.2f} ms"
                  f"  CMA-ES {row['cmaes_s'] * 1e3:9.2f} ms (x{row['cmaes_over_pycma']:.2f})"
                  f"  xNES {row['xnes_s'] * 1e3:8.2f} ms  sNES {row['snes_s'] * 1e3:6.3f} ms",
                  flush=True)
    summary = {
        "bench": "es_update", "threads": args.threads, "per_d": results,
        "cmaes_le_pycma_all": all(r["cmaes_over_pycma"] <= 1.0 for r in results.values()),
    }
    if "1656" in results:
        summary["xnes_1656_ms"] = results["1656"]["xnes_s"] * 1e3
        summary["snes_1656_ms"] = results["1656"]["snes_s"] * 1e3
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
