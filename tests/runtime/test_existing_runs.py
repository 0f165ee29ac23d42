"""A folder that already holds a run of the same seed: the message says what is there
(finished or not, which settings differ) and offers only what would work."""

from __future__ import annotations

import json

import pytest
from helpers import run_script

from evorobotpy3.config import load_experiment
from evorobotpy3.runtime.evaluation import SerialEvaluator
from evorobotpy3.runtime.evoalgo import Run

TEXT = """[EXP]
environment = rosenbrock
algo = OpenAI-ES
[ALGO]
maxmsteps = {budget}
samplesize = 5
stepsize = {stepsize}
saveeach = 0
[ENV]
d = 6
"""


def ini(tmp_path, name="exp.ini", budget=0.001, stepsize=0.05):
    path = tmp_path / name
    path.write_text(TEXT.format(budget=budget, stepsize=stepsize), encoding="utf-8")
    return path


def finished(tmp_path, out):
    proc = run_script("es.py", "-f", ini(tmp_path), "-o", out, "-q")
    assert proc.returncode == 0, proc.stderr


def unfinished(tmp_path, out):
    exp = load_experiment(str(ini(tmp_path)))
    task = exp.build_task()
    run = Run(exp, task, 1, out, SerialEvaluator(task))
    run.should_stop = lambda: run.gen >= 3
    assert run.run().generations == 3


def refused(path, out) -> str:
    """The one stderr line of es.py refusing to touch ``out``; its files are unchanged."""
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = run_script("es.py", "-f", path, "-o", out)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    return lines[0]


def test_finished_run_with_other_settings_names_them_and_offers_no_resume(tmp_path):
    out = tmp_path / "out"
    finished(tmp_path, out)
    line = refused(ini(tmp_path, "b.ini", stepsize=0.07), out)
    assert "seed 1 holds a finished run with other settings" in line
    assert "[ALGO] stepsize 0.05 -> 0.07" in line
    assert "another -o folder" in line and "--force" in line and "--resume" not in line


def test_finished_run_with_a_smaller_budget_can_be_extended(tmp_path):
    out = tmp_path / "out"
    finished(tmp_path, out)
    line = refused(ini(tmp_path, "b.ini", budget=0.002), out)
    assert "finished 1000 steps with the same settings" in line
    assert "asks for 2000: use --resume to extend it" in line


def test_unfinished_run_with_the_same_settings_can_be_resumed(tmp_path):
    out = tmp_path / "out"
    unfinished(tmp_path, out)
    line = refused(ini(tmp_path), out)
    assert "seed 1 has an unfinished run (generation 3, 30 steps) with the same settings" in line
    assert "use --resume to continue it, or --force" in line


def test_unfinished_run_with_other_settings_says_what_to_restore(tmp_path):
    out = tmp_path / "out"
    unfinished(tmp_path, out)
    line = refused(ini(tmp_path, "b.ini", stepsize=0.07), out)
    assert "unfinished run (generation 3, 30 steps) with other settings" in line
    assert "[ALGO] stepsize 0.05 -> 0.07" in line
    assert "another -o folder, or --force" in line and "restore those settings" in line


def test_settings_come_from_the_checkpoint_when_run_json_lacks_them(tmp_path):
    out = tmp_path / "out"
    unfinished(tmp_path, out)
    payload = json.loads((out / "runS1.json").read_text())
    del payload["settings"]
    (out / "runS1.json").write_text(json.dumps(payload))
    assert "[ALGO] stepsize 0.05 -> 0.07" in refused(ini(tmp_path, "b.ini", stepsize=0.07), out)


@pytest.mark.parametrize("remove", ["checkpointS1.npz", "both"])
def test_files_without_checkpoint_offer_force_or_another_folder(tmp_path, remove):
    out = tmp_path / "out"
    unfinished(tmp_path, out)
    (out / "checkpointS1.npz").unlink()
    if remove == "both":
        (out / "runS1.json").unlink()
    line = refused(ini(tmp_path), out)
    assert "--force" in line and "another -o folder" in line and "--resume" not in line
