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

While a run is going, ``.lockS{s}`` holds an advisory lock (released by the kernel
however the process ends), so two jobs never write the same run.
"""

from __future__ import annotations

import errno
import fcntl
import io
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunFileError", "RunLock", "RunPaths", "atomic_write_bytes", "check_output_folder",
           "load_array", "load_checkpoint", "remove_temporaries", "save_array",
           "save_checkpoint", "write_json", "write_text"]

_UMASK = os.umask(0o022)
os.umask(_UMASK)

NPY_MAGIC = b"\x93NUMPY"
ZIP_MAGIC = b"PK\x03\x04"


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
        self.lock = self.folder / f".lockS{s}"

    @property
    def outputs(self) -> tuple[Path, ...]:
        """The run's result files (the lock excluded)."""
        return (self.checkpoint, self.stat, self.best, self.bestg, self.fit, self.json)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old or the new file, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # the permissions of a plainly created file, not 0600
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        _fsync_folder(path.parent)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _fsync_folder(folder: Path) -> None:
    """Make a rename durable: fsync the folder's entry table (where the OS allows it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def remove_temporaries(path: Path) -> list[Path]:
    """Delete the temporary files an interrupted :func:`atomic_write_bytes` of ``path``
    left behind (a SIGKILL between write and rename); returns what was removed."""
    path = Path(path)
    removed = []
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


def save_array(path: Path, array: np.ndarray) -> None:
    """Atomically save a numeric array as .npy."""
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(array), allow_pickle=False)
    atomic_write_bytes(path, buffer.getvalue())


def load_array(path: str | os.PathLike[str]) -> np.ndarray:
    """Load a numeric .npy file, refusing pickled content; raise ValueError with the reason."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(NPY_MAGIC))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a folder, not a .npy file") from None
    except OSError as err:
        raise ValueError(f"{path}: unreadable ({err.strerror})") from None
    if head != NPY_MAGIC:
        kind = "a .npz archive" if head.startswith(ZIP_MAGIC) else (
            "empty" if not head else "not a .npy file")
        raise ValueError(f"{path}: {kind}; expected a numeric .npy array written by "
                         "numpy.save") from None
    try:
        array = np.load(path, allow_pickle=False)
    except ValueError as err:
        reason = ("holds Python objects (pickled data is never loaded)"
                  if "pickle" in str(err) else f"damaged or truncated ({err})")
        raise ValueError(f"{path}: not a plain numeric .npy file: {reason}") from None
    except (OSError, EOFError) as err:
        raise ValueError(f"{path}: not a plain numeric .npy file: damaged or truncated "
                         f"({err})") from None
    if not isinstance(array, np.ndarray) or array.dtype.kind not in "fiub":
        raise ValueError(f"{path}: not a plain numeric .npy file: dtype {array.dtype}")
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
    """Load a checkpoint written by :func:`save_checkpoint`; raise ValueError if damaged.

    Every member is read in full, so the zip CRC catches damaged bytes as well as a
    truncated file."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(ZIP_MAGIC))
    except FileNotFoundError:
        raise ValueError(f"{path}: no checkpoint to resume from") from None
    except OSError as err:
        raise ValueError(f"{path}: unreadable checkpoint ({err.strerror})") from None
    if head != ZIP_MAGIC:
        raise ValueError(f"{path}: not a checkpoint (an .npz archive); delete it and start "
                         "again with --force, or restore it from a copy")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, KeyError) as err:
        raise ValueError(f"{path}: damaged checkpoint ({err}); delete it and start again "
                         "with --force, or restore it from a copy") from None


class RunFileError(RuntimeError):
    """A run file could not be written; the message names it and what is still intact."""


class RunLock:
    """An exclusive advisory lock on one run (``flock`` on ``.lockS<seed>``).

    The kernel drops it when the process ends, however it ends, so a stale lock never
    blocks a restart; a second job on the same folder and seed gets a clear error.  The
    file is removed on release (while still locked), so finished runs leave none behind;
    a job that locked a file just removed by its previous holder notices the removal and
    locks the path anew."""

    def __init__(self, paths: RunPaths) -> None:
        self.path = paths.lock
        self.seed = paths.seed
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                os.close(fd)
                if err.errno in (errno.EWOULDBLOCK, errno.EACCES):
                    raise RuntimeError(f"{self.path.parent}: seed {self.seed} is being run by "
                                       f"another process (pid {holder}); wait for it or stop "
                                       "it first") from None
                raise
            if _same_file(fd, self.path):
                break
            os.close(fd)                # removed by the previous holder meanwhile: again
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            try:
                self.path.unlink()
            except OSError:
                pass                    # the folder went away: nothing to tidy
            os.close(self._fd)          # releases the lock
            self._fd = None


def _same_file(fd: int, path: Path) -> bool:
    """Whether the open file ``fd`` is still the file at ``path``."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return False
    own = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)


def check_output_folder(folder: Path, need_bytes: int = 0) -> None:
    """Make sure ``folder`` exists (creating it), is a folder, can be written and has
    ``need_bytes`` free; raise ValueError naming the problem before any run starts."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output folder {folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"output folder {folder}: cannot be created ({err.strerror})") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ValueError(f"output folder {folder}: not writable ({err.strerror})") from None
    free = shutil.disk_usage(folder).free
    if free < need_bytes:
        raise ValueError(f"output folder {folder}: {free / 1e6:.1f} MB free on its disk, the "
                         f"run files need about {need_bytes / 1e6:.1f} MB")
