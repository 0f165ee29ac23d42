"""Render the reference page of every ``.ini`` option (``docs/options.md``) from the schema.

The page is generated, never edited by hand: ``python bin/options_doc.py > docs/options.md``;
a test keeps the committed page equal to what the declarations produce.
"""

from __future__ import annotations

from collections.abc import Iterable

from . import registry
from .config import EXP_OPTIONS, LOOP_OPTIONS
from .options import Option
from .policy.policy import POLICY_OPTIONS

__all__ = ["render_options_reference"]


def _table(options: Iterable[Option]) -> list[str]:
    rows = ["| option | type | default | allowed | meaning |", "|---|---|---|---|---|"]
    for opt in options:
        default = "(required)" if opt.default is None else f"`{opt.default}`"
        doc = opt.doc.replace("|", "\\|")
        rows.append(f"| `{opt.name}` | {opt.type.__name__} | {default} | "
                    f"{opt.describe_allowed()} | {doc} |")
    return rows + [""]


def render_options_reference(tasks: Iterable[str] | None = None) -> str:
    """Markdown for every section: [EXP], [ALGO] (loop + each algorithm), [POLICY], [ENV].

    ``tasks`` are the task names whose [ENV] options are listed (default: all registered).
    """
    task_list = sorted(registry.task_names() if tasks is None else tasks)
    out = ["# Options of the experiment files", "",
           "Generated from the option declarations by `python bin/options_doc.py > "
           "docs/options.md`; do not edit by hand.", "",
           "Keys are case-insensitive; sections are `[EXP]`, `[ALGO]`, `[POLICY]` and `[ENV]`. "
           "An unknown section or option, a value of the wrong type or out of range is an "
           "error naming the file, section and option.", "",
           "## [EXP]", ""]
    out += _table(EXP_OPTIONS)
    out += ["## [ALGO]", "",
            "An option that only other algorithms declare is accepted, checked as they "
            "declare it, and not used (`--info` lists it under \"not used by\"; it is not "
            "part of the settings a checkpoint is bound to), so changing `algo =` alone is "
            "enough.  An algorithm refuses, in one line naming the option's algorithms, a "
            "value it cannot honour: the hill climber takes `symmetric` and `wdecay` only "
            "as 0.  OpenAI-ES always samples mirrored pairs: `symmetric` is not used.", "",
            "Options of the generation loop, valid for every algorithm:", ""]
    out += _table(LOOP_OPTIONS)
    for name in sorted(registry.strategy_names(), key=str.lower):
        cls = registry.get_strategy(name)
        out += [f"### algo = {name}", ""]
        out += _table(cls.options) if cls.options else ["(no options)", ""]
    out += ["## [POLICY]", "", "Network and rollout options of tasks that evolve a controller "
            "(every Gymnasium id, the locomotion and swarm tasks; not Rosenbrock):", ""]
    out += _table(POLICY_OPTIONS)
    out += ["## [ENV]", "", "Options each task declares:", ""]
    for name in task_list:
        spec = registry.get_task_spec(name)
        out += [f"### environment = {name}", ""]
        if spec.doc:
            out += [spec.doc, ""]
        out += _table(spec.env_options) if spec.env_options else ["(no options)", ""]
    out += ["### any other Gymnasium id", "",
            "See the policy module's documentation for how `[ENV]` values reach the "
            "environment's constructor.", ""]
    return "\n".join(out)
