"""The checkpoint is declared once (``runtime/checkpoint.py``): a member added to
:data:`checkpoint.LOOP`, and nothing else, is initialised on the run, saved, counted in the
file-size estimate, required and checked on resume, and restored."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from helpers import CORPUS

from evorobotpy3.config import load_experiment
from evorobotpy3.runtime import checkpoint, runfiles
from evorobotpy3.runtime.evaluation import SerialEvaluator
from evorobotpy3.runtime.evoalgo import Run


def _run(folder, exp):
    task = exp.build_task()
    return Run(exp, task, 1, folder, SerialEvaluator(task))


def test_the_declaration_is_the_file_layout(tmp_path):
    """The members of a checkpoint are identity + LOOP + strategy + task, in that order
    (LOOP's optional members, the restarts', only when they hold values)."""
    exp = load_experiment(str(CORPUS / "base.ini"))
    run = _run(tmp_path, exp)
    run.generation()
    run.save(1.0, finished=False)
    with zipfile.ZipFile(run.paths.checkpoint) as archive:
        names = [info.filename[:-len(".npy")] for info in archive.infolist()]
    identity = list(checkpoint.identity(1, exp))
    loop = [m.name for m in checkpoint.LOOP if not m.optional]
    strategy = [f"strategy.{k}" for k in run.strategy.state_fields]
    assert names == identity + loop + strategy


def test_a_member_added_to_the_declaration_needs_no_other_edit(tmp_path, monkeypatch):
    saves = checkpoint.Member("saves_done", checkpoint.COUNTER, int)
    exp = load_experiment(str(CORPUS / "base.ini"))
    size_before = _run(tmp_path / "a", exp).estimated_file_bytes()
    monkeypatch.setattr(checkpoint, "LOOP", (*checkpoint.LOOP, saves))
    run = _run(tmp_path / "b", exp)
    assert run.saves_done == 0  # initialised
    assert run.estimated_file_bytes() > size_before  # estimated
    run.generation()
    run.saves_done = 3
    run.save(1.0, finished=False)
    data = runfiles.load_checkpoint(run.paths.checkpoint)
    assert data["saves_done"].dtype == np.int64 and int(data["saves_done"]) == 3  # saved

    resumed = _run(tmp_path / "b", exp)
    resumed.load_checkpoint()
    assert resumed.saves_done == 3 and resumed.gen == 1  # restored

    def rewrite(change):
        buffer = io.BytesIO()
        np.savez(buffer, **change(dict(data)))
        runfiles.atomic_write_bytes(run.paths.checkpoint, buffer.getvalue())

    rewrite(lambda d: {k: v for k, v in d.items() if k != "saves_done"})
    with pytest.raises(ValueError, match=r"incomplete checkpoint \(no saves_done\)"):
        _run(tmp_path / "b", exp).load_checkpoint()  # required
    rewrite(lambda d: {**d, "saves_done": np.int64(-1)})
    with pytest.raises(ValueError, match="impossible state in member saves_done: must be >= 0"):
        _run(tmp_path / "b", exp).load_checkpoint()  # checked by its kind
