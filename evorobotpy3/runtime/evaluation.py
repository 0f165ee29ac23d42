"""Who computes fitness: one interface for the generation loop, several implementations.

The loop hands an evaluator a batch of *jobs* – genome rows, one job seed per row, the
number of episodes and whether each job collects normalisation data – and gets back one
:class:`~evorobotpy3.task.EvalResult` per row, in row order.  Because every job carries
its own seed and results are returned in order, the outcome does not depend on which
process ran which job.

* :class:`SerialEvaluator` – in the calling process (``-w 1``, the default);
* :class:`~evorobotpy3.runtime.workers.ProcessEvaluator` – ``-w N`` persistent local worker
  processes, jobs handed out one at a time as workers become free, dead workers replaced;
* :class:`~evorobotpy3.runtime.mpi.MPIEvaluator` – every MPI rank runs the same loop and
  evaluates a static share of the rows; the results are all-gathered.

:func:`evorobotpy3.runtime.evaluators.create_evaluator` picks one.
"""

from __future__ import annotations

import contextlib
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from ..blas import blas_is_multithreaded, single_blas_thread
from ..task import EvalResult, Task

__all__ = ["EvaluationError", "Evaluator", "RootFailed", "SerialEvaluator", "StopRequested"]

T = TypeVar("T")


class EvaluationError(RuntimeError):
    """A job failed where it ran (a worker process or an MPI rank raised).

    ``str(err)`` is one line naming the job and the worker's error; ``details`` holds the
    worker's full traceback text, when there is one.
    """

    def __init__(self, message: str, details: str = "") -> None:
        super().__init__(message)
        self.details = details


class RootFailed(RuntimeError):
    """Raised on the MPI ranks other than 0 when rank 0 failed in an action that it alone
    performs (writing the run's files, taking its lock): they stop with it, silently, while
    rank 0 reports its own error."""


class StopRequested(Exception):
    """The batch was abandoned because a stop was requested while it was being evaluated
    (the ``stop_check`` of :meth:`Evaluator.evaluate`); its candidates are evaluated again
    when the run resumes, with the same seeds."""


class Evaluator(ABC):
    """Evaluates batches of genomes on a task.

    ``is_root`` is False on the MPI ranks that must neither print nor write files.
    Evaluations run with one BLAS thread in every layout (:mod:`evorobotpy3.blas`), so a
    fitness never depends on how many threads the calling process has.
    """

    is_root: bool = True

    @abstractmethod
    def evaluate(self, genomes: np.ndarray, seeds: Sequence[int], episodes: int,
                 collect: Sequence[bool] | None = None,
                 stop_check: Callable[[], bool] | None = None) -> list[EvalResult]:
        """Evaluate every row of ``genomes`` with its job seed; results in row order.

        ``collect`` says which jobs collect normalisation data (none by default).
        ``stop_check``, when given, is polled by evaluators that wait for other processes
        (:class:`~evorobotpy3.runtime.workers.ProcessEvaluator`): once it returns True the
        batch is abandoned with :class:`StopRequested`, so a stop does not wait for a slow
        or hung worker.  Evaluators that compute in the calling process finish the batch.
        """

    @abstractmethod
    def set_task_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Install shared task state (normaliser) wherever evaluations run."""

    def agree_stop(self, requested: bool) -> bool:
        """Whether the run stops now, given this process's stop request.

        Collective under MPI (any rank's request stops every rank, so no rank is left
        waiting for the others); elsewhere the request itself.
        """
        return self.agree_any(requested)

    def agree_any(self, flag: bool) -> bool:
        """True if ``flag`` is true in any process of the run: collective under MPI (every
        rank calls it and gets the same answer), elsewhere ``flag`` itself."""
        return self.agree_each((flag,))[0]

    def agree_each(self, flags: Sequence[bool]) -> tuple[bool, ...]:
        """:meth:`agree_any` of each flag, in one collective call under MPI."""
        return tuple(bool(flag) for flag in flags)

    def on_root(self, action: Callable[..., T], *args: Any) -> T | None:
        """Run ``action(*args)`` in the root process only (it writes the run's files) and return
        its result there (None elsewhere).  Collective under MPI: when it raises on rank 0,
        every rank raises (rank 0 the exception itself, the others a RootFailed), so no
        rank is left waiting for rank 0 in the next collective call."""
        result: T | None = None
        failure: BaseException | None = None
        if self.is_root:
            try:
                result = action(*args)
            except Exception as err:  # noqa: BLE001  (raised again below, after agreeing)
                failure = err
        if self.agree_any(failure is not None):
            if failure is not None:
                raise failure
            raise RootFailed("MPI rank 0 failed (its message says why); every rank stopped")
        return result

    def close(self) -> None:
        """Stop workers and release resources."""

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _job_error(what: str, err: Exception) -> EvaluationError:
    """A task's exception while evaluating ``what``, as one line (the traceback kept in
    ``details``)."""
    text = " ".join(str(err).split())
    return EvaluationError(f"evaluation failed at {what}: {type(err).__name__}: {text}",
                           traceback.format_exc())


class SerialEvaluator(Evaluator):
    """Evaluates in the calling process, one job after the other (the default)."""

    def __init__(self, task: Task) -> None:
        self.task = task
        # limiting BLAS costs ~0.1 ms per call: only do it when BLAS is multi-threaded
        self._blas_context = (single_blas_thread if blas_is_multithreaded()
                              else contextlib.nullcontext)

    def evaluate(self, genomes: np.ndarray, seeds: Sequence[int], episodes: int,
                 collect: Sequence[bool] | None = None,
                 stop_check: Callable[[], bool] | None = None) -> list[EvalResult]:
        """The task's results; an exception of the task (an option it only rejects while
        stepping, a bug) becomes an :class:`EvaluationError` of one line naming the job,
        as a worker's does."""
        flags = collect if collect is not None else [False] * len(genomes)
        with self._blas_context():
            if type(self.task).evaluate_batch is not Task.evaluate_batch:
                try:  # the task's own (vectorised) batch: the row is not known
                    return self.task.evaluate_batch(genomes, seeds, episodes, flags)
                except Exception as err:
                    raise _job_error(f"evaluating a batch of {len(genomes)} jobs (job seeds "
                                     f"{int(seeds[0])}, ...)", err) from None
            results = []
            for k in range(len(genomes)):  # what Task.evaluate_batch does, row by row
                try:
                    results.append(self.task.evaluate(genomes[k], int(seeds[k]), episodes,
                                                      bool(flags[k])))
                except Exception as err:
                    raise _job_error(f"row {k} (job seed {int(seeds[k])})", err) from None
            return results

    def set_task_state(self, state: Mapping[str, np.ndarray]) -> None:
        self.task.set_state(state)

