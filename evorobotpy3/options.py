"""Typed, validated options: the building block of the ``.ini`` schema.

Every option of every section is declared once, as an :class:`Option`, next to the code
that uses it (a strategy declares its ``[ALGO]`` options, a task its ``[ENV]`` options,
the policy its ``[POLICY]`` options).  :mod:`evorobotpy3.config` collects the
declarations, parses the file and reports any problem as a :class:`ConfigError`.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["NO_LEGACY", "SHOWN_LENGTH", "ConfigError", "Option", "runs_of", "settings_change",
           "shown", "suggest"]


class ConfigError(ValueError):
    """A problem with an experiment file, located by file, section and option.

    ``str(error)`` is the single line the command-line tools print.
    """

    def __init__(self, message: str, file: str | None = None, section: str | None = None,
                 option: str | None = None) -> None:
        self.message = message
        self.file = file
        self.section = section
        self.option = option
        super().__init__(self.__str__())

    def located(self, file: str | None = None, section: str | None = None,
                option: str | None = None) -> ConfigError:
        """Return a copy with missing location parts filled in."""
        return ConfigError(self.message, self.file or file, self.section or section,
                           self.option or option)

    def __str__(self) -> str:
        where = []
        if self.file:
            where.append(self.file)
        if self.section:
            where.append(f"[{self.section}]")
        if self.option:
            where.append(self.option)
        prefix = " ".join(where)
        return f"{prefix}: {self.message}" if prefix else self.message


def suggest(name: str, candidates: Iterable[str]) -> str:
    """Return ' (did you mean X?)' for the closest candidate, or '' (also for a name far
    longer than any name, which is no typo and would take long to compare)."""
    if len(name) > 4 * SHOWN_LENGTH:
        return ""
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


_TYPE_NAMES = {int: "an integer", float: "a number", str: "a string"}


class _NoLegacy:
    """The ``legacy`` of an option that existed from the first release."""

    def __repr__(self) -> str:
        return "NO_LEGACY"


NO_LEGACY = _NoLegacy()


@dataclass(frozen=True)
class Option:
    """One option of a section: name, type, default, allowed values and a one-line doc.

    ``low``/``high`` bound numbers (inclusive unless ``low_open``/``high_open``),
    ``choices`` lists the allowed values, ``check`` is an extra predicate returning an
    error message or ``None``, and ``allowed`` overrides the human description of what is
    allowed (used in error messages and in ``docs/options.md``).
    """

    name: str
    type: type
    default: Any
    doc: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: Sequence[Any] | None = None
    check: Callable[[Any], str | None] | None = None
    allowed: str | None = None
    legacy: Any = NO_LEGACY

    def describe_allowed(self) -> str:
        """Human description of the allowed values."""
        if self.allowed:
            return self.allowed
        if self.choices is not None:
            return "one of " + ", ".join(str(c) for c in self.choices)
        if self.type is str:
            return "any text"
        parts = [_TYPE_NAMES[self.type]]
        if self.low is not None and self.high is not None:
            lo = "(" if self.low_open else "["
            hi = ")" if self.high_open else "]"
            parts.append(f"in {lo}{_fmt(self.low)}, {_fmt(self.high)}{hi}")
        elif self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {_fmt(self.low)}")
        elif self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {_fmt(self.high)}")
        return " ".join(parts)

    def parse(self, text: str) -> Any:
        """Convert the text of an .ini value and validate it; raise ConfigError."""
        raw = text.strip()
        if self.type is int:
            try:
                value: Any = int(raw)
            except ValueError:
                try:
                    as_float = float(raw)
                except ValueError:
                    as_float = None
                if as_float is not None and as_float.is_integer():
                    value = int(as_float)
                else:
                    raise ConfigError(f"expected {self.describe_allowed()}, got "
                                      f"{shown(raw)}", option=self.name) from None
        elif self.type is float:
            try:
                value = float(raw)
            except ValueError:
                raise ConfigError(f"expected {self.describe_allowed()}, got {shown(raw)}",
                                  option=self.name) from None
            if value != value or value in (float("inf"), float("-inf")):
                raise ConfigError(f"expected a finite number, got {shown(raw)}",
                                  option=self.name)
        else:
            value = raw
        self.validate(value)
        return value

    def validate(self, value: Any) -> None:
        """Check a typed value against the declared range/choices; raise ConfigError."""
        bad = False
        if self.choices is not None and value not in self.choices:
            bad = True
        if self.type in (int, float):
            lo, hi = self.low, self.high
            if lo is not None and (value < lo or (self.low_open and value == lo)):
                bad = True
            if hi is not None and (value > hi or (self.high_open and value == hi)):
                bad = True
        if bad:
            raise ConfigError(f"expected {self.describe_allowed()}, got "
                              f"{shown(value) if isinstance(value, str) else repr(value)}",
                              option=self.name)
        if self.check is not None:
            message = self.check(value)
            if message:
                raise ConfigError(message, option=self.name)


#: The longest value an error message repeats whole.
SHOWN_LENGTH = 60


def shown(value: str) -> str:
    """``value`` quoted for an error message; a long one cut, with its length, so a
    50 MB line is not echoed back."""
    if len(value) <= SHOWN_LENGTH:
        return f"'{value}'"
    return f"'{value[:SHOWN_LENGTH - 20]}...' ({len(value)} characters)"


#: The settings key of :attr:`evorobotpy3.task.TaskSpec.revision`.
TASK_REVISION = "[EXP] task revision"
#: The settings key of :meth:`evorobotpy3.strategies.strategy.Strategy.revision`.
ALGO_REVISION = "[ALGO] revision"


def settings_change(saved: Any, now: Mapping[str, Any]) -> str:
    """What differs between the settings ``saved`` (of a checkpoint, a run summary: a
    mapping of ``"[SECTION] name"`` to value) and ``now``: ``changed: [ENV] d 4 -> 5; ...``
    (three named, the others counted)."""
    if not isinstance(saved, Mapping):
        return "settings changed"
    changes = [f"{k} {saved[k]!r} -> {now[k]!r}" for k in sorted(set(saved) & set(now))
               if saved[k] != now[k]]
    changes += [f"{k} {saved[k]!r} -> absent" for k in sorted(set(saved) - set(now))]
    changes += [f"{k} absent -> {now[k]!r}" for k in sorted(set(now) - set(saved))]
    if not changes:
        return "settings changed"
    more = f", and {len(changes) - 3} more" if len(changes) > 3 else ""
    if saved.get(TASK_REVISION) != now.get(TASK_REVISION):
        more += (": the task's numbers changed since that run was made (see the task's "
                 "documentation); its own code version reproduces it")
    elif saved.get(ALGO_REVISION) != now.get(ALGO_REVISION):
        more += (": the algorithm's numbers for these options changed since that run was "
                 "made (docs/algorithms.md); its own code version reproduces it")
    return "changed: " + "; ".join(changes[:3]) + more


def runs_of(seeds: Sequence[int]) -> str:
    """``the run of seed 1`` / ``the runs of seeds 1, 2, 5, ...`` (at most five named)."""
    if len(seeds) == 1:
        return f"the run of seed {seeds[0]}"
    listed = ", ".join(map(str, seeds[:5])) + (", ..." if len(seeds) > 5 else "")
    return f"the runs of seeds {listed}"


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(x)
