"""The tasks of evorobotpy3 and their ready ``.ini`` experiments.

Importing this package registers every task with :mod:`evorobotpy3.registry` (and the
Gymnasium ids under the ``evorobotpy3/`` namespace).  A task whose optional dependency is
missing is skipped; :data:`UNAVAILABLE` records why, so the command line can say so.
"""

from __future__ import annotations

import contextlib
import importlib
import os
from pathlib import Path

from evorobotpy3 import registry as _registry

__all__ = ["BUILTIN_TASKS", "READY_DIR", "UNAVAILABLE"]

#: Folder that holds the ready experiment files (``python bin/es.py -f NAME.ini``).
READY_DIR = Path(__file__).resolve().parent

#: module name -> reason, for task modules that could not be loaded.
UNAVAILABLE: dict[str, str] = {}

_MODULES = ("rosenbrock", "locomotion", "swarm")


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


def _preload_pybullet() -> None:
    with _quiet_native_stderr():
        try:
            importlib.import_module("pybullet")
        except ImportError as err:
            UNAVAILABLE["pybullet"] = str(err)


def _register_all() -> None:
    _preload_pybullet()
    for name in _MODULES:
        try:  # register() may import a compiled module (xdisc) that cannot load here
            importlib.import_module(f"{__name__}.{name}").register()
        except ImportError as err:
            UNAVAILABLE[name] = str(err)


_register_all()

#: Names of the tasks this package registered (the options reference lists these).
BUILTIN_TASKS: tuple[str, ...] = tuple(_registry.task_names())
