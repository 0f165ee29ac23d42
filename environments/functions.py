"""Test functions as tasks: the genome is x itself, fitness = −F(x), one evaluation = one step.

* ``rosenbrock`` (paper §2.1, Eq. 3): F(x) = Σ_{i=1}^{d−1} 100 (x_{i+1} − x_i²)² + (x_i − 1)²,
  minimum 0 at x = 1; the initial x ~ N(0, I).  ``maxmsteps = 1`` is the paper's budget of
  10^6 evaluations.
* ``rastrigin``: F(x) = 10 d + Σ_i (x_i² − 10 cos 2π x_i), minimum 0 at x = 0 and about 10^d
  local minima near the integer points; the initial x is uniform in [−5, 5]^d (the box of
  Auger and Hansen's IPOP study).  The multimodal function on which restarts with an
  increasing population (``[ALGO] restarts``) are evaluated.

The initial x is drawn from the seed the loop gives (the run's, or a restart's).  The
functions are deterministic: there is no post-evaluation (the test fitness of a
generation is its best fitness) and the job seed is ignored.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from evorobotpy3.options import Option
from evorobotpy3.registry import register_task
from evorobotpy3.task import EvalResult, Task, TaskSpec

__all__ = ["FunctionTask", "RastriginTask", "RosenbrockTask", "rastrigin_rows", "register",
           "rosenbrock", "rosenbrock_rows"]


def _dimension(default: int, doc: str) -> tuple[Option, ...]:
    return (Option("d", int, default, doc, low=2),)


def rosenbrock(x: np.ndarray) -> float:
    """F_rosen of one vector (Eq. 3)."""
    return float(rosenbrock_rows(np.asarray(x, dtype=np.float64)[None, :])[0])


def rosenbrock_rows(X: np.ndarray) -> np.ndarray:
    """F_rosen of every row of X (the same arithmetic as for one vector, row by row)."""
    head, tail = X[:, :-1], X[:, 1:]
    valley = tail - head * head
    offset = head - 1.0
    return 100.0 * np.einsum("ij,ij->i", valley, valley) + np.einsum("ij,ij->i", offset, offset)


def rastrigin_rows(X: np.ndarray) -> np.ndarray:
    """F_rastrigin of every row of X."""
    return 10.0 * X.shape[1] + np.sum(X * X - 10.0 * np.cos(2.0 * np.pi * X), axis=1)


class FunctionTask(Task):
    """Minimise ``function`` (rows → values) in d dimensions (fitness = −F)."""

    #: the ``environment =`` name, the name in text, and the short name of F
    name: ClassVar[str] = ""
    title: ClassVar[str] = ""
    short: ClassVar[str] = ""
    function: ClassVar[Callable[[np.ndarray], np.ndarray]]
    env_options: ClassVar[tuple[Option, ...]] = ()
    size_options = (("ENV", "d"),)
    deterministic = True

    def __init__(self, env_opts: Mapping[str, Any]) -> None:
        self.nparams = int(env_opts.get("d", self.env_options[0].default))
        self.episodes = 1
        self.pepisodes = 0

    def evaluate(self, genome: np.ndarray, seed: int, episodes: int,
                 collect: bool = False) -> EvalResult:
        row = np.asarray(genome, dtype=np.float64)[None, :]
        return EvalResult(fitness=0.0 - float(type(self).function(row)[0]), steps=1)

    def evaluate_batch(self, genomes: np.ndarray, seeds: Sequence[int], episodes: int,
                       collect: Sequence[bool]) -> list[EvalResult]:
        values = type(self).function(np.asarray(genomes, dtype=np.float64))
        return [EvalResult(fitness=0.0 - float(v), steps=1) for v in values]

    def describe(self) -> list[str]:
        return [f"{self.title} function, d = {self.nparams}, fitness = -F_{self.short}, "
                "1 evaluation = 1 step"]

    def fit_extras(self, bestfit: float, bestgfit: float) -> str:
        """The best F found, as ``f<short> value`` in ``S<seed>.fit``."""
        return f"f{self.short} {-bestgfit:.6g}"


class RosenbrockTask(FunctionTask):
    """Minimise F_rosen in d dimensions (fitness = −F_rosen); x0 ~ N(0, I)."""

    name, title, short = "rosenbrock", "Rosenbrock", "rosen"
    function = staticmethod(rosenbrock_rows)
    env_options = _dimension(50, "dimension of x (the paper uses 50)")

    def initial_genome(self, seed: int) -> np.ndarray:
        return np.random.default_rng(seed).standard_normal(self.nparams)


class RastriginTask(FunctionTask):
    """Minimise F_rastrigin in d dimensions (fitness = −F_rastrigin); x0 ~ U[−5, 5]^d."""

    name, title, short = "rastrigin", "Rastrigin", "rastrigin"
    function = staticmethod(rastrigin_rows)
    env_options = _dimension(10, "dimension of x")

    def initial_genome(self, seed: int) -> np.ndarray:
        return np.random.default_rng(seed).uniform(-5.0, 5.0, self.nparams)


_TASKS = {cls.name: cls for cls in (RosenbrockTask, RastriginTask)}
_DOCS = {"rosenbrock": "Rosenbrock function (paper Eq. 3)",
         "rastrigin": "Rastrigin function (multimodal; for restarts)"}


def _factory(name: str, env_opts: Mapping[str, Any], policy_opts: Mapping[str, Any]) -> Task:
    return _TASKS[name](env_opts)


def register() -> None:
    """Register ``environment = rosenbrock`` and ``environment = rastrigin``."""
    for name, cls in _TASKS.items():
        register_task(TaskSpec(name, _factory, env_options=cls.env_options, doc=_DOCS[name]))
