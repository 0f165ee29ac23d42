"""Evaluations our CMA-ES needs to reach f < 1e-8, against pycma's default and pycma
without active CMA, with the same λ = 4 + ⌊3 ln d⌋ and σ0 = 0.5.

Problems (:data:`PROBLEMS`): the 100-d sphere (x0 = 1), the 30-d ellipsoid of condition
1e6 in a fixed random rotation (x0 = 1), the 20-d and 50-d Rosenbrock (x0 = 0).  For each
problem and seed 1..N (N = 15 by default) every optimiser of :data:`OPTIMISERS` runs
until the first generation whose best candidate has f < 1e-8 (its evaluations up to the
end of that generation are counted) or until the budget (counted as the budget: a run
stuck at Rosenbrock's local minimum).  The figures are the median evaluations, the runs
that reached the target, and these ratios of medians (:data:`RATIOS`):

* ``active_over_pycma``: our active CMA-ES (``active = 1``) / pycma's default (active);
* ``active_s_over_pycma``: the same with symmetric sampling (2λ evaluations per
  generation, λ mirrored directions) / pycma's default; ``active_s_over_pycma_2lambda``:
  / pycma with popsize 2λ, the same evaluations per generation;
* ``paper_over_pycma_passive``: the paper's CMA-ES (``active = 0``, no negative weights) /
  pycma with ``CMA_active=False``.

Targets (:data:`TARGETS`): active ≤ 1.0 × pycma's default, active_s ≤ 1.0 × pycma at 2λ
(the same evaluations per generation: a mirrored generation evaluates 2λ candidates, and
on these unimodal problems a larger population costs evaluations whatever the sampling),
paper ≤ 1.1 × pycma without active CMA; ``active_s_over_pycma`` is reported without a
target.  The JSON says for each ratio whether it is met and ``target_met`` for all.
Evaluation counts of seeded runs: nothing is timed.  ``tests/bench/test_cma_vs_pycma.py``
checks the --quick problems.  BLAS runs one thread; the JSON names the BLAS kernel
(:func:`evorobotpy3.machine.blas_kernels`).

    python bench/cma_vs_pycma.py            # 4 problems × 15 seeds (about 20 CPU minutes)
    python bench/cma_vs_pycma.py --seeds 5 --problems rosenbrock-50   # one problem
    python bench/cma_vs_pycma.py --quick    # sphere-20, rotated ellipsoid-10, 5 seeds (CI)
"""

from __future__ import annotations

import argparse
import json
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from evorobotpy3.machine import blas_kernels
from evorobotpy3.strategies.cmaes import CMAES
from evorobotpy3.strategies.strategy import default_samplesize

#: A run has converged at the first generation whose best f is below this.
F_TARGET = 1e-8
#: The seed of the ellipsoid's rotation (a fixed problem, the same for every run).
ROTATION_SEED = 12345

Objective = Callable[[np.ndarray], np.ndarray]


def sphere(x: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", x, x)


def rotated_ellipsoid(d: int) -> Objective:
    """Σ 10^(6 i/(d−1)) (R x)_i² with a fixed random rotation R (condition 1e6)."""
    q, r = np.linalg.qr(np.random.default_rng(ROTATION_SEED).standard_normal((d, d)))
    rotation = q * np.sign(np.diagonal(r))
    scale = 1e6 ** (np.arange(d) / (d - 1))

    def f(x: np.ndarray) -> np.ndarray:
        y = x @ rotation.T
        return (y * y) @ scale
    return f


def rosenbrock(x: np.ndarray) -> np.ndarray:
    head, tail = x[:, :-1], x[:, 1:]
    return np.sum(100.0 * (tail - head * head) ** 2 + (head - 1.0) ** 2, axis=1)


#: name -> (objective, d, x0, budget in evaluations)
PROBLEMS: dict[str, tuple[Objective, int, float, int]] = {
    "sphere-100": (sphere, 100, 1.0, 100_000),
    "rotated-ellipsoid-30": (rotated_ellipsoid(30), 30, 1.0, 300_000),
    "rosenbrock-20": (rosenbrock, 20, 0.0, 300_000),
    "rosenbrock-50": (rosenbrock, 50, 0.0, 300_000),
    # --quick
    "sphere-20": (sphere, 20, 1.0, 100_000),
    "rotated-ellipsoid-10": (rotated_ellipsoid(10), 10, 1.0, 200_000),
}
FULL = ("sphere-100", "rotated-ellipsoid-30", "rosenbrock-20", "rosenbrock-50")
QUICK = ("sphere-20", "rotated-ellipsoid-10")

#: optimiser -> ("ours", [ALGO] options) or ("pycma", its options beyond popsize/seed)
OPTIMISERS: dict[str, tuple[str, dict[str, Any]]] = {
    "active": ("ours", {"active": 1}),
    "active_s": ("ours", {"active": 1, "symmetric": 1}),
    "paper": ("ours", {}),
    "paper_s": ("ours", {"symmetric": 1}),
    "pycma": ("pycma", {}),
    "pycma_passive": ("pycma", {"CMA_active": False}),
    "pycma_2lambda": ("pycma", {"lambda_factor": 2}),
}
QUICK_OPTIMISERS = ("active", "paper", "pycma", "pycma_passive")

#: ratio -> (ours, peer); TARGETS: ratio -> the largest value that meets it
RATIOS = {"active_over_pycma": ("active", "pycma"),
          "active_s_over_pycma": ("active_s", "pycma"),
          "active_s_over_pycma_2lambda": ("active_s", "pycma_2lambda"),
          "paper_over_pycma_passive": ("paper", "pycma_passive")}
TARGETS = {"active_over_pycma": 1.0, "active_s_over_pycma_2lambda": 1.0,
           "paper_over_pycma_passive": 1.1}


def ours(f: Objective, d: int, x0: float, budget: int, seed: int,
         opts: dict[str, Any]) -> int:
    es = CMAES(np.full(d, x0), {"sigma0": 0.5, **opts})
    evals, gen = 0, 0
    while evals < budget:
        x = es.ask(np.random.default_rng([seed, gen]))
        fx = f(x)
        evals += x.shape[0]
        gen += 1
        if fx.min() < F_TARGET:
            return evals
        es.tell(-fx)
    return budget


def pycma(f: Objective, d: int, x0: float, budget: int, seed: int,
          opts: dict[str, Any]) -> int:
    import cma

    options = dict(opts)
    popsize = default_samplesize(d) * options.pop("lambda_factor", 1)
    es = cma.CMAEvolutionStrategy(np.full(d, x0), 0.5, {
        "popsize": popsize, "seed": seed, "verbose": -9, "maxfevals": budget, "tolfun": 0,
        "tolx": 0, "tolfunhist": 0, "tolstagnation": 10**9, "tolflatfitness": 10**9,
        **options})
    evals = 0
    while evals < budget:
        x = np.asarray(es.ask())
        fx = f(x)
        evals += x.shape[0]
        if fx.min() < F_TARGET:
            return evals
        es.tell(list(x), list(fx))
    return budget


def run(name: str, problem: str, seed: int) -> int:
    """Evaluations of optimiser ``name`` on ``problem`` with ``seed``."""
    f, d, x0, budget = PROBLEMS[problem]
    kind, opts = OPTIMISERS[name]
    return (ours if kind == "ours" else pycma)(f, d, x0, budget, seed, opts)


def compare(problems: list[str], nseeds: int, names: tuple[str, ...] = tuple(OPTIMISERS)
            ) -> dict[str, dict[str, Any]]:
    """Every optimiser of ``names`` on each problem, seeds 1..nseeds: evaluations, medians,
    runs that reached the target, and the ratios of :data:`RATIOS` with their targets."""
    results = {}
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for problem in problems:
            budget = PROBLEMS[problem][3]
            row: dict[str, Any] = {"budget": budget, "evaluations": {}, "median": {},
                                   "reached": {}}
            for name in names:
                counts = [run(name, problem, s) for s in range(1, nseeds + 1)]
                row["evaluations"][name] = counts
                row["median"][name] = float(np.median(counts))
                row["reached"][name] = sum(c < budget for c in counts)
            row["ratios"] = {key: row["median"][a] / row["median"][b]
                             for key, (a, b) in RATIOS.items() if a in names and b in names}
            row["within_target"] = {key: value <= TARGETS[key]
                                    for key, value in row["ratios"].items() if key in TARGETS}
            results[problem] = row
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="sphere-20 and the rotated ellipsoid-10, 4 optimisers")
    parser.add_argument("--seeds", type=int, default=None,
                        help="number of seeds (default 15; 5 with --quick)")
    parser.add_argument("--problems", nargs="+", choices=list(PROBLEMS), default=None,
                        help="only these problems (e.g. one per process on a busy machine)")
    args = parser.parse_args()
    from _requires import require  # bench/_requires.py: the script's folder

    require("cma")
    problems = args.problems or list(QUICK if args.quick else FULL)
    names = QUICK_OPTIMISERS if args.quick else tuple(OPTIMISERS)
    seeds = args.seeds or (5 if args.quick else 15)
    results = compare(problems, seeds, names)
    for problem, row in results.items():
        print(f"{problem}: " + "  ".join(
            f"{n} {row['median'][n]:.0f} ({row['reached'][n]}/{seeds})" for n in names)
              + " | " + "  ".join(f"{k} {v:.3f}" for k, v in row["ratios"].items()),
              flush=True)
    print(json.dumps({"bench": "cma_vs_pycma", "seeds": seeds, "f_target": F_TARGET,
                      "sigma0": 0.5, "targets": TARGETS, "blas": blas_kernels(),
                      "per_problem": results,
                      "target_met": all(all(r["within_target"].values())
                                        for r in results.values())}))


if __name__ == "__main__":
    main()
