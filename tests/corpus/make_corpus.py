"""Regenerate the binary files of the bad-input corpus (genomes/ and checkpoints/).

    python tests/corpus/make_corpus.py

The .ini cases in ini/ are plain text written by hand; cases.json lists every case with
the words its one-line error must contain.  The checkpoints are damaged copies of a real
checkpoint of ``base.ini`` (seed 1), so each exercises exactly one check.
"""

from __future__ import annotations

import io
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

import environments  # noqa: E402,F401  (registers the tasks)
from evorobotpy3 import runner  # noqa: E402
from evorobotpy3.config import load_experiment  # noqa: E402

D = 8  # genome length of base.ini


def genomes(folder: Path) -> None:
    folder.mkdir(exist_ok=True)
    np.save(folder / "wrong_length.npy", np.zeros(5))
    np.save(folder / "zero_length.npy", np.zeros(0))
    np.save(folder / "nan_values.npy", np.array([0.1, np.nan, 0.3, 0, 0, 0, np.nan, 0]))
    np.save(folder / "inf_values.npy", np.array([0.1, 0.2, np.inf, 0, 0, 0, 0, -np.inf]))
    np.save(folder / "pickled_objects.npy", np.array([{"genome": [0.0] * D}], dtype=object),
            allow_pickle=True)
    np.save(folder / "strings.npy", np.array(["0.1"] * D))
    np.save(folder / "complex.npy", np.zeros(D, dtype=complex))
    np.save(folder / "matrix.npy", np.zeros((2, 4)))
    whole = io.BytesIO()
    np.save(whole, np.linspace(-1, 1, D))
    (folder / "truncated.npy").write_bytes(whole.getvalue()[:-20])
    (folder / "text_file.npy").write_text("0.1 0.2 0.3 0.4 0.5 0.6 0.7 0.8\n")
    (folder / "empty_file.npy").write_bytes(b"")
    np.savez(folder / "archive.npy", genome=np.zeros(D))
    (folder / "archive.npy.npz").rename(folder / "archive.npy")


def _rewrite(source: Path, target: Path, change) -> None:
    with np.load(source, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez(target, **arrays)
    if target.with_suffix(target.suffix + ".npz").exists():
        target.with_suffix(target.suffix + ".npz").rename(target)


def checkpoints(folder: Path) -> None:
    folder.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        exp = load_experiment(str(HERE / "base.ini"))
        list(runner.evolve(exp, [1], Path(tmp)))
        good = Path(tmp) / "checkpointS1.npz"
        raw = good.read_bytes()
        (folder / "truncated.npz").write_bytes(raw[: len(raw) // 2])
        (folder / "not_a_zip.npz").write_bytes(b"this is not a checkpoint\n" * 40)
        flipped = bytearray(raw)
        with zipfile.ZipFile(good) as archive:  # flip a byte inside the stat member's data
            info = archive.getinfo("stat.npy")
        flipped[info.header_offset + 30 + len(info.filename) + info.compress_size - 3] ^= 0xFF
        (folder / "damaged_bytes.npz").write_bytes(bytes(flipped))
        _rewrite(good, folder / "other_format.npz",
                 lambda a: a.update(format=np.int64(999)))
        _rewrite(good, folder / "no_format.npz", lambda a: a.pop("format"))
        _rewrite(good, folder / "other_seed.npz", lambda a: a.update(seed=np.int64(2)))
        _rewrite(good, folder / "missing_entry.npz", lambda a: a.pop("gen"))
        other = load_experiment(str(HERE / "base.ini"))
        other.algo_opts["samplesize"] = 12
        _rewrite(good, folder / "other_experiment.npz", lambda a: a.update(
            fingerprint=np.array(other.fingerprint()),
            settings=np.array(__import__("json").dumps(other.settings(), sort_keys=True))))
        with np.load(good, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        arrays["stat"] = np.array([{"rows": 1}], dtype=object)
        np.savez(folder / "pickled_member.npz", allow_pickle=True, **arrays)
        shutil.copy(good, folder / "valid.npz")


if __name__ == "__main__":
    genomes(HERE / "genomes")
    checkpoints(HERE / "checkpoints")
    print(f"wrote {len(list((HERE / 'genomes').iterdir()))} genomes and "
          f"{len(list((HERE / 'checkpoints').iterdir()))} checkpoints into {HERE}")
