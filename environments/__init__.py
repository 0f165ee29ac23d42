"""The tasks of evorobotpy3 and their ready ``.ini`` experiments.

Importing this package registers every task with :mod:`evorobotpy3.registry` (and the
Gymnasium ids under the ``evorobotpy3/`` namespace).  A task whose optional dependency is
missing is skipped; :data:`UNAVAILABLE` records why, so the command line can say so.
"""

from __future__ import annotations

import importlib
from pathlib import Path

__all__ = ["READY_DIR", "UNAVAILABLE"]

#: Folder that holds the ready experiment files (``python bin/es.py -f NAME.ini``).
READY_DIR = Path(__file__).resolve().parent

#: module name -> reason, for task modules that could not be loaded.
UNAVAILABLE: dict[str, str] = {}

_MODULES = ("rosenbrock", "locomotion", "swarm")


def _register_all() -> None:
    try:
        from evorobotpy3 import policy
    except ImportError as err:  # pragma: no cover - policy is part of the framework
        UNAVAILABLE["policy"] = str(err)
    else:
        policy.register()
    for name in _MODULES:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ImportError as err:
            UNAVAILABLE[name] = str(err)
            continue
        module.register()


_register_all()
