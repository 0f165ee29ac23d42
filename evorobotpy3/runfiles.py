"""The files of a run, written atomically (temporary file + rename), read without pickles.

Per run seed ``s`` in the output folder (evorobotpy names, plus what resume needs):

* ``statS{s}.npy``  – flat float64, 6 values per generation: steps, bestfit, bestgfit,
  best of the generation, mean of the generation, mean |θ| of the centre;
* ``bestS{s}.npy``  – the best genome ever evaluated (parameters, then the normalisation
  mean and std when the policy normalises);
* ``bestgS{s}.npy`` – the genome with the best post-evaluation (same layout);
* ``S{s}.fit``      – one summary line (evorobotpy format, plus task extras);
* ``runS{s}.json``  – machine-readable summary: settings, counters, wall time, finished;
* ``checkpointS{s}.npz`` – the complete loop, strategy and task state for ``--resume``.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunPaths", "atomic_write_bytes", "load_array", "load_checkpoint",
           "save_array", "save_checkpoint", "write_json", "write_text"]


class RunPaths:
    """File names of the run with seed ``seed`` inside ``folder``."""

    def __init__(self, folder: str | os.PathLike[str], seed: int) -> None:
        self.folder = Path(folder)
        self.seed = int(seed)
        s = self.seed
        self.stat = self.folder / f"statS{s}.npy"
        self.best = self.folder / f"bestS{s}.npy"
        self.bestg = self.folder / f"bestgS{s}.npy"
        self.fit = self.folder / f"S{s}.fit"
        self.json = self.folder / f"runS{s}.json"
        self.checkpoint = self.folder / f"checkpointS{s}.npz"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old or the new file, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_array(path: Path, array: np.ndarray) -> None:
    """Atomically save a numeric array as .npy."""
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array), allow_pickle=False)
    atomic_write_bytes(path, buffer.getvalue())


def load_array(path: str | os.PathLike[str]) -> np.ndarray:
    """Load a .npy file, refusing pickled content; raise ValueError with the reason."""
    try:
        array = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except ValueError as err:
        raise ValueError(f"{path}: not a plain numeric .npy file ({err})") from None
    except OSError as err:
        raise ValueError(f"{path}: unreadable ({err})") from None
    if not isinstance(array, np.ndarray) or array.dtype.kind not in "fiub":
        raise ValueError(f"{path}: expected a numeric array")
    return array


def write_text(path: Path, text: str) -> None:
    """Atomically write a text file."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """Atomically write a JSON file (sorted keys, so it diffs cleanly)."""
    write_text(path, json.dumps(payload, indent=1, sort_keys=True, default=_to_builtin) + "\n")


def _to_builtin(value: Any) -> Any:
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def save_checkpoint(path: Path, arrays: Mapping[str, Any]) -> None:
    """Atomically save a flat name → array mapping as .npz (no pickles)."""
    buffer = io.BytesIO()
    np.savez(buffer, allow_pickle=False, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: Path) -> dict[str, np.ndarray]:
    """Load a checkpoint written by :func:`save_checkpoint`; raise ValueError if damaged."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise ValueError(f"{path}: no checkpoint to resume from") from None
    except (ValueError, OSError, EOFError) as err:
        raise ValueError(f"{path}: damaged checkpoint ({err})") from None
