"""The checkpoint of a run, declared once: what it holds, how each member is written, what
reading it back requires.

``checkpointS<seed>.npz`` (written and read without pickles by :mod:`.runfiles`) holds, in
this order:

* the run's identity (:func:`identity`): the format version, the seed, the settings'
  fingerprint and the settings themselves, checked on resume and never restored;
* the loop's state (:data:`LOOP`): one :class:`Member` per attribute of the generation loop
  (:class:`~evorobotpy3.runtime.evoalgo.Run`), whose :class:`Kind` says how it is written
  and what a value read back must be;
* the strategy's state (``strategy.<field>``, its :attr:`Strategy.state
  <evorobotpy3.strategies.strategy.Strategy.state>`) and the task's (``task.<key>``).

Initialising the loop, writing, the file-size estimate and resuming all go through
:data:`LOOP`, so a new counter of the loop is one :class:`Member` line here (and the code
that counts).  :func:`restore` checks every member, and the relations between them, before
anything changes; its errors are one line naming the file and the member.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Experiment
from ..options import settings_change as describe_change
from ..statrow import AVGFIT, BESTFIT, BESTGFIT, BESTSAM, STAT_WIDTH, STEPS, WEIGHTSIZE
from ..strategies.strategy import StateError, Strategy
from ..task import Task
from . import runfiles

__all__ = ["CHECKPOINT_FORMAT", "COUNTER", "COUNTERS", "FITNESS", "FLOATS", "GENOME", "LOOP",
           "REAL", "ROW", "ROWS", "Kind", "Member", "arrays", "identity", "initialise",
           "install", "loop_values", "read", "restore", "settings_change"]

#: Version of the checkpoint layout; a checkpoint of another version is refused.
CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class Kind:
    """A kind of member: ``write`` turns the loop's value into the array saved, ``read``
    turns a saved array (and its member name) back into the value, or raises
    :class:`StateError` naming the member (a dtype other than the one written is refused,
    never cast)."""

    write: Callable[[Any], np.ndarray]
    read: Callable[[np.ndarray, str], Any]


def _scalar(value: np.ndarray, key: str, kinds: str, what: str) -> np.ndarray:
    if value.shape != () or value.dtype.kind not in kinds:
        raise StateError(key, f"{what} expected, found {value.dtype} of shape {value.shape}")
    return value


def _counter(value: np.ndarray, key: str) -> int:
    """A counter: one integer >= 0."""
    number = int(_scalar(value, key, "iu", "one integer"))
    if number < 0:
        raise StateError(key, f"must be >= 0, found {number}")
    return number


def _real(value: np.ndarray, key: str) -> float:
    """A finite float64."""
    number = float(_scalar(value, key, "f", "one float64"))
    if value.dtype != np.float64 or not np.isfinite(number):
        raise StateError(key, f"a finite float64 expected, found {value.dtype} {number!r}")
    return number


def _fitness(value: np.ndarray, key: str) -> float:
    """A best fitness: float64, finite or -inf (none yet)."""
    number = float(_scalar(value, key, "f", "one float64"))
    if value.dtype != np.float64 or np.isnan(number) or number == np.inf:
        raise StateError(key, f"a finite float64 or -inf expected, found {value.dtype} "
                         f"{number!r}")
    return number


def _floats(value: np.ndarray, key: str, ndim: int) -> np.ndarray:
    """A float64 array of ``ndim`` dimensions."""
    if value.dtype != np.float64 or value.ndim != ndim:
        raise StateError(key, f"a {ndim}-D float64 array expected, found {value.dtype} of "
                         f"shape {value.shape}")
    return value


def _stat_width(value: np.ndarray, key: str, shape: tuple[int, ...]) -> None:
    if shape != (STAT_WIDTH,):
        raise StateError(key, f"rows of {STAT_WIDTH} values expected, shape {value.shape}")


def _rows(value: np.ndarray, key: str) -> list[np.ndarray]:
    rows = _floats(value, key, 2)
    _stat_width(value, key, rows.shape[1:])
    return list(rows.copy())


def _row(value: np.ndarray, key: str) -> np.ndarray:
    row = _floats(value, key, 1)
    _stat_width(value, key, row.shape)
    return row.copy()


def _counters(value: np.ndarray, key: str) -> list[int]:
    """A list of counters: a 1-D int64 array of values >= 0."""
    if value.dtype != np.int64 or value.ndim != 1:
        raise StateError(key, f"a 1-D int64 array expected, found {value.dtype} of shape "
                         f"{value.shape}")
    if np.any(value < 0):
        raise StateError(key, f"must be >= 0, found {int(value.min())}")
    return [int(v) for v in value]


COUNTER = Kind(np.int64, _counter)
COUNTERS = Kind(lambda values: np.asarray(values, dtype=np.int64).reshape(-1), _counters)
#: a list of float64 values (fitnesses: -inf allowed), saved as a 1-D array
FLOATS = Kind(lambda values: np.asarray(values, dtype=np.float64).reshape(-1),
              lambda value, key: [float(v) for v in _floats(value, key, 1)])
REAL = Kind(np.float64, _real)
FITNESS = Kind(np.float64, _fitness)
#: a genome (parameters and suffix), or no values before the first valid evaluation
GENOME = Kind(np.asarray, lambda value, key: _floats(value, key, 1).copy())
#: stat rows, kept by the loop as a list of rows
ROWS = Kind(lambda rows: np.asarray(rows, dtype=np.float64).reshape(-1, STAT_WIDTH), _rows)
ROW = Kind(np.asarray, _row)


@dataclass(frozen=True)
class Member:
    """One member of the loop's state: saved as ``name`` from the loop's attribute ``attr``
    (default: the same name), written and read as ``kind``, worth ``initial()`` before the
    first generation; an ``optional`` member is a list, in the file only when not empty."""

    name: str
    kind: Kind
    initial: Callable[[], Any]
    attr: str = ""
    #: a member added after the first release: written only when it holds values (a run
    #: that does not use it writes the same checkpoint as before), empty when absent
    optional: bool = False

    @property
    def attribute(self) -> str:
        return self.attr or self.name


#: The loop's state, in file order (see the module docstring).
LOOP: tuple[Member, ...] = (
    Member("gen", COUNTER, int),                        # generations done
    Member("steps", COUNTER, int),                      # environment steps spent
    Member("bestfit", FITNESS, lambda: -np.inf),        # best fitness of any candidate
    Member("bestgfit", FITNESS, lambda: -np.inf),       # best post-evaluation fitness
    Member("bestsol", GENOME, lambda: np.zeros(0)),     # the genomes of the two
    Member("bestgsol", GENOME, lambda: np.zeros(0)),
    Member("stat", ROWS, list),                         # statS rows, one every statinterval
    Member("last_row", ROW, lambda: np.zeros(STAT_WIDTH)),  # the latest generation's row
    Member("norm_budget", REAL, float),                 # normalisation episodes allowed ...
    Member("norm_collected", COUNTER, int),             # ... and collected
    Member("invalid", COUNTER, int),                    # invalid episodes
    Member("elapsed", REAL, float, attr="elapsed_before"),  # wall time of earlier sessions
    # restarts (IPOP): the generation each began after, and the current search's best
    # fitness of each generation (the tolfun window)
    Member("restart_gens", COUNTERS, list, optional=True),
    Member("restart_history", FLOATS, list, optional=True),
)


def initialise(loop: object) -> None:
    """Give ``loop`` every :data:`LOOP` attribute at its initial value."""
    for member in LOOP:
        setattr(loop, member.attribute, member.initial())


def loop_values(loop: object, **now: Any) -> dict[str, Any]:
    """The :data:`LOOP` values of ``loop``'s attributes; ``now`` gives values of this moment
    instead (``elapsed``: the wall time at the save, earlier sessions included)."""
    return {m.name: now[m.name] if m.name in now else getattr(loop, m.attribute) for m in LOOP}


def install(loop: object, values: Mapping[str, Any]) -> None:
    """Set ``loop``'s attributes to the :data:`LOOP` values read by :func:`restore`."""
    for member in LOOP:
        setattr(loop, member.attribute, values[member.name])


def identity(seed: int, exp: Experiment) -> dict[str, np.ndarray]:
    """The members that say whose checkpoint it is, first in the file."""
    return {"format": np.int64(CHECKPOINT_FORMAT), "seed": np.int64(seed),
            "fingerprint": np.array(exp.fingerprint()),
            "settings": np.array(json.dumps(exp.settings(), sort_keys=True))}


def arrays(seed: int, exp: Experiment, loop: Mapping[str, Any],
           strategy_state: Mapping[str, np.ndarray],
           task_state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every member of the checkpoint, in file order (for :func:`runfiles.save_checkpoint`)."""
    out = identity(seed, exp)
    out.update({m.name: m.kind.write(loop[m.name]) for m in LOOP
                if not (m.optional and not len(loop[m.name]))})
    out.update({f"strategy.{k}": v for k, v in strategy_state.items()})
    out.update({f"task.{k}": v for k, v in task_state.items()})
    return out


def read(path: Path, seed: int, exp: Experiment) -> dict[str, np.ndarray]:
    """The members of the checkpoint at ``path``, if it is one of this run: an intact file
    of this format version, with every member, of seed ``seed``, written with the settings
    of ``exp``.  Otherwise ValueError, one line naming the file and the reason (the changed
    options named)."""
    data = runfiles.load_checkpoint(path)
    if "format" not in data or data["format"].shape != ():
        raise ValueError(f"{path}: not an evorobotpy3 checkpoint (no format version); "
                         "refusing to resume")
    version = int(data["format"])
    if version != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: checkpoint format version {version}, this evorobotpy3 "
                         f"reads version {CHECKPOINT_FORMAT}; finish the run with the "
                         "version that wrote it, or start again with --force")
    expected = [k for k in identity(seed, exp) if k != "format"] + [
        m.name for m in LOOP if not m.optional]
    missing = [k for k in expected if k not in data]
    if missing:
        raise ValueError(f"{path}: incomplete checkpoint (no {', '.join(missing)}); "
                         "refusing to resume")
    if int(data["seed"]) != seed:
        raise ValueError(f"{path}: checkpoint of seed {int(data['seed'])}, not of seed "
                         f"{seed}; refusing to resume")
    if str(data["fingerprint"]) != exp.fingerprint():
        raise ValueError(f"{path}: written with other settings ("
                         + settings_change(str(data["settings"]), exp.settings())
                         + "); refusing to resume: restore the .ini, or use another -o "
                         "folder or --force")
    return data


def restore(path: Path, seed: int, exp: Experiment,
            strategy_for: Callable[[Mapping[str, Any]], Strategy], task: Task,
            stat_interval: int, max_restarts: int = 0
            ) -> tuple[dict[str, Any], dict[str, np.ndarray], Strategy]:
    """Read the checkpoint at ``path`` (:func:`read`) and check everything in it: each
    :data:`LOOP` member as its kind requires, the relations between them (at most
    ``max_restarts`` restarts), the strategy's counter against the generations of its
    search, the task's state against the task's own; then load the strategy's state into
    ``strategy_for(loop values)``, the strategy of the search the run was in (which checks
    it too).  Returns the loop's values (for :func:`install`), the task's state and that
    strategy; nothing changes when anything is refused: ValueError, one line naming the
    file and the member."""
    data = read(path, seed, exp)
    try:
        values = {m.name: m.kind.read(data[m.name], m.name) if m.name in data
                  else m.initial() for m in LOOP}
        _check_relations(values, stat_interval, task.nparams + task.genome_suffix().size)
        _check_restarts(values, max_restarts)
        strategy = strategy_for(values)
        counter = strategy.tell_counter
        key = f"strategy.{counter}"
        searched = values["gen"] - (values["restart_gens"] or [0])[-1]
        if counter and key in data and data[key].shape == () and int(data[key]) != searched:
            raise StateError(key, f"{int(data[key])} updates, the run counted "
                             f"{searched} generations of this search")
        task_state = _task_state(data, task.get_state())
        try:
            strategy.load_state_dict({k[len("strategy."):]: v for k, v in data.items()
                                      if k.startswith("strategy.")})
        except StateError as err:
            raise StateError(f"strategy.{err.field}", err.reason) from None
    except StateError as err:
        raise ValueError(f"{path}: impossible state in member {err.field}: {err.reason}; "
                         "refusing to resume: restore the checkpoint from a copy, or start "
                         "again with --force") from None
    except (KeyError, ValueError, TypeError) as err:
        raise ValueError(f"{path}: checkpoint does not fit this experiment ({err}); "
                         "refusing to resume") from None
    return values, task_state, strategy


def _check_restarts(values: Mapping[str, Any], max_restarts: int) -> None:
    """Restarts: at most ``max_restarts``, at increasing generations within the run, and
    a tolfun window of finite fitnesses or -inf."""
    gens = values["restart_gens"]
    if len(gens) > max_restarts:
        raise StateError("restart_gens", f"{len(gens)} restarts, restarts = {max_restarts} "
                         "allows fewer")
    if gens and (gens[0] < 1 or any(b <= a for a, b in zip(gens, gens[1:], strict=False))
                 or gens[-1] > values["gen"]):
        raise StateError("restart_gens", f"{gens}: restarts begin after increasing "
                         f"generations from 1 to the {values['gen']} done")
    history = np.asarray(values["restart_history"])
    if np.any(np.isnan(history) | (history == np.inf)):
        raise StateError("restart_history", "NaN or +inf among the fitnesses")


def _check_relations(values: Mapping[str, Any], stat_interval: int, genome_length: int) -> None:
    """What the loop's members keep between them: one stat row every ``stat_interval``
    generations, steps that never decrease and agree with the counters, a normalisation
    count within its budget, best genomes of ``genome_length`` finite values (none before
    any valid evaluation).  Raises StateError naming the member."""
    gen, steps = values["gen"], values["steps"]
    stat = np.asarray(values["stat"], dtype=np.float64).reshape(-1, STAT_WIDTH)
    rows = gen // stat_interval
    if len(stat) != rows:
        raise StateError("stat", f"{len(stat)} rows for {gen} generations (one every "
                         f"{stat_interval}: {rows} expected)")
    if not (np.all(np.isfinite(stat[:, [STEPS, WEIGHTSIZE]]))
            and np.all(np.diff(stat[:, STEPS]) >= 0)
            and not np.any(np.isnan(stat[:, [BESTFIT, BESTGFIT, BESTSAM, AVGFIT]]))):
        raise StateError("stat", "its steps must be finite and never decrease, its "
                         "fitness values never NaN")
    if rows and stat[-1, STEPS] > steps:
        raise StateError("steps", f"{steps}, fewer than the {stat[-1, STEPS]:g} of the "
                         "last stat row")
    if gen == 0 and (steps or rows):
        raise StateError("steps", f"{steps} steps before the first generation")
    last_row = values["last_row"]
    if gen and last_row[STEPS] != steps:
        raise StateError("last_row", f"its steps ({last_row[STEPS]:g}) differ from the "
                         f"steps counter ({steps})")
    norm_budget = values["norm_budget"]
    if norm_budget < 0 or values["norm_collected"] > norm_budget + 1:
        raise StateError("norm_collected", f"{values['norm_collected']} normalisation "
                         f"episodes collected for a budget of {norm_budget:g}")
    if values["elapsed"] < 0:
        raise StateError("elapsed", f"negative wall time {values['elapsed']:g}")
    for name, fit in (("bestsol", values["bestfit"]), ("bestgsol", values["bestgfit"])):
        genome = values[name]
        want = 0 if fit == -np.inf else genome_length
        if genome.size != want:
            raise StateError(name, f"{genome.size} values, {want} expected (fitness "
                             f"{fit:g})")
        if not np.all(np.isfinite(genome)):
            raise StateError(name, f"NaN or infinite values: "
                             f"{int(np.sum(~np.isfinite(genome)))} of {genome.size}")


def _task_state(data: Mapping[str, np.ndarray], fresh: Mapping[str, np.ndarray]
                ) -> dict[str, np.ndarray]:
    """The ``task.*`` members: the keys, dtypes and shapes of the task's own state
    (``fresh``), finite values."""
    saved = {k[len("task."):]: v for k, v in data.items() if k.startswith("task.")}
    for key in sorted(set(fresh) | set(saved)):
        member = f"task.{key}"
        if key not in saved:
            raise StateError(member, "missing")
        if key not in fresh:
            raise StateError(member, "not part of this task's state")
        want = np.asarray(fresh[key])
        value = saved[key]
        if value.dtype != want.dtype or value.shape != want.shape:
            raise StateError(member, f"{value.dtype} of shape {value.shape}, expected "
                             f"{want.dtype} of shape {want.shape}")
        if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
            raise StateError(member, "holds NaN or infinite values")
    return {k: np.array(v, copy=True) for k, v in saved.items()}


def settings_change(saved_json: str, now: dict[str, Any]) -> str:
    """What differs between the settings a checkpoint was written with (JSON) and ``now``
    (:func:`evorobotpy3.options.settings_change`)."""
    try:
        saved = json.loads(saved_json)
    except ValueError:
        return "settings changed"
    return describe_change(saved, now)
