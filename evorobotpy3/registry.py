"""Name → implementation tables for strategies and tasks.

The framework never imports ``environments``: that package registers its tasks here when
it is imported (the command-line tools import it), and a *resolver* may map any other
name to a task (the policy module resolves every Gymnasium id).  Strategies register
themselves when :mod:`evorobotpy3.algorithms` is imported.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from .options import ConfigError, Option, suggest
from .strategy import Strategy
from .task import Task

__all__ = ["TaskSpec", "get_strategy", "get_task_spec", "register_resolver", "register_strategy",
           "register_task", "strategy_names", "task_names"]

TaskFactory = Callable[[str, Mapping[str, Any], Mapping[str, Any]], Task]


@dataclass(frozen=True)
class TaskSpec:
    """How to build a task: ``factory(name, env_opts, policy_opts)`` and its option schemas.

    ``free_env_options`` lets ``[ENV]`` hold any key (values passed as stripped strings),
    for wrappers of foreign environments whose constructor arguments are not declared.
    """

    name: str
    factory: TaskFactory
    env_options: tuple[Option, ...] = ()
    policy_options: tuple[Option, ...] = ()
    doc: str = ""
    free_env_options: bool = False


_STRATEGIES: dict[str, type[Strategy]] = {}
_TASKS: dict[str, TaskSpec] = {}
_RESOLVERS: list[Callable[[str], TaskSpec | None]] = []


def register_strategy(cls: type[Strategy]) -> type[Strategy]:
    """Class decorator: make ``cls`` available as ``algo = cls.name``."""
    _STRATEGIES[cls.name] = cls
    return cls


def strategy_names() -> list[str]:
    """Registered algorithm names."""
    return list(_STRATEGIES)


def get_strategy(name: str) -> type[Strategy]:
    """The strategy class for ``algo = name``; raises ConfigError for unknown names."""
    from . import algorithms  # noqa: F401  (registers the built-in strategies)

    if name in _STRATEGIES:
        return _STRATEGIES[name]
    lowered = {k.lower(): k for k in _STRATEGIES}
    if name.lower() in lowered:
        return _STRATEGIES[lowered[name.lower()]]
    raise ConfigError(f"unknown algorithm '{name}'{suggest(name, _STRATEGIES)}; allowed: "
                      + ", ".join(_STRATEGIES), section="EXP", option="algo")


def register_task(spec: TaskSpec) -> TaskSpec:
    """Make a task available as ``environment = spec.name``."""
    _TASKS[spec.name] = spec
    return spec


def register_resolver(resolver: Callable[[str], TaskSpec | None]) -> None:
    """Add a function that maps other names (e.g. any Gymnasium id) to a TaskSpec."""
    if resolver not in _RESOLVERS:
        _RESOLVERS.append(resolver)


def task_names() -> list[str]:
    """Names registered explicitly (resolvers may accept more)."""
    return list(_TASKS)


def get_task_spec(name: str) -> TaskSpec:
    """The TaskSpec for ``environment = name``; raises ConfigError if nothing knows it."""
    if name in _TASKS:
        return _TASKS[name]
    for resolver in _RESOLVERS:
        spec = resolver(name)
        if spec is not None:
            return spec
    raise ConfigError(f"unknown environment '{name}'{suggest(name, _TASKS)}; known: "
                      + ", ".join(_TASKS) + " or any registered Gymnasium id",
                      section="EXP", option="environment")
