"""Who computes fitness: one interface for the generation loop, several implementations.

The loop hands an evaluator a batch of *jobs* – genome rows, one job seed per row, the
number of episodes and whether each job collects normalisation data – and gets back one
:class:`~evorobotpy3.task.EvalResult` per row, in row order.  Because every job carries
its own seed and results are returned in order, the outcome does not depend on which
process ran which job.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from .task import EvalResult, Task

if TYPE_CHECKING:
    from .config import Experiment

__all__ = ["Evaluator", "SerialEvaluator", "create_evaluator"]


class Evaluator(ABC):
    """Evaluates batches of genomes on a task.

    ``is_root`` is False on the MPI ranks that must neither print nor write files.
    """

    is_root: bool = True

    @abstractmethod
    def evaluate(self, genomes: np.ndarray, seeds: Sequence[int], episodes: int,
                 collect: Sequence[bool] | None = None) -> list[EvalResult]:
        """Evaluate every row of ``genomes`` with its job seed; results in row order."""

    @abstractmethod
    def set_task_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Install shared task state (normaliser) wherever evaluations run."""

    def close(self) -> None:
        """Stop workers and release resources."""

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialEvaluator(Evaluator):
    """Evaluates in the calling process, one job after the other (the default)."""

    def __init__(self, task: Task) -> None:
        self.task = task

    def evaluate(self, genomes: np.ndarray, seeds: Sequence[int], episodes: int,
                 collect: Sequence[bool] | None = None) -> list[EvalResult]:
        flags = collect if collect is not None else [False] * len(genomes)
        return [self.task.evaluate(genomes[k], int(seeds[k]), episodes, bool(flags[k]))
                for k in range(len(genomes))]

    def set_task_state(self, state: Mapping[str, np.ndarray]) -> None:
        self.task.set_state(state)


def create_evaluator(exp: Experiment, task: Task, workers: int = 1) -> Evaluator:
    """The evaluator for ``-w workers`` (1 = serial, in this process)."""
    if workers < 1:
        raise ValueError(f"-w must be at least 1, got {workers}")
    return SerialEvaluator(task)
