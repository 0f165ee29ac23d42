"""Restarts with an increasing population (``[ALGO] restarts``, IPOP) on Rastrigin, against
pycma's IPOP in the same run.

For seeds 1..N (15 by default) each optimiser of :data:`OPTIMISERS` minimises the d-dim
Rastrigin function (d = 10) from x0 uniform in [−5, 5]^d with σ0 = 2, λ0 = 4 + ⌊3 ln d⌋,
up to 9 restarts with the population doubled each time, until the end of the first
generation whose best candidate has F < 1e-8 (its evaluations are counted) or until the
budget of 10^6 evaluations (counted as the budget):

* ``ipop``: our generation loop (:class:`evorobotpy3.runtime.evoalgo.Run`, the ready file's
  settings: ``environments/rastrigin.ini``) with the paper's CMA-ES (``active = 0``);
* ``ipop_active``: the same with active CMA-ES (``active = 1``);
* ``plain``: our CMA-ES without restarts (``restarts = 0``), for the effect of restarting,
  with a budget of :func:`plain_budget` (a single search has converged long before: F stays
  at its local minimum);
* ``pycma``: ``cma.fmin(..., restarts=9, incpopsize=2)`` with pycma's defaults (active CMA),
  a new x0 from the same box at each restart (a callable x0);
* ``pycma_passive``: the same with ``CMA_active=False`` (the paper's CMA-ES).

Figures: runs that reached F < 1e-8, the median evaluations, and the ratios of medians
``ipop_over_pycma_passive`` and ``ipop_active_over_pycma`` (each our IPOP against pycma's
with the same covariance update), with the two-sided Mann–Whitney p of each pair.
Evaluation counts of seeded runs: nothing is timed.  ``tests/bench/test_ipop_rastrigin.py``
checks the claims on a smaller problem.

    python bench/ipop_rastrigin.py             # Rastrigin-10, 15 seeds (a few CPU minutes)
    python bench/ipop_rastrigin.py --seeds 5
    python bench/ipop_rastrigin.py --quick     # Rastrigin-5, 5 seeds (CI)
"""

from __future__ import annotations

import argparse
import json
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import mannwhitneyu
from threadpoolctl import threadpool_limits

#: A run has succeeded at the end of the first generation whose best F is below this.
F_TARGET = 1e-8
#: Evaluations a run may spend (the ready file's maxmsteps = 1).
BUDGET = 10**6
RESTARTS = 9
SIGMA0 = 2.0

INI = """[EXP]
environment = rastrigin
algo = CMA-ES
[ALGO]
maxmsteps = {budget}
sigma0 = {sigma0}
restarts = {restarts}
popfactor = 2
active = {active}
saveeach = 1000
statinterval = 1000
[ENV]
d = {d}
"""


def plain_budget(d: int) -> int:
    """Evaluations a run without restarts may spend (counted as its budget when it fails)."""
    return 10**4 * d


def rastrigin(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(10.0 * x.size + np.sum(x * x - 10.0 * np.cos(2.0 * np.pi * x)))


def ours(d: int, seed: int, restarts: int, active: int, budget: int = BUDGET) -> int | None:
    """Evaluations our loop needs to F < F_TARGET (None: not within the budget)."""
    import environments  # noqa: F401  (registers rastrigin)
    from evorobotpy3.config import load_experiment
    from evorobotpy3.runtime.evaluation import SerialEvaluator
    from evorobotpy3.runtime.evoalgo import Run

    with tempfile.TemporaryDirectory() as folder:
        ini = Path(folder) / "rastrigin.ini"
        ini.write_text(INI.format(budget=budget / 1e6, sigma0=SIGMA0, restarts=restarts,
                                  active=active, d=d), encoding="utf-8")
        exp = load_experiment(str(ini))
        task = exp.build_task()
        run = Run(exp, task, seed, Path(folder) / "run", SerialEvaluator(task))
        run.should_stop = lambda: -run.bestfit < F_TARGET
        run.run()
        return run.steps if -run.bestfit < F_TARGET else None


def pycma(d: int, seed: int, active: bool) -> int | None:
    """Evaluations pycma's IPOP needs to F < F_TARGET (None: not within the budget)."""
    import cma

    rng = np.random.default_rng(seed)
    options = {"ftarget": F_TARGET, "verbose": -9, "seed": seed, "maxfevals": BUDGET,
               "CMA_active": active}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = cma.fmin(rastrigin, lambda: rng.uniform(-5.0, 5.0, d), SIGMA0,
                          options=options, restarts=RESTARTS, incpopsize=2, bipop=False)
    return int(result[3]) if result[1] < F_TARGET and result[3] <= BUDGET else None


OPTIMISERS: dict[str, Callable[[int, int], int | None]] = {
    "ipop": lambda d, s: ours(d, s, RESTARTS, 0),
    "ipop_active": lambda d, s: ours(d, s, RESTARTS, 1),
    "plain": lambda d, s: ours(d, s, 0, 0, plain_budget(d)),
    "pycma": lambda d, s: pycma(d, s, True),
    "pycma_passive": lambda d, s: pycma(d, s, False),
}
RATIOS = {"ipop_over_pycma_passive": ("ipop", "pycma_passive"),
          "ipop_active_over_pycma": ("ipop_active", "pycma")}


def compare(d: int, nseeds: int) -> dict[str, Any]:
    """Every optimiser on seeds 1..nseeds, interleaved by seed."""
    counts: dict[str, list[int | None]] = {name: [] for name in OPTIMISERS}
    for seed in range(1, nseeds + 1):
        for name, optimise in OPTIMISERS.items():
            counts[name].append(optimise(d, seed))
    spent = {name: [(plain_budget(d) if name == "plain" else BUDGET) if c is None else c
                    for c in values] for name, values in counts.items()}
    median = {name: float(np.median(values)) for name, values in spent.items()}
    # two-sided Mann-Whitney U of each compared pair's counts (failures as the budget)
    p = {key: round(float(mannwhitneyu(spent[a], spent[b]).pvalue), 4)
         for key, (a, b) in RATIOS.items()}
    return {"d": d, "seeds": nseeds,
            "reached": {name: sum(c is not None for c in values)
                        for name, values in counts.items()},
            "median": median,
            "ratios": {key: round(median[a] / median[b], 3) for key, (a, b) in RATIOS.items()},
            "p_mannwhitney": p,
            "evaluations": counts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="Rastrigin-5, 5 seeds (CI)")
    parser.add_argument("--seeds", type=int, default=15)
    parser.add_argument("-d", type=int, default=10, help="dimension (default 10)")
    args = parser.parse_args()
    from _requires import require  # bench/_requires.py: the script's folder

    require("cma")
    from evorobotpy3.machine import blas_kernels

    d, nseeds = (5, 5) if args.quick else (args.d, args.seeds)
    with threadpool_limits(1):
        result = compare(d, nseeds)
    for name in OPTIMISERS:
        print(f"{name:14s} reached {result['reached'][name]:2d}/{nseeds}  median "
              f"{result['median'][name]:10.0f} evaluations")
    print(json.dumps({"bench": "ipop_rastrigin", "quick": args.quick,
                      "blas_kernel": blas_kernels(), **result}))


if __name__ == "__main__":
    main()
