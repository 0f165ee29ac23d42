"""Evaluation on MPI ranks (``mpiexec -n K python bin/es.py ...``), through mpi4py.

Every rank runs the whole generation loop with the same deterministic strategy, so every
rank already holds all candidate rows; a rank evaluates rows ``rank, rank + K, rank + 2K,
...`` (any number of rows, any K) and the per-row results – fitness, steps, invalid
episodes, normalisation sums: O(λ) numbers, never parameter vectors – are
all-gathered, so every rank continues with identical numbers.  Rank 0 alone is root
(prints and writes files).

MPI is detected from the launcher's environment variables *before* mpi4py is imported
(importing it initialises MPI), so a plain ``python bin/es.py`` never touches MPI.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..blas import single_blas_thread
from ..task import EvalResult, Task
from .evaluation import EvaluationError, Evaluator

__all__ = ["MPIEvaluator", "launched_size", "process_is_root", "root_decides", "world_comm"]

#: Variables that MPI launchers set to the number of processes (MPICH/Hydra, Intel MPI,
#: Open MPI, and srun with a PMI plugin).
_SIZE_VARS = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "PMIX_SIZE")
_RANK_VARS = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK")

_comm: Any = None
_resolved = False


def launched_size() -> int:
    """Number of processes the launcher says it started (1 when not under MPI)."""
    for name in _SIZE_VARS:
        value = os.environ.get(name, "")
        if value.isdigit() and int(value) > 1:
            return int(value)
    if any(name in os.environ for name in _RANK_VARS):
        value = os.environ.get("SLURM_STEP_NUM_TASKS", os.environ.get("SLURM_NTASKS", ""))
        if value.isdigit():
            return int(value)
    return 1


def world_comm() -> Any:
    """``MPI.COMM_WORLD`` when this program runs as one of several MPI processes, else None.

    Raises RuntimeError when a launcher started several processes but mpi4py is missing
    (they would otherwise each run the whole experiment and overwrite each other's files).
    """
    global _comm, _resolved
    if _resolved:
        return _comm
    if launched_size() > 1:
        try:
            from mpi4py import MPI
        except ImportError as err:
            raise RuntimeError(
                f"started by an MPI launcher with {launched_size()} processes, but mpi4py "
                f"cannot be imported ({err}); install it, e.g. pip install mpich mpi4py") from None
        if MPI.COMM_WORLD.Get_size() > 1:
            _comm = MPI.COMM_WORLD
    _resolved = True
    return _comm


def process_is_root() -> bool:
    """False on MPI ranks other than 0 (which must neither print nor write files)."""
    comm = world_comm()
    return comm is None or comm.Get_rank() == 0


def root_decides(check: Callable[[], object]) -> None:
    """Run ``check`` on rank 0 only and raise its exception on every rank.

    Checks of the output folder (locks, earlier runs) must be made by one process: rank 0
    starts its run, and takes the run's lock, while a slower rank may still be checking, and
    would then refuse a lock that rank 0 holds and leave rank 0 waiting for it in the first
    all-gather.  Without MPI, ``check`` simply runs.  Rank 0 raises what ``check`` raised
    (ValueError, RuntimeError, OSError); the other ranks, which print nothing, raise a
    RuntimeError with its message, so that every rank stops.  Any other exception on
    rank 0 ends the program (mpiexec then stops every rank)."""
    comm = world_comm()
    if comm is None:
        check()
        return
    if comm.Get_rank() != 0:
        message = comm.bcast(None, root=0)
        if message is not None:
            raise RuntimeError(message)
        return
    try:
        check()
    except (ValueError, RuntimeError, OSError) as err:
        comm.bcast(str(err), root=0)
        raise
    comm.bcast(None, root=0)


def _mpi_max() -> Any:
    """``MPI.MAX``; mpi4py is imported only once a launcher asked for MPI (see the module doc)."""
    from mpi4py import MPI

    return MPI.MAX


class MPIEvaluator(Evaluator):
    """Rows split statically over the ranks of ``comm``; results all-gathered."""

    def __init__(self, task: Task, comm: Any) -> None:
        self.task = task
        self.comm = comm
        self.rank = int(comm.Get_rank())
        self.size = int(comm.Get_size())
        self.is_root = self.rank == 0

    def rows_of(self, n: int, rank: int | None = None) -> range:
        """The rows of an n-row batch that ``rank`` (default: this one) evaluates."""
        return range(self.rank if rank is None else rank, n, self.size)

    def evaluate(self, genomes: np.ndarray, seeds: Sequence[int], episodes: int,
                 collect: Sequence[bool] | None = None,
                 stop_check: Callable[[], bool] | None = None) -> list[EvalResult]:
        n = len(genomes)
        flags = collect if collect is not None else [False] * n
        mine: list[tuple[int, float, int, int, np.ndarray | None]] = []
        failure: tuple[str, str] | None = None
        with single_blas_thread():
            for k in self.rows_of(n):
                try:
                    r = self.task.evaluate(genomes[k], int(seeds[k]), episodes,
                                           bool(flags[k]))
                except Exception as err:  # reported on every rank, so none waits forever
                    failure = (f"MPI rank {self.rank} failed evaluating row {k} (job seed "
                               f"{int(seeds[k])}): {type(err).__name__}: {err}",
                               traceback.format_exc())
                    break
                mine.append((k, float(r.fitness), int(r.steps), int(r.invalid),
                             r.norm_stats))
        gathered = self.comm.allgather((mine, failure))
        for _, fail in gathered:
            if fail is not None:
                raise EvaluationError(fail[0], fail[1])
        results: list[EvalResult | None] = [None] * n
        for rows, _ in gathered:
            for k, fitness, steps, invalid, norm_stats in rows:
                results[k] = EvalResult(fitness, steps, norm_stats, invalid)
        missing = [k for k, r in enumerate(results) if r is None]
        if missing:  # pragma: no cover - would be a bug in rows_of
            raise EvaluationError(f"MPI all-gather lost rows {missing}")
        return results  # type: ignore[return-value]

    def set_task_state(self, state: Mapping[str, np.ndarray]) -> None:
        self.task.set_state(state)

    def agree_each(self, flags: Sequence[bool]) -> tuple[bool, ...]:
        mine = np.array([bool(flag) for flag in flags], dtype=np.int32)
        agreed = np.empty_like(mine)
        self.comm.Allreduce(mine, agreed, op=_mpi_max())
        return tuple(bool(v) for v in agreed)
