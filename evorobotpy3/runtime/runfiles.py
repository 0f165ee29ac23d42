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
import math
import os
import shutil
import stat
import tempfile
import warnings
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
    """Load a numeric .npy file (integers or floats), never unpickling; raise ValueError
    with one line naming the file and the reason.

    The header is parsed defensively and checked against the bytes present before any
    array is allocated; non-regular files (a FIFO, a device) are refused unopened."""
    with _open_regular(path, "a .npy file", "no such file") as handle:
        head = handle.read(len(NPY_MAGIC))
        if head != NPY_MAGIC:
            kind = "a .npz archive" if head.startswith(ZIP_MAGIC) else (
                "empty" if not head else "not a .npy file")
            raise ValueError(f"{path}: {kind}; expected a numeric .npy array written by "
                             "numpy.save")
        handle.seek(0)
        size = os.fstat(handle.fileno()).st_size
        return _read_npy(handle, size, f"{path}: not a plain numeric .npy file", "fiu")


#: Longest .npy header accepted (numpy's own limit for untrusted files).
_MAX_HEADER = 10_000

_FILE_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
               (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _open_regular(path: str | os.PathLike[str], kind: str, missing: str) -> io.BufferedReader:
    """Open ``path`` for reading if it is a regular file; raise ValueError otherwise.

    ``os.stat`` comes first, so a FIFO is refused without being opened (opening one would
    block until a writer appears); the opened file is checked again (it may have been
    replaced in between), opened non-blocking so that even then nothing waits."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ValueError(f"{path}: {missing}") from None
    except OSError as err:
        raise ValueError(f"{path}: unreadable ({err.strerror})") from None
    _require_regular(path, st.st_mode, kind)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as err:
        raise ValueError(f"{path}: unreadable ({err.strerror})") from None
    try:
        _require_regular(path, os.fstat(fd).st_mode, kind)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def _require_regular(path: str | os.PathLike[str], mode: int, kind: str) -> None:
    if stat.S_ISDIR(mode):
        raise ValueError(f"{path}: is a folder, not {kind}")
    if not stat.S_ISREG(mode):
        what = next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")
        raise ValueError(f"{path}: is {what}, not {kind}; give a regular file")


def _one_line(err: BaseException, limit: int = 160) -> str:
    """An exception's text on one line, shortened to ``limit`` characters."""
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _read_npy(handle: Any, size: int, where: str, kinds: str) -> np.ndarray:
    """Read one .npy array of ``size`` bytes from ``handle`` (at its start).

    Any header that does not parse, a dtype holding objects or of a kind not in ``kinds``,
    and a shape whose size differs from the bytes present are refused (ValueError starting
    with ``where``) before the data is read: nothing larger than the file is allocated."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            version = np.lib.format.read_magic(handle)
            if version == (1, 0):
                header = np.lib.format.read_array_header_1_0(handle, _MAX_HEADER)
            elif version == (2, 0):
                header = np.lib.format.read_array_header_2_0(handle, _MAX_HEADER)
            else:
                raise ValueError(f"format version {version[0]}.{version[1]} is not read here")
        shape, fortran, dtype = header
        start = handle.tell()
    except Exception as err:  # any damage to a header: tokenizer, syntax, struct, decoding
        raise ValueError(f"{where}: damaged .npy header ({_one_line(err, 100)})") from None
    if not all(type(n) is int and n >= 0 for n in shape):
        raise ValueError(f"{where}: damaged .npy header (shape {shape!r})")
    if dtype.hasobject:
        raise ValueError(f"{where}: holds Python objects (pickled data is never loaded)")
    if dtype.kind not in kinds or dtype.fields is not None or dtype.subdtype is not None:
        extra = " (true/false values, not numbers)" if dtype.kind == "b" else ""
        raise ValueError(f"{where}: dtype {dtype}{extra}")
    count = math.prod(shape)
    need = count * dtype.itemsize
    present = size - start
    if need != present:
        state = "truncated" if need > present else "has bytes beyond its data"
        raise ValueError(f"{where}: damaged or truncated ({state}: its header declares shape "
                         f"{shape} of {dtype}, {need} bytes, the file holds {present})")
    data = bytearray(need)
    got = handle.readinto(memoryview(data)) if need else 0
    if got != need:
        raise ValueError(f"{where}: damaged or truncated ({got} of {need} data bytes)")
    array = np.frombuffer(data, dtype=dtype, count=count)
    return array.reshape(shape, order="F" if fortran else "C")


def write_text(path: Path, text: str) -> None:
    """Atomically write a text file."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """Atomically write a strict JSON file (sorted keys, so it diffs cleanly).

    A number that is not finite (a best fitness of -inf before any valid evaluation) is
    written as ``null``: JSON has no infinities, and strict readers refuse ``-Infinity``."""
    text = json.dumps(_strict(payload), indent=1, sort_keys=True, default=_to_builtin,
                      allow_nan=False)
    write_text(path, text + "\n")


def _strict(value: Any) -> Any:
    """``value`` with every non-finite float (at any depth) replaced by None."""
    if isinstance(value, float | np.floating):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    return value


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

    Every member must be an uncompressed, plain numeric .npy array; its header is parsed
    defensively and its size checked against the archive before anything is allocated, and
    it is read in full, so the zip CRC catches damaged bytes as well as a truncated file.
    Errors name the member."""
    advice = "delete it and start again with --force, or restore it from a copy"
    with _open_regular(path, "a checkpoint", "no checkpoint to resume from") as handle:
        head = handle.read(len(ZIP_MAGIC))
        if head != ZIP_MAGIC:
            raise ValueError(f"{path}: not a checkpoint (an .npz archive); {advice}")
        handle.seek(0)
        size = os.fstat(handle.fileno()).st_size
        arrays: dict[str, np.ndarray] = {}
        try:
            with zipfile.ZipFile(handle) as archive:
                for info in archive.infolist():
                    _load_member(archive, info, size, path, arrays)
        except _Refused as err:
            raise ValueError(f"{err}; {advice}") from None
        except Exception as err:  # zip directory, CRC, decoding: damage of any kind
            raise ValueError(f"{path}: damaged checkpoint ({_one_line(err, 100)}); "
                             f"{advice}") from None
    return arrays


class _Refused(ValueError):
    """A checkpoint member that is refused (the message names it)."""


def _load_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, archive_size: int,
                 path: Path, arrays: dict[str, np.ndarray]) -> None:
    name = info.filename
    where = f"{path}: damaged checkpoint: member {name}"
    if not name.endswith(".npy"):
        raise _Refused(f"{where} is not a .npy array")
    key = name[: -len(".npy")]
    if key in arrays:
        raise _Refused(f"{where} appears twice")
    if info.compress_type != zipfile.ZIP_STORED or info.compress_size != info.file_size:
        raise _Refused(f"{where} is compressed; checkpoints are written uncompressed")
    if info.file_size > archive_size:
        raise _Refused(f"{where} claims {info.file_size} bytes, more than the archive holds")
    with archive.open(info) as member:
        try:
            arrays[key] = _read_npy(member, info.file_size, where, "fiubU")
        except ValueError as err:
            raise _Refused(str(err)) from None
        member.read(1)  # at the end: the CRC of the whole member is checked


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
    ``need_bytes`` free; raise ValueError naming the problem before any run starts.  The
    free space is checked on the nearest existing folder first, so a run that would not
    fit leaves no new folder behind."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output folder {folder}: exists and is not a folder")
    existing = next((p for p in (folder, *folder.absolute().parents) if p.is_dir()), None)
    if existing is not None:
        _check_free(folder, existing, need_bytes)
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
    _check_free(folder, folder, need_bytes)


def _check_free(folder: Path, where: Path, need_bytes: int) -> None:
    free = shutil.disk_usage(where).free
    if free < need_bytes:
        raise ValueError(f"output folder {folder}: {_size(free)} free on its disk, the "
                         f"run files need about {_size(need_bytes)}")


def _size(nbytes: float) -> str:
    """A byte count for people: 3 significant digits and the unit that fits (kB … PB)."""
    value, unit = float(nbytes), "bytes"
    for unit in ("bytes", "kB", "MB", "GB", "TB", "PB"):
        if value < 1000.0 or unit == "PB":
            break
        value /= 1000.0
    return f"{value:.3g} {unit}"
