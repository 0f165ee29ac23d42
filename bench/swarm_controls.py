"""Control controllers and evolved genomes in xdisc: the figures set against the reference's.

* **Foraging, a controller that never moves** (speed action -1, LEDs off, every step): the
  items it delivers per episode.  xdisc gives no item of a cell inside the nest, where the
  robots start, so it earns nothing.
* **Foraging, random controllers**: genomes drawn from N(0, 1) and from the framework's
  initialisation (Xavier, as the ready ``foraging.ini``), ``--genomes`` of each, every one on
  the same ``--episodes`` episodes: the mean items per episode over all of them, of each set
  of ``--set-size`` genomes, and of each genome.
* **Aggregation, evolved genomes**: the best genome of every run of the committed
  reduced-budget study (``docs/results/aggregation/runs``, evolved on 4 episodes of 500
  steps), on ``--episodes`` episodes of 1000 steps.

Each in the paper's setting (fov 90, camera fractions) and in the reference's camera setting
(fov 120, radians).  Episode e (1-based) starts from ``Simulator.reset(e)``.

    python bench/swarm_controls.py                 # 20 episodes, 50 genomes of each kind
    python bench/swarm_controls.py --xdisc DIR     # the same with the xdisc built in DIR
    python bench/swarm_controls.py --quick         # tiny (CI)

The last line is one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
if "--xdisc" in sys.argv[1:-1]:                     # another build's xdisc first
    sys.path.insert(0, str(Path(sys.argv[sys.argv.index("--xdisc") + 1]).resolve()))

import numpy as np  # noqa: E402

from evorobotpy3.policy.net import Network  # noqa: E402
from xdisc import NINPUTS, Simulator  # noqa: E402

SETTINGS = {"fov90_fraction": {"fov": 90.0},                  # (fractions: the default)
            "fov120_radians": {"fov": 120.0, "camera_units": "radians"}}
STILL = (-1.0, 0.0, -1.0, -1.0)      # speed 0, no turn, LEDs off
STUDY = ROOT / "docs" / "results" / "aggregation" / "runs" / "aggregation"


def network(task: str) -> Network:
    """The ready experiments' controller: fully recurrent, 10 hidden, biases, tanh."""
    return Network(NINPUTS[task], 4, nhiddens=10, bias=1, architecture=2, afunction=2,
                   out_type=2, winit=0, nrobots=10)


def never_moving(setting: dict[str, Any], episodes: int, maxsteps: int) -> list[float]:
    """Items delivered per foraging episode when every robot keeps still (step API)."""
    sim = Simulator("foraging", nrobots=10, maxsteps=maxsteps, **setting)
    actions = np.tile(STILL, (10, 1))
    items = []
    for e in range(1, episodes + 1):
        sim.reset(e)
        start = sim.poses
        total, done = 0.0, False
        while not done:
            _, reward, done = sim.step(actions)
            total += reward
        if not np.array_equal(sim.poses, start):
            raise RuntimeError("the still controller moved")
        items.append(total)
    return items


def genome_means(task: str, setting: dict[str, Any], genomes: list[np.ndarray], episodes: int,
                 maxsteps: int) -> list[float]:
    """Mean fitness over episodes 1..episodes of each genome (fused evaluation)."""
    sim = Simulator(task, nrobots=10, maxsteps=maxsteps, **setting)
    seeds = list(range(1, episodes + 1))
    return [float(sim.evaluate(g, seeds)[0].mean()) for g in genomes]


def summary(values: list[float]) -> dict[str, float]:
    v = np.asarray(values)
    return {"mean": round(float(v.mean()), 3), "min": round(float(v.min()), 3),
            "max": round(float(v.max()), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny runs (CI)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--genomes", type=int, default=50, help="random genomes of each kind")
    parser.add_argument("--set-size", type=int, default=10, help="random genomes per set")
    parser.add_argument("--xdisc", metavar="DIR", help="import xdisc from DIR (another build)")
    args = parser.parse_args()
    episodes, ngenomes, maxsteps = (2, 2, 100) if args.quick else (args.episodes, args.genomes,
                                                                  1000)
    import xdisc

    out: dict[str, Any] = {"xdisc": str(Path(xdisc.__file__).parent), "episodes": episodes,
                           "maxsteps": maxsteps}
    net = network("foraging")
    random = {"normal": [np.random.default_rng(g).standard_normal(net.nparams)
                         for g in range(1, ngenomes + 1)],
              "xavier": [net.init_params(g) for g in range(1, ngenomes + 1)]}
    evolved = sorted(STUDY.glob("*/bestgS*.npy"))
    names = [f"{p.parent.name}/{p.stem}" for p in evolved]
    nparams = network("aggregation").nparams
    genomes = [np.load(p).ravel()[:nparams] for p in evolved]
    if args.quick:
        names, genomes = names[:2], genomes[:2]
    for key, setting in SETTINGS.items():
        try:
            Simulator("foraging", **setting)
        except TypeError:                       # a build without this option
            out[key] = None
            continue
        res: dict[str, Any] = {}
        still = never_moving(setting, episodes, maxsteps)
        res["foraging_never_moving_items"] = summary(still)
        for kind, gs in random.items():
            means = genome_means("foraging", setting, gs, episodes, maxsteps)
            size = max(1, min(args.set_size, len(means)))
            sets = [float(np.mean(means[k:k + size])) for k in range(0, len(means), size)]
            res[f"foraging_random_{kind}_items"] = {
                "genomes": len(means), "mean": round(float(np.mean(means)), 3),
                "sets": summary(sets), "per_genome": summary(means)}
        fits = genome_means("aggregation", setting, genomes, episodes, maxsteps)
        order = np.argsort(fits)[::-1]
        res["aggregation_evolved"] = {"best": names[order[0]], "best_fitness": round(
            fits[order[0]], 3), **summary(fits),
            "per_genome": {names[k]: round(fits[k], 3) for k in order}}
        out[key] = res
        rn, rx = res["foraging_random_normal_items"], res["foraging_random_xavier_items"]
        print(f"{key}: never moving {summary(still)} items/episode; random N(0,1) "
              f"{rn['mean']} (sets {rn['sets']['min']}-{rn['sets']['max']}), Xavier "
              f"{rx['mean']} (sets {rx['sets']['min']}-{rx['sets']['max']}); aggregation "
              f"evolved {res['aggregation_evolved']['min']}-{res['aggregation_evolved']['max']}"
              f" (best {names[order[0]]})")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
