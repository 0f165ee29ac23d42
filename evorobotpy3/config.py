"""The ``.ini`` schema: read an experiment file, validate every value, resolve defaults.

Sections:

* ``[EXP]``    – ``environment`` (required) and ``algo`` (declared here);
* ``[ALGO]``   – the generation loop's options (:data:`LOOP_OPTIONS`: ``maxmsteps``,
  ``statinterval``, ``saveeach``, and IPOP's ``restarts``, ``popfactor``, ``tolfun``,
  ``tolx``) plus the chosen strategy's own options; an option that
  only other registered algorithms declare is accepted, validated as they declare it, and
  not used (:attr:`Experiment.unused_opts`), so flipping ``algo =`` in a file is enough;
  a strategy may refuse values it cannot honour (:class:`~evorobotpy3.strategies.strategy.
  ForeignOption`, e.g. ``symmetric = 1`` for the hill climber);
* ``[POLICY]`` – the network/rollout options the chosen task accepts;
* ``[ENV]``    – the options the chosen task declares.

Each option is declared once (an :class:`~evorobotpy3.options.Option` next to the code that
uses it).  Any problem – missing file, unknown section or option (with a "did you mean"
suggestion), wrong type, value out of range, missing ``environment`` – raises a
:class:`~evorobotpy3.options.ConfigError` naming the file, section and option.
"""

from __future__ import annotations

import configparser
import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .options import ALGO_REVISION, NO_LEGACY, TASK_REVISION, ConfigError, Option, suggest
from .registry import get_strategy, get_task_spec, strategy_names
from .safefiles import refuse_special
from .strategies.strategy import Strategy
from .task import Task, TaskSpec

__all__ = ["EXP_OPTIONS", "LOOP_OPTIONS", "RUN_EXP_OPTIONS", "RUN_LENGTH_OPTIONS",
           "SAVE_COST_SHARE", "SAVE_EVERY_GENERATIONS", "SECTIONS", "TIMEOUT_FACTOR",
           "TIMEOUT_FLOOR", "Experiment", "find_experiment_file", "load_experiment",
           "sort_algo_values"]

SECTIONS = ("EXP", "ALGO", "POLICY", "ENV")

#: [ALGO] options that change how long a run lasts or how often it is saved, not its numbers.
RUN_LENGTH_OPTIONS = frozenset({"maxmsteps", "saveeach"})

def _timeout_check(value: float) -> str | None:
    if value in (-1.0, 0.0) or value > 0.0:
        return None
    return f"must be 0 (auto), -1 (never) or a number of seconds > 0, got {value}"


#: Automatic job timeout: this many times the slowest job of the run so far ...
TIMEOUT_FACTOR = 10.0
#: ... and never less than this many seconds (the first jobs, and jitter on a busy machine).
TIMEOUT_FLOOR = 60.0

#: [EXP] options that decide neither the numbers nor the length of a run (not in the
#: settings fingerprint): how the run is carried out.
RUN_EXP_OPTIONS: tuple[Option, ...] = (
    Option("worker_timeout", float, 0.0, "seconds a -w N worker may spend on one job before "
           "it counts as hung: it is then killed and replaced, and its jobs are evaluated "
           "again with the same seeds (the numbers do not change); 0 = "
           f"{TIMEOUT_FACTOR:g} times the slowest job of the run so far, at least "
           f"{TIMEOUT_FLOOR:g} s; -1 = wait for ever",
           check=_timeout_check, allowed="0 (auto), -1 (never) or a number > 0"),
    Option("heldout", int, 100, "held-out episodes: once a run has finished, its final "
           "best genome (bestgS) is evaluated on this many fresh episodes, whose seeds no "
           "episode of the run used (selection or post-evaluation), and the result is kept "
           "in heldoutS<seed>.json; compare.py reports this held-out F first (0 = no "
           "held-out evaluation; a deterministic task needs one episode and uses one)",
           low=0, high=100000),
)

EXP_OPTIONS: tuple[Option, ...] = (
    Option("environment", str, None, "task to solve: rosenbrock, aggregation, foraging, or any "
           "Gymnasium id such as HalfCheetahBulletEnv-v5 or CartPole-v1",
           allowed="a registered task name or Gymnasium id"),
    Option("algo", str, "OpenAI-ES", "optimiser: CMA-ES, sNES, xNES, OpenAI-ES, hillclimber",
           allowed="a registered algorithm name"),
    *RUN_EXP_OPTIONS,
)


#: A save happens as soon as its cost (the previous save's duration) is this share of the
#: time since the last save, or less: crash losses stay near one generation on costly tasks
#: while cheap tasks (Rosenbrock) are not slowed by constant writes.
SAVE_COST_SHARE = 0.01

#: A save happens at least every this many generations (and at least every ``saveeach``
#: minutes), whatever a save costs: the loss bound holds on a loaded machine, where slow
#: writes would otherwise hold the cost rule back for ``saveeach`` minutes.  1000 costs the
#: cheapest generations (Rosenbrock, ~0.5 ms, a ~7 ms save) about 1.5 %.
SAVE_EVERY_GENERATIONS = 1000


def _budget_check(value: float) -> str | None:
    if round(value * 1e6) >= 1:
        return None
    return (f"{value!r} million steps rounds to a budget of 0 steps; give at least 1e-06 "
            "(one step)")

#: [ALGO] options of the generation loop, valid with every algorithm.
LOOP_OPTIONS: tuple[Option, ...] = (
    Option("maxmsteps", float, 1.0, "budget in millions of environment steps (every episode, "
           "post-evaluation included; one Rosenbrock evaluation is one step)",
           low=0.0, low_open=True, check=_budget_check),
    Option("statinterval", int, 1, "record a row of statS every N generations (the last "
           "generation is always recorded); > 1 keeps long cheap runs' files small", low=1),
    Option("saveeach", float, 5.0, "longest wall-clock time, in minutes, between two saves of "
           "the run files and the checkpoint (0 = after every generation); they are also saved "
           f"at least every {SAVE_EVERY_GENERATIONS} generations, after the first generation, "
           "at the end, and after any generation when a save costs under "
           f"{100 * SAVE_COST_SHARE:g} % of the time since the last one (so long generations "
           "are all saved)",
           low=0.0),
    Option("restarts", int, 0, "IPOP (Auger and Hansen, 2005): when the search has "
           "converged (tolfun, tolx, or a covariance condition above 1e14), start again from "
           "a new initial genome with popfactor times the population, at most this many "
           "times, within the same budget; CMA-ES, sNES and xNES; 0 = never (the paper)",
           low=0, legacy=0),
    Option("popfactor", float, 2.0, "with restarts: each restart multiplies the directions "
           "per generation (samplesize) by this", low=1.0, low_open=True, legacy=2.0),
    Option("tolfun", float, 1e-12, "with restarts: converged when the best fitness of each of "
           "the last 10 + ceil(30 d / samplesize) generations and every fitness of the latest "
           "lie within this range", low=0.0, legacy=1e-12),
    Option("tolx", float, 1e-12, "with restarts: converged when the largest standard "
           "deviation of a coordinate has shrunk below this share of its value at the start",
           low=0.0, legacy=1e-12),
)
_LOOP_NAMES = frozenset(o.name for o in LOOP_OPTIONS)


@dataclass
class Experiment:
    """A fully resolved experiment: every option value and where it came from."""

    path: str
    environment: str
    algo: str
    strategy_cls: type[Strategy]
    task_spec: TaskSpec
    algo_opts: dict[str, Any]
    policy_opts: dict[str, Any]
    env_opts: dict[str, Any]
    sources: dict[tuple[str, str], str] = field(default_factory=dict)
    #: [ALGO] values given for options of other algorithms, which this one does not use
    unused_opts: dict[str, Any] = field(default_factory=dict)
    #: the [EXP] values of :data:`RUN_EXP_OPTIONS` (defaults filled in); not in settings()
    exp_opts: dict[str, Any] = field(
        default_factory=lambda: {o.name: o.default for o in RUN_EXP_OPTIONS})

    def build_task(self) -> Task:
        """Construct the task; a ConfigError from the task is located in this file."""
        try:
            return self.task_spec.factory(self.environment, dict(self.env_opts),
                                          dict(self.policy_opts))
        except ConfigError as err:
            raise err.located(file=self.path) from None

    @property
    def strategy_opts(self) -> dict[str, Any]:
        """The [ALGO] values of the strategy itself (the loop's options left out)."""
        return {k: v for k, v in self.algo_opts.items() if k not in _LOOP_NAMES}

    def build_strategy(self, x0: Any, overrides: dict[str, Any] | None = None) -> Strategy:
        """Construct the strategy around the initial genome ``x0`` (``overrides``: options
        that replace the file's, e.g. a restart's samplesize)."""
        try:
            return self.strategy_cls(x0, {**self.strategy_opts, **(overrides or {})})
        except ConfigError as err:
            raise err.located(file=self.path, section="ALGO") from None

    def resolved_strategy_options(self, nparams: int) -> dict[str, Any]:
        """The strategy's options with the values it uses for ``nparams`` parameters
        (automatic settings replaced by the numbers computed; see
        :meth:`Strategy.resolved_options`)."""
        try:
            return self.strategy_cls.resolved_options(nparams, self.strategy_opts)
        except ConfigError as err:
            raise err.located(file=self.path, section="ALGO") from None

    def unused_reason(self, name: str) -> str:
        """Why the [ALGO] option ``name`` of :attr:`unused_opts` is not used."""
        rule = self.strategy_cls.foreign_options.get(name)
        owners = ", ".join(_owners(self.strategy_cls).get(name, ()))
        reason = f"an option of {owners}" if owners else "an option of another algorithm"
        return f"{reason}; {rule.note}" if rule is not None else reason

    def settings(self) -> dict[str, Any]:
        """Every resolved value that decides the numbers of a run, as ``"[SECTION] name"``
        → value.  Options that only decide how long a run goes or how often it is saved
        (:data:`RUN_LENGTH_OPTIONS`) are left out: changing them keeps a checkpoint
        resumable (``--resume`` with a larger ``maxmsteps`` extends a finished run).  So are
        the options of other algorithms (:attr:`unused_opts`): they change no number, so
        adding or removing such a line keeps a checkpoint resumable too.  An option added
        after the first release is left out while it holds its :attr:`Option.legacy` value
        (the behaviour of the code before it), so older runs keep their fingerprint.  A
        task whose numbers changed since its first release adds its
        :attr:`~evorobotpy3.task.TaskSpec.revision`, an algorithm its
        :meth:`~evorobotpy3.strategies.strategy.Strategy.revision` for these options."""
        out: dict[str, Any] = {"[EXP] environment": self.environment, "[EXP] algo": self.algo}
        if self.task_spec.revision:  # the task's numbers changed after its first release
            out[TASK_REVISION] = self.task_spec.revision
        algo_revision = self.strategy_cls.revision(self.algo_opts)
        if algo_revision:  # so did the algorithm's, for these options
            out[ALGO_REVISION] = algo_revision
        legacy = self._legacy_values()
        for section, values in (("ALGO", self.algo_opts), ("POLICY", self.policy_opts),
                                ("ENV", self.env_opts)):
            for name, value in _jsonable(values).items():
                if section == "ALGO" and name in RUN_LENGTH_OPTIONS:
                    continue
                if (section, name) in legacy and legacy[(section, name)] == value:
                    continue  # an option added later, at the value older code behaved as
                out[f"[{section}] {name}"] = value
        return out

    def _legacy_values(self) -> dict[tuple[str, str], Any]:
        """(section, name) → legacy value of every declared option that has one
        (:attr:`Option.legacy`)."""
        declared = [("ALGO", o) for o in _algo_schema(self.strategy_cls).values()]
        declared += [("POLICY", o) for o in self.task_spec.policy_options]
        declared += [("ENV", o) for o in self.task_spec.env_options]
        return {(section, o.name): o.legacy for section, o in declared
                if o.legacy is not NO_LEGACY}

    def fingerprint(self) -> str:
        """A hash of :meth:`settings`; a checkpoint only resumes the same experiment."""
        payload = json.dumps(self.settings(), sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    def with_algo(self, algo_overrides: dict[str, Any], algo: str | None = None) -> Experiment:
        """A copy for ``algo`` (default: this one) with the [ALGO] values ``algo_overrides``
        on top (the variant grid, ``--variants``); the values are sorted as a file's are
        (:func:`sort_algo_values`).  Which given values carry over: all of them for this
        experiment's own algorithm, only the loop's (:data:`LOOP_OPTIONS`: budget, stat
        and save intervals) for another, whose options take its defaults."""
        strategy_cls = get_strategy(algo) if algo else self.strategy_cls
        given = {name: value for name, value in {**self.unused_opts, **self.algo_opts}.items()
                 if self.sources.get(("ALGO", name), "default") != "default"
                 and (strategy_cls is self.strategy_cls or name in _LOOP_NAMES)}
        origins = {name: self.sources[("ALGO", name)] for name in given}
        schema = _algo_schema(strategy_cls)
        for name, value in algo_overrides.items():
            if name not in schema:
                raise ConfigError(f"unknown option{suggest(name, schema)}", self.path, "ALGO",
                                  name)
            given[name], origins[name] = value, "variant"
        sources = {k: v for k, v in self.sources.items() if k[0] != "ALGO"}
        opts, unused = sort_algo_values(strategy_cls, given, self.path, sources, origins)
        return Experiment(self.path, self.environment, strategy_cls.name, strategy_cls,
                          self.task_spec, opts, dict(self.policy_opts), dict(self.env_opts),
                          sources, unused, dict(self.exp_opts))


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (v if isinstance(v, int | float | str | bool) or v is None else str(v))
            for k, v in d.items()}


def find_experiment_file(name: str, search_dirs: Sequence[Path] = ()) -> Path:
    """Return ``name`` if it is a file, else the ready experiment of that name."""
    candidate = Path(name)
    if candidate.is_file():
        return candidate
    try:  # a folder or a FIFO: said so, never opened (a FIFO would wait for a writer)
        refuse_special(candidate, "an experiment file")
    except ValueError as err:
        raise ConfigError(str(err)) from None
    tried = [str(candidate)]
    for folder in search_dirs:
        for fname in (name, f"{name}.ini"):
            path = Path(folder) / fname
            if path.is_file():
                return path
            tried.append(str(path))
    ready = sorted(p.name for d in search_dirs for p in Path(d).glob("*.ini"))
    hint = suggest(candidate.name, ready)
    raise ConfigError(f"no such experiment file{hint}; ready experiments: "
                      + (", ".join(ready) or "none"), file=name)


def _algo_schema(strategy_cls: type[Strategy]) -> dict[str, Option]:
    schema = {o.name: o for o in LOOP_OPTIONS}
    for opt in strategy_cls.options:
        schema[opt.name] = opt
    return schema


def _owners(strategy_cls: type[Strategy], declarations: bool = False) -> dict[str, list[Any]]:
    """The [ALGO] options that other registered algorithms declare and ``strategy_cls``
    does not: name → the algorithms' names (or, with ``declarations``, (name, Option)
    pairs), in registry order."""
    own = set(_algo_schema(strategy_cls))
    out: dict[str, list[Any]] = {}
    for algo in strategy_names():
        other = get_strategy(algo)
        if other is strategy_cls:
            continue
        for opt in other.options:
            if opt.name not in own:
                out.setdefault(opt.name, []).append((other.name, opt) if declarations
                                                    else other.name)
    return out


def _typed(opt: Option, value: Any) -> Any:
    """``value`` (the text of an .ini line, or a typed value) parsed and validated."""
    if isinstance(value, str):
        return opt.parse(value)
    opt.validate(value)
    return value


def _foreign_value(strategy_cls: type[Strategy], name: str, value: Any,
                   owners: list[tuple[str, Option]], path: str) -> Any:
    """An [ALGO] value of an option of other algorithms: valid as one of them declares it,
    and one that ``strategy_cls`` can run with (its :attr:`Strategy.foreign_options`)."""
    algos = ", ".join(algo for algo, _ in owners)
    first_error: ConfigError | None = None
    for _algo, opt in owners:
        try:
            parsed = _typed(opt, value)
            break
        except ConfigError as err:
            first_error = first_error or err
    else:
        assert first_error is not None
        raise ConfigError(f"{first_error.message} (an option of {algos}; "
                          f"{strategy_cls.name} does not use it)", path, "ALGO", name)
    rule = strategy_cls.foreign_options.get(name)
    if rule is not None and rule.accepts is not None and parsed not in rule.accepts:
        fix = " or ".join(f"{name} = {v}" for v in rule.accepts)
        raise ConfigError(f"{name} = {parsed} is an option of {algos}; {rule.note}: set {fix} "
                          f"or remove the line, or choose one of {algos}", path, "ALGO", name)
    return parsed


def sort_algo_values(strategy_cls: type[Strategy], given: Mapping[str, Any], path: str,
                     sources: dict[tuple[str, str], str],
                     origins: Mapping[str, str] | None = None
                     ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Sort the [ALGO] values ``given`` (name → the text of an .ini line, or a typed value)
    for ``strategy_cls``: returns its options (the loop's and its own, each at its given
    value, parsed and validated, or at its default) and the unused ones (options that only
    other registered algorithms declare, validated as they declare them and as
    ``strategy_cls`` accepts them: :attr:`Strategy.foreign_options`).  Any other name is
    a ConfigError with a suggestion.  ``sources`` receives where each value came from
    (``origins`` of the given ones, default ``"file"``; ``"default"`` for the others).

    Loading a file and the variant grid (:meth:`Experiment.with_algo`) both sort here."""
    schema = _algo_schema(strategy_cls)
    foreign = _owners(strategy_cls, declarations=True)
    opts = {name: opt.default for name, opt in schema.items()}
    unused: dict[str, Any] = {}
    sources.update({("ALGO", name): "default" for name in schema})
    refused: list[ConfigError] = []  # options of other algorithms that cannot apply: all at once
    for name, value in given.items():
        if name in schema:
            try:
                opts[name] = _typed(schema[name], value)
            except ConfigError as err:
                raise err.located(path, "ALGO", name) from None
        elif name in foreign:
            try:
                unused[name] = _foreign_value(strategy_cls, name, value, foreign[name], path)
            except ConfigError as err:
                refused.append(err)
                continue
        else:
            hint = suggest(name, schema) or suggest(name, foreign)
            raise ConfigError(f"unknown option{hint}; algorithm {strategy_cls.name} accepts: "
                              + ", ".join(schema), path, "ALGO", name)
        sources[("ALGO", name)] = (origins or {}).get(name, "file")
    if len(refused) == 1:
        raise refused[0]
    if refused:
        raise ConfigError(f"{len(refused)} options cannot apply to {strategy_cls.name}: "
                          + "; ".join(f"{err.option}: {err.message}" for err in refused),
                          path, "ALGO", ", ".join(str(err.option) for err in refused))
    if opts["restarts"] and not strategy_cls.restartable():
        raise ConfigError(not_restartable(strategy_cls.name), path, "ALGO", "restarts")
    return opts, unused


def not_restartable(algo: str) -> str:
    """Why ``restarts > 0`` is refused for ``algo`` (see :meth:`Strategy.restartable`)."""
    return (f"{algo} cannot be restarted (it has no population size or no measure of its "
            "spread); restarts work with CMA-ES, sNES and xNES; allowed for this "
            "algorithm: 0")


def _read(path: Path) -> configparser.ConfigParser:
    parser = configparser.ConfigParser(interpolation=None, inline_comment_prefixes=("#", ";"),
                                       strict=True, empty_lines_in_values=False)
    parser.optionxform = str  # keep the case: eta_B, and Gymnasium keyword arguments
    try:
        with open(path, encoding="utf-8-sig") as handle:  # a BOM (Windows editors) is no text
            parser.read_file(handle)
    except configparser.MissingSectionHeaderError as err:
        raise ConfigError(f"line {err.lineno}: text before the first [SECTION] header; "
                          f"sections are {', '.join(SECTIONS)}", file=str(path)) from None
    except configparser.DuplicateSectionError as err:
        raise ConfigError(f"line {err.lineno}: section appears twice", str(path),
                          err.section) from None
    except configparser.DuplicateOptionError as err:
        raise ConfigError(f"line {err.lineno}: option given twice", str(path), err.section,
                          err.option) from None
    except configparser.ParsingError as err:
        lineno = err.errors[0][0] if err.errors else "?"
        raise ConfigError(f"line {lineno}: not 'name = value'", file=str(path)) from None
    except UnicodeDecodeError:
        raise ConfigError("not a UTF-8 text file", file=str(path)) from None
    except OSError as err:
        raise ConfigError(f"cannot read ({err.strerror})", file=str(path)) from None
    return parser


def _section_texts(parser: configparser.ConfigParser, path: str, section: str,
                   names: Iterable[str]) -> dict[str, str]:
    """name → text of every line of ``section``; a name that matches one of ``names``
    whatever its case takes that spelling, and a name given twice is an error."""
    texts: dict[str, str] = {}
    if not parser.has_section(section):
        return texts
    by_lower = {n.lower(): n for n in names}
    for raw_name, text in parser.items(section):
        name = by_lower.get(raw_name.lower(), raw_name)
        if name in texts:
            raise ConfigError("option given twice (names ignore case)", path, section, name)
        texts[name] = text
    return texts


def _parse_section(parser: configparser.ConfigParser, path: str, section: str,
                   schema: dict[str, Option], sources: dict[tuple[str, str], str],
                   context: str) -> dict[str, Any]:
    """The section's values (defaults filled in); an option it does not declare is an
    error naming what ``context`` accepts."""
    values = {name: opt.default for name, opt in schema.items()}
    for name in schema:
        sources[(section, name)] = "default"
    for name, text in _section_texts(parser, path, section, schema).items():
        if name not in schema:
            if not schema:
                raise ConfigError(f"unknown option: {context} takes no [{section}] options",
                                  path, section, name)
            raise ConfigError(f"unknown option{suggest(name, schema)}; {context} accepts: "
                              + ", ".join(schema), path, section, name)
        try:
            values[name] = schema[name].parse(text)
        except ConfigError as err:
            raise err.located(path, section, name) from None
        sources[(section, name)] = "file"
    return values


def load_experiment(name: str, search_dirs: Iterable[Path] = ()) -> Experiment:
    """Read and validate an experiment file (a path, or a ready experiment's name)."""
    path = find_experiment_file(name, list(search_dirs))
    spath = str(path)
    parser = _read(path)
    for section in parser.sections():
        if section not in SECTIONS:
            raise ConfigError(f"unknown section [{section}]{suggest(section, SECTIONS)}; "
                              f"allowed: {', '.join(SECTIONS)}", file=spath)
    sources: dict[tuple[str, str], str] = {}
    exp = _parse_section(parser, spath, "EXP", {o.name: o for o in EXP_OPTIONS}, sources,
                         "the experiment")
    if not exp["environment"]:
        raise ConfigError("missing: every experiment must name its environment", spath, "EXP",
                          "environment")
    try:
        strategy_cls = get_strategy(exp["algo"])
    except ConfigError as err:
        raise err.located(file=spath) from None
    try:
        spec = get_task_spec(exp["environment"])
    except ConfigError as err:
        raise err.located(file=spath) from None
    known = [*_algo_schema(strategy_cls), *_owners(strategy_cls)]
    algo_opts, unused = sort_algo_values(strategy_cls,
                                         _section_texts(parser, spath, "ALGO", known), spath,
                                         sources)
    policy_opts = _parse_section(parser, spath, "POLICY",
                                 {o.name: o for o in spec.policy_options}, sources,
                                 f"environment {exp['environment']}")
    if spec.free_env_options:
        env_opts = dict(parser.items("ENV")) if parser.has_section("ENV") else {}
        sources.update({("ENV", k): "file" for k in env_opts})
    else:
        env_opts = _parse_section(parser, spath, "ENV",
                                  {o.name: o for o in spec.env_options}, sources,
                                  f"environment {exp['environment']}")
    return Experiment(spath, exp["environment"], strategy_cls.name, strategy_cls, spec,
                      algo_opts, policy_opts, env_opts, sources, unused,
                      {o.name: exp[o.name] for o in RUN_EXP_OPTIONS})
