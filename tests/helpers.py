"""Shared test helpers: the repository's paths, running bin/ scripts as a user would, and
synthetic run folders laid out as the run writer lays them out.

Importable from every test folder (``tests/`` is on ``sys.path``, see ``conftest.py``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from evorobotpy3.heldout import HeldOut, file_digest
from evorobotpy3.heldout import dumps as heldout_text

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests"
BIN = ROOT / "bin"
CORPUS = TESTS / "corpus"
#: tests/corpus/cases.json: every case of the bad-input corpus and its expected words.
CORPUS_CASES: dict = json.loads((CORPUS / "cases.json").read_text(encoding="utf-8"))


def assert_one_line(code: int, err: str, prog: str, words: list[str], where: str = "") -> str:
    """What every refusal looks like: exit 2 and one line on stderr, ``prog: `` first,
    naming ``where`` and holding ``words``, no traceback.  Returns the line."""
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: ") and where in lines[0], lines[0]
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], f"{word!r} not in {lines[0]!r}"
    return lines[0]


class MadeCases:
    """The ``made`` cases of the corpus (those a test creates: FIFOs, links, mounts,
    races) of one test module, by the prefix of their names: :meth:`covers` marks the
    tests that run them, :meth:`missing` lists those no test runs."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.covered: set[str] = set()

    def __call__(self, name: str) -> list[str]:
        """The words of case ``name``."""
        return CORPUS_CASES["made"][name]

    def covers(self, *names: str):
        def mark(test):
            unknown = [n for n in names if n not in CORPUS_CASES["made"]]
            assert not unknown, f"not in cases.json made: {unknown}"
            self.covered.update(names)
            return test
        return mark

    def missing(self) -> set[str]:
        listed = {n for n in CORPUS_CASES["made"] if n.startswith(self.prefix)}
        return listed ^ self.covered


def _load_module(path: Path, module_name: str):
    """The Python file at ``path`` imported as ``module_name``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def load_script(name: str):
    """``bin/<name>`` as a module, so that its ``main(argv)`` runs in this process."""
    return _load_module(BIN / name, Path(name).stem + "_cli")


def load_bench(name: str):
    """``bench/<name>`` as a module, so that a test calls its functions."""
    return _load_module(ROOT / "bench" / name, "bench_" + Path(name).stem)


def run_script(script: str | Path, *args: object, cwd: Path | None = None,
               timeout: float = 600,
               env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``bin/<script>`` (or a script path) with this interpreter; return the process."""
    full_env = dict(os.environ)
    full_env.setdefault("OPENBLAS_NUM_THREADS", "1")
    if env:
        full_env.update(env)
    return subprocess.run([sys.executable, str(BIN / script), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=full_env)


def write_run(folder: Path, seed: int, variant: str, final: float, weight_scale: float,
              *, nparams: int = 20, ninputs: int = 3, generations: int = 30,
              budget: float = 10000.0, wall_time: float = 100.0, finished: bool = True,
              extras: dict | None = None, environment: str = "Synthetic-v0",
              heldout: float | None | bool = True) -> None:
    """Write the files of one synthetic run as the run writer lays them out.

    A finished run with a finite ``final`` also gets its held-out result (one episode of
    fitness ``heldout``, by default ``final``); ``heldout=False`` writes none."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    steps = np.linspace(budget / generations, budget, generations)
    progress = 1.0 - np.exp(-5.0 * steps / budget)
    with np.errstate(invalid="ignore"):  # final = -inf: a run never post-evaluated
        bestgfit = final * progress / progress[-1]
        bestfit = bestgfit + 0.1 * abs(final)
    rows = np.column_stack([steps, bestfit, bestgfit, bestfit - 1.0, bestfit - 2.0,
                            np.full(generations, weight_scale)])
    np.save(folder / f"statS{seed}.npy", rows.ravel())
    genome = rng.normal(0.0, weight_scale, nparams)
    normalisation = np.concatenate([rng.normal(size=ninputs), np.full(ninputs, 1e6)])
    np.save(folder / f"bestgS{seed}.npy", np.concatenate([genome, normalisation]))
    np.save(folder / f"bestS{seed}.npy", np.concatenate([genome, normalisation]))
    extra_text = "".join(f" {k} {v:.4f}" for k, v in (extras or {}).items())
    (folder / f"S{seed}.fit").write_text(
        f"Seed {seed} (100.0%) gen {generations} msteps 0 bestfit {bestfit[-1]:.2f} "
        f"bestgfit {final:.2f} bestsam {bestfit[-1] - 1:.2f} avgfit {bestfit[-1] - 2:.2f} "
        f"paramsize {weight_scale:.2f}{extra_text}\n")
    record = {"seed": seed, "environment": environment, "algo": variant.split("_")[0],
              "variant": variant, "options": {}, "nparams": nparams,
              "generations": generations, "steps": budget, "budget": budget,
              "wall_time": wall_time, "finished": finished,
              "bestfit": float(bestfit[-1]) if np.isfinite(bestfit[-1]) else None,
              "bestgfit": float(final) if np.isfinite(final) else None,
              "extras": extras or {}}
    (folder / f"runS{seed}.json").write_text(json.dumps(record, allow_nan=False))
    if finished and heldout is not False and np.isfinite(final):
        score = float(final) if heldout is True or heldout is None else float(heldout)
        record = HeldOut(seed, f"bestgS{seed}.npy", file_digest(folder / f"bestgS{seed}.npy"),
                         (score,), (int(budget // generations),))
        (folder / f"heldoutS{seed}.json").write_text(heldout_text(record))


def make_task(root: Path, spec: dict[str, tuple[float, float, float]], seeds=range(1, 9),
              noise: float = 1.0, **kwargs) -> Path:
    """A task folder: {variant: (performance mean, |w| scale, wall time)} × seeds."""
    for index, (label, (mean, scale, wall)) in enumerate(sorted(spec.items())):
        rng = np.random.default_rng(100 + index)
        for seed in seeds:
            write_run(root / label, seed, label, mean + noise * rng.normal(),
                      scale * (1.0 + 0.1 * rng.normal()), wall_time=wall + rng.uniform(),
                      **kwargs)
    return root


def line_after_banner(stream) -> str:
    """The first line ``bin/es.py`` prints after its start banner (``evorobotpy3 X: file``,
    then indented lines), read from a process's stdout: the first progress line of a run."""
    line = stream.readline()
    if line.startswith("evorobotpy3 "):
        line = stream.readline()
        while line.startswith("  "):
            line = stream.readline()
    return line


def closest_pair(poses: np.ndarray) -> float:
    """The smallest distance (mm) between the centres of two robots of ``poses`` (n × 3)."""
    p = np.asarray(poses)[:, :2]
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    return float(d[np.triu_indices(len(p), 1)].min())


def assert_aggregation_start(sim) -> None:
    """The aggregation placement both simulation modes share: the nest its radius + 200 mm
    inside the walls, every robot 200 mm inside them, 500 mm from the nest's centre and
    200 mm from the others."""
    p, (nx, ny, nr) = sim.poses, sim.nest
    assert nr + 200 <= nx <= 5000 - nr - 200 and nr + 200 <= ny <= 5000 - nr - 200
    assert np.all((p[:, :2] >= 200) & (p[:, :2] <= 4800))
    assert np.all(np.hypot(p[:, 0] - nx, p[:, 1] - ny) >= 500)
    assert closest_pair(p) >= 200
