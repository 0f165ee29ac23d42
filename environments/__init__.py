"""The tasks of evorobotpy3 and their ready ``.ini`` experiments.

Importing this package registers every task with :mod:`evorobotpy3.registry`, by entry
points (the test functions ``rosenbrock`` and ``rastrigin`` are imported when first looked
up), and registers the Gymnasium ids under the ``evorobotpy3/`` namespace (PyBullet
locomotion, the swarms), as Gymnasium's own ``gym.make("environments:evorobotpy3/…")``
expects of the module it imports.  A module whose optional dependency is missing
(PyBullet, xdisc, Gymnasium) is skipped; the registry names it, in one line, when a name it
would provide is asked for.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import warnings
from pathlib import Path

from evorobotpy3 import registry as _registry

__all__ = ["BUILTIN_TASKS", "READY_DIR", "register_locomotion"]

#: Folder that holds the ready experiment files (``python bin/es.py -f NAME.ini``).
READY_DIR = Path(__file__).resolve().parent

#: Each task of this package → the entry point that registers it.
_TASKS = {"rosenbrock": f"{__name__}.functions:register",
          "rastrigin": f"{__name__}.functions:register",
          "aggregation": f"{__name__}.swarm:register",
          "foraging": f"{__name__}.swarm:register"}

#: Entry points that register Gymnasium ids (the swarm tasks are Gymnasium ids too).
_GYMNASIUM_IDS = (f"{__name__}:register_locomotion", f"{__name__}.swarm:register")


@contextlib.contextmanager
def _quiet_native_stderr():
    """Silence C-level writes to stderr (pybullet prints its build time on import)."""
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to redirect
        yield
        return
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def register_locomotion() -> None:
    """Register the PyBullet HalfCheetah and Hopper ids with Gymnasium (pybullet's start-up
    line silenced).  Their versions name different tasks (-v0 the standard PyBullet reward,
    -v5 the paper's), so Gymnasium's "is out of date, consider upgrading to v5" warning,
    which ``gym.make`` of a -v0 id would print in any program, is turned off for them."""
    with _quiet_native_stderr():
        importlib.import_module("pybullet")
    importlib.import_module(f"{__name__}.locomotion").register()
    warnings.filterwarnings("ignore", category=DeprecationWarning,
                            message=r".*The environment evorobotpy3/\w+-v0 is out of date")


for _name, _entry in _TASKS.items():
    _registry.register_task(_entry, _name)
_registry.load_entry_points(_GYMNASIUM_IDS, required=False)

#: Names of the tasks this package registers (the options reference lists these).
BUILTIN_TASKS: tuple[str, ...] = tuple(_TASKS)
