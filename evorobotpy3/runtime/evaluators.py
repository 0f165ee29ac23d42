"""The choice of evaluator for a run: MPI ranks, local worker processes, or serial.

Above the evaluators it chooses between (:mod:`.evaluation`, :mod:`.workers`, :mod:`.mpi`),
so none of them needs to know the others.
"""

from __future__ import annotations

from collections.abc import Callable

from ..config import Experiment
from ..task import Task
from .evaluation import Evaluator, SerialEvaluator
from .mpi import MPIEvaluator, world_comm
from .workers import ProcessEvaluator

__all__ = ["create_evaluator"]


def create_evaluator(exp: Experiment, task: Task, workers: int = 1, *,
                     notify: Callable[[str], None] | None = None) -> Evaluator:
    """The evaluator for this process: MPI when launched by ``mpiexec -n K`` (K > 1,
    whatever ``workers`` says), else serial for ``workers == 1`` and ``workers`` local
    processes otherwise.  ``notify`` receives one-line notices (a replaced worker)."""
    if workers < 1:
        raise ValueError(f"-w must be at least 1, got {workers}")
    comm = world_comm()
    if comm is not None:
        return MPIEvaluator(task, comm)
    if workers == 1:
        return SerialEvaluator(task)
    return ProcessEvaluator(exp, workers, notify=notify)
