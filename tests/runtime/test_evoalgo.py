"""The generation loop, the seed scheme and the run files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import BIN, line_after_banner, run_script

from evorobotpy3 import seeds
from evorobotpy3.config import load_experiment
from evorobotpy3.runtime import runfiles
from evorobotpy3.runtime.evaluation import SerialEvaluator
from evorobotpy3.runtime.evoalgo import Run
from evorobotpy3.task import EvalResult, Task

OPENAI = """
[EXP]
environment = rosenbrock
algo = OpenAI-ES
[ALGO]
maxmsteps = {budget}
samplesize = 10
stepsize = 0.05
noisestddev = 0.05
saveeach = {saveeach}
[ENV]
d = 8
"""


def _ini(tmp_path: Path, budget: float = 0.004, saveeach: float = 5.0, text: str = OPENAI,
         name: str = "exp.ini") -> Path:
    path = tmp_path / name
    path.write_text(text.format(budget=budget, saveeach=saveeach), encoding="utf-8")
    return path


RUN_FILES = ("statS1.npy", "bestS1.npy", "bestgS1.npy", "S1.fit")


def _files(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in RUN_FILES}


# ------------------------------------------------------------------ seed scheme
def test_seeds_are_pure_functions_of_their_arguments():
    assert seeds.candidate_seed(1, 5, 3) == seeds.candidate_seed(1, 5, 3)
    values = {seeds.candidate_seed(s, g, k) for s in (1, 2) for g in range(20) for k in range(30)}
    assert len(values) == 2 * 20 * 30  # no collisions in a realistic block
    assert seeds.test_seed(1, 0) != seeds.candidate_seed(1, 0, 0)
    assert seeds.episode_seed(7, 0) != seeds.episode_seed(7, 1)
    assert all(0 <= v < 2**32 for v in values)
    a = seeds.sampling_rng(3, 10).standard_normal(4)
    b = seeds.sampling_rng(3, 10).standard_normal(4)
    c = seeds.sampling_rng(3, 11).standard_normal(4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_run_seeds_are_the_documented_range():
    seeds.check_run_seeds(0)
    seeds.check_run_seeds(seeds.RUN_SEED_MAX)
    seeds.check_run_seeds(1, 10**9)
    for first, count in ((-1, 1), (seeds.RUN_SEED_MAX + 1, 1), (2**64 - 1, 1),
                         (seeds.RUN_SEED_MAX, 2), (1, 0)):
        with pytest.raises(ValueError):
            seeds.check_run_seeds(first, count)
    # the largest seed works end to end: its checkpoint stores it as an int64
    assert np.int64(seeds.RUN_SEED_MAX) == seeds.RUN_SEED_MAX
    assert seeds.candidate_seed(seeds.RUN_SEED_MAX, 0, 0) < 2**32


class RecordingTask(Task):
    """A stochastic toy task that records every (genome row, seed) it is asked to evaluate."""

    def __init__(self) -> None:
        self.nparams = 3
        self.episodes = 2
        self.pepisodes = 3
        self.calls: list[tuple[tuple[float, ...], int, int]] = []

    def initial_genome(self, seed: int) -> np.ndarray:
        return np.zeros(3)

    def evaluate(self, genome, seed, episodes, collect=False):
        self.calls.append((tuple(np.round(genome, 12)), seed, episodes))
        noise = np.random.default_rng(seed).standard_normal()
        return EvalResult(-float(np.sum((genome - 1.0) ** 2)) + 0.01 * noise, 10 * episodes)


def test_mirrored_pairs_share_an_episode_seed_and_tests_use_fixed_seeds(tmp_path):
    exp = load_experiment(str(_ini(tmp_path)))
    task = RecordingTask()
    run = Run(exp, task, 4, tmp_path / "out", SerialEvaluator(task))
    run.generation()
    run.generation()
    evals = [c for c in task.calls if c[2] == 2]
    tests = [c for c in task.calls if c[2] == 1]
    assert len(evals) == 2 * 20 and len(tests) == 2 * 3
    gen0 = evals[:20]
    for k in range(10):
        assert gen0[2 * k][1] == gen0[2 * k + 1][1] == seeds.candidate_seed(4, 0, k)
    assert [c[1] for c in tests[:3]] == [seeds.test_seed(4, t) for t in range(3)]
    assert [c[1] for c in tests[3:]] == [seeds.test_seed(4, t) for t in range(3)]
    # the budget counts evaluation and post-evaluation steps
    assert run.steps == 2 * (20 * 20 + 3 * 10)


# ------------------------------------------------------------------ run files
def test_run_files_formats(tmp_path):
    out = tmp_path / "out"
    proc = run_script("es.py", "-f", str(_ini(tmp_path)), "-s", "1", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    stat = runfiles.load_array(out / "statS1.npy")
    assert stat.dtype == np.float64 and stat.ndim == 1 and stat.size % 6 == 0
    rows = stat.reshape(-1, 6)
    gens = rows.shape[0]
    assert gens == 200  # 4000 steps / 20 evaluations
    assert np.array_equal(rows[:, 0], 20.0 * np.arange(1, gens + 1))
    assert np.all(np.diff(rows[:, 1]) >= 0)           # bestfit never decreases
    assert np.all(rows[:, 1] >= rows[:, 3])            # best ever >= best of generation
    assert np.all(rows[:, 3] >= rows[:, 4])            # best of generation >= mean
    best = runfiles.load_array(out / "bestS1.npy")
    assert best.shape == (8,)
    from environments.functions import rosenbrock
    assert -rosenbrock(best) == pytest.approx(rows[-1, 1], abs=1e-12)
    fit = (out / "S1.fit").read_text()
    assert fit.startswith("Seed 1 (100.0%) gen 200 msteps 0.004000 bestfit ")
    assert fit.rstrip().split()[-2] == "frosen"
    payload = json.loads((out / "runS1.json").read_text())
    assert payload["finished"] is True and payload["generations"] == 200
    assert payload["steps"] == 4000 and payload["variant"] == "OpenAI-ES"
    assert payload["extras"]["frosen"] == pytest.approx(-rows[-1, 2], rel=1e-5)
    assert "Seed 1 (0.5%) gen 1 msteps 0.000020 bestfit" in proc.stdout
    assert "elapsed" in proc.stdout and "eta" in proc.stdout
    assert not list(out.glob("*.tmp"))


def test_same_command_twice_gives_identical_files(tmp_path):
    ini = _ini(tmp_path)
    for name in ("a", "b"):
        proc = run_script("es.py", "-f", str(ini), "-s", "3", "-o", str(tmp_path / name))
        assert proc.returncode == 0, proc.stderr
    a, b = tmp_path / "a", tmp_path / "b"
    for name in ("statS3.npy", "bestS3.npy", "bestgS3.npy", "S3.fit"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_replications_use_consecutive_seeds_and_differ(tmp_path):
    proc = run_script("es.py", "-f", str(_ini(tmp_path)), "-s", "5", "-n", "2", "-o",
                      str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    s5 = (tmp_path / "o" / "statS5.npy").read_bytes()
    s6 = (tmp_path / "o" / "statS6.npy").read_bytes()
    assert s5 != s6


def test_existing_run_is_not_overwritten(tmp_path):
    ini, out = _ini(tmp_path), tmp_path / "o"
    assert run_script("es.py", "-f", str(ini), "-o", str(out)).returncode == 0
    before = _files(out)
    again = run_script("es.py", "-f", str(ini), "-o", str(out))
    assert again.returncode == 0 and "already finished" in again.stdout
    assert _files(out) == before


def test_resume_continues_bit_identically(tmp_path):
    """A run stopped after some generations and resumed equals an uninterrupted run."""
    ini = _ini(tmp_path, budget=0.004, saveeach=0.0)
    full = tmp_path / "full"
    assert run_script("es.py", "-f", str(ini), "-o", str(full)).returncode == 0

    part = tmp_path / "part"
    exp = load_experiment(str(ini))
    task = exp.build_task()
    run = Run(exp, task, 1, part, SerialEvaluator(task))
    stop_after = iter(range(1000))
    run.should_stop = lambda: next(stop_after) >= 70
    summary = run.run()
    assert summary.generations == 71
    assert json.loads((part / "runS1.json").read_text())["finished"] is False
    proc = run_script("es.py", "-f", str(ini), "-o", str(part))
    assert proc.returncode == 2 and "--resume" in proc.stderr
    proc = run_script("es.py", "-f", str(ini), "-o", str(part), "--resume")
    assert proc.returncode == 0, proc.stderr
    assert "resuming at generation 71" in proc.stdout
    assert _files(part) == _files(full)


def test_resume_refuses_a_changed_experiment(tmp_path):
    ini = _ini(tmp_path, saveeach=0.0)
    exp = load_experiment(str(ini))
    task = exp.build_task()
    run = Run(exp, task, 1, tmp_path / "o", SerialEvaluator(task))
    run.should_stop = lambda: True
    run.run()
    changed = _ini(tmp_path, budget=0.004, saveeach=0.0,
                   text=OPENAI.replace("stepsize = 0.05", "stepsize = 0.07"), name="b.ini")
    proc = run_script("es.py", "-f", str(changed), "-o", str(tmp_path / "o"), "--resume")
    assert proc.returncode == 2 and "written with other settings" in proc.stderr
    assert "[ALGO] stepsize 0.05 -> 0.07" in proc.stderr


def test_genome_of_wrong_length_is_refused(tmp_path):
    ini = _ini(tmp_path)
    np.save(tmp_path / "g.npy", np.zeros(5))
    proc = run_script("es.py", "-f", str(ini), "-p", "-g", str(tmp_path / "g.npy"))
    assert proc.returncode == 2
    assert "5 values" in proc.stderr and "needs 8" in proc.stderr


def test_pickled_genome_is_refused(tmp_path):
    ini = _ini(tmp_path)
    np.save(tmp_path / "g.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    proc = run_script("es.py", "-f", str(ini), "-p", "-g", str(tmp_path / "g.npy"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "not a plain numeric" in proc.stderr


def test_post_evaluation_prints_each_episode(tmp_path):
    ini, out = _ini(tmp_path), tmp_path / "o"
    assert run_script("es.py", "-f", str(ini), "-o", str(out)).returncode == 0
    proc = run_script("es.py", "-f", str(ini), "-o", str(out), "-p", "-g", "bestgS1.npy")
    assert proc.returncode == 0, proc.stderr
    assert "episode 0 fitness" in proc.stdout and "Post-evaluation: average fitness" in proc.stdout


def test_atomic_write_leaves_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "x.npy"
    runfiles.save_array(target, np.arange(3.0))
    before = target.read_bytes()

    def boom(*_a, **_k):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError):
        runfiles.save_array(target, np.arange(5.0))
    assert target.read_bytes() == before
    assert not list(tmp_path.glob("*.tmp"))


def test_sigterm_stops_cleanly_and_resume_completes_identically(tmp_path):
    """A cluster's time limit (SIGTERM) saves after the current generation; --resume
    finishes the run with the same files as an uninterrupted run."""
    import signal
    import subprocess
    import sys
    import time


    ini = _ini(tmp_path, budget=0.08)
    full = tmp_path / "full"
    assert run_script("es.py", "-f", str(ini), "-o", str(full), "-q").returncode == 0
    part = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, str(BIN / "es.py"), "-f", str(ini), "-o",
                             str(part)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout is not None
    first = line_after_banner(proc.stdout)  # the first progress line: evolution is running
    assert first.startswith("Seed 1 (")
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "SIGTERM: stopping after this generation" in err and "Traceback" not in err
    payload = json.loads((part / "runS1.json").read_text())
    assert payload["finished"] is False and 0 < payload["steps"] < 80000
    resumed = run_script("es.py", "-f", str(ini), "-o", str(part), "--resume", "-q")
    assert resumed.returncode == 0, resumed.stderr
    assert _files(part) == _files(full)


def test_statinterval_records_every_nth_generation_and_the_last(tmp_path):
    every = _ini(tmp_path, budget=0.001)
    sparse = tmp_path / "sparse.ini"
    sparse.write_text(every.read_text().replace("[ENV]", "statinterval = 7\n[ENV]"))
    for ini, name in ((every, "a"), (sparse, "b")):
        proc = run_script("es.py", "-f", str(ini), "-o", str(tmp_path / name), "-q")
        assert proc.returncode == 0, proc.stderr
    full = runfiles.load_array(tmp_path / "a" / "statS1.npy").reshape(-1, 6)
    thin = runfiles.load_array(tmp_path / "b" / "statS1.npy").reshape(-1, 6)
    assert full.shape[0] == 50
    expected = np.vstack([full[6::7], full[-1:]])
    assert np.array_equal(thin, expected)
    assert (tmp_path / "a" / "S1.fit").read_text() == (tmp_path / "b" / "S1.fit").read_text()


def test_saves_come_at_least_every_n_generations_when_saves_are_slow(tmp_path, monkeypatch):
    """A machine where a save costs far more than 1 % of the time since the last one and
    saveeach is far away: the run still saves every SAVE_EVERY_GENERATIONS generations."""
    from evorobotpy3.runtime import evoalgo

    monkeypatch.setattr(evoalgo, "SAVE_EVERY_GENERATIONS", 7)
    ini = _ini(tmp_path, budget=0.001, saveeach=10**6)
    exp = load_experiment(str(ini))
    task = exp.build_task()
    ticks = {"t": 0.0}

    def clock() -> float:
        ticks["t"] += 1.0  # a second between two looks at the clock
        return ticks["t"]

    run = Run(exp, task, 1, tmp_path / "o", SerialEvaluator(task), clock=clock)
    saved: list[int] = []
    real_save = Run.save

    def slow_save(self, elapsed, finished):
        real_save(self, elapsed, finished)
        saved.append(self.gen)
        ticks["t"] += 1000.0  # each save takes 1000 s

    monkeypatch.setattr(Run, "save", slow_save)
    summary = run.run()
    assert summary.generations == 50
    assert saved == [1, 8, 15, 22, 29, 36, 43, 50]
