"""MPI ranks (``mpiexec -n K python bin/es.py ...``): byte-identical run files for every
algorithm and K, a failing job reported identically on every rank, rank 0 alone printing,
and a SIGTERM that stops every rank after the same generation (no deadlock).

The tests launch ``mpiexec`` as subprocesses (robust: a crash cannot take pytest down),
so they run under plain ``pytest tests/runtime/test_mpi.py``; they skip when mpi4py or mpiexec is
missing.  Run as a script under mpiexec, this file is the driver of the identity runs::

    mpiexec -n 2 python tests/runtime/test_mpi.py OUT_FOLDER
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

_TESTS = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(_TESTS.parent), str(_TESTS)]  # also when mpiexec runs this file

import paralleltasks as pt  # noqa: E402
from helpers import ROOT  # noqa: E402

import environments  # noqa: E402,F401  (registers the tasks)
from evorobotpy3 import seeds  # noqa: E402
from evorobotpy3.config import load_experiment  # noqa: E402
from evorobotpy3.runtime import runner  # noqa: E402
from evorobotpy3.runtime.evaluation import EvaluationError  # noqa: E402

#: (workload, label, [ALGO] values) of every identity run.
CASES = pt.identity_cases()
FAULT_ALGO = {"algo": "CMA-ES", "symmetric": 1}


def _mpiexec() -> str | None:
    beside = Path(sys.executable).parent / "mpiexec"
    return str(beside) if beside.exists() else shutil.which("mpiexec")


MPIEXEC = _mpiexec()
needs_mpi = pytest.mark.skipif(
    MPIEXEC is None or importlib.util.find_spec("mpi4py") is None,
    reason="needs mpi4py and mpiexec (pip install mpich mpi4py)")


def _serial(exp, folder: Path) -> None:
    """The serial reference run, with one BLAS thread like the ranks (and like bin/es.py):
    multi-threaded BLAS may round the strategy's linear algebra differently."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        list(runner.evolve(exp, [1], folder))


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update({"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                "PYTHONPATH": os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])})
    return env


def _launch(ranks: int, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([MPIEXEC, "-n", str(ranks), sys.executable, *args],
                          capture_output=True, text=True, timeout=timeout, env=_env())


# ---------------------------------------------------------------------- the driver
def drive(out: Path) -> None:
    """Every identity case into ``out/<workload>/<label>``, then a planted failure."""
    from evorobotpy3.runtime.mpi import world_comm

    comm = world_comm()
    rank = comm.Get_rank() if comm is not None else 0
    ini_dir = out / f"ini-rank{rank}"  # each rank writes its own input files
    summaries = {}
    for workload, label, opts in CASES:
        exp = load_experiment(str(pt.write_experiment(ini_dir / workload, workload, opts)))
        for outcome in runner.evolve(exp, [1], out / workload / label):
            assert outcome.status == "finished"
            s = outcome.summary
            summaries[f"{workload}/{label}"] = [s.generations, s.steps, s.bestfit.hex(),
                                                s.bestgfit.hex()]
    (out / f"summary-rank{rank}.json").write_text(json.dumps(summaries), encoding="utf-8")
    faulty = load_experiment(str(pt.write_experiment(
        ini_dir / "faulty", "noisy", FAULT_ALGO, fault="raise",
        fault_seed=seeds.candidate_seed(1, 2, 1), marker=ini_dir / "marker")))
    try:
        list(runner.evolve(faulty, [1], out / "faulty"))
        message = "no error"
    except EvaluationError as err:
        message = str(err)
    (out / f"error-rank{rank}.txt").write_text(message, encoding="utf-8")


@pytest.fixture(scope="module")
def mpi_runs(tmp_path_factory):
    """The driver's folders for K = 2 and K = 3 ranks."""
    folders = {}
    for ranks in (2, 3):
        out = tmp_path_factory.mktemp(f"mpi{ranks}")
        done = _launch(ranks, __file__, str(out))
        assert done.returncode == 0, done.stdout + done.stderr
        folders[ranks] = out
    return folders


# ---------------------------------------------------------------------- tests
def test_static_rows_cover_any_batch_exactly_once():
    from evorobotpy3.runtime.mpi import MPIEvaluator

    class FakeComm:
        def __init__(self, rank: int, size: int) -> None:
            self.rank, self.size = rank, size

        def Get_rank(self) -> int:  # noqa: N802  (mpi4py's spelling)
            return self.rank

        def Get_size(self) -> int:  # noqa: N802
            return self.size

    for size in (1, 2, 3, 5, 64):
        evaluators = [MPIEvaluator(None, FakeComm(r, size)) for r in range(size)]
        assert [e.is_root for e in evaluators] == [True] + [False] * (size - 1)
        for n in (0, 1, 2, 7, 26, 52, 53):
            rows = sorted(k for e in evaluators for k in e.rows_of(n))
            assert rows == list(range(n))


def test_not_under_mpi_without_a_launcher(monkeypatch):
    from evorobotpy3.runtime import mpi

    for name in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "PMIX_SIZE",
                 "PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK"):
        monkeypatch.delenv(name, raising=False)
    assert mpi.launched_size() == 1
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "4")
    assert mpi.launched_size() == 4


@pytest.mark.mpi
@needs_mpi
@pytest.mark.parametrize("workload,label,algo_opts", CASES,
                         ids=[f"{w}-{label}" for w, label, _ in CASES])
def test_run_files_identical_on_any_number_of_ranks(mpi_runs, tmp_path, workload, label,
                                                    algo_opts):
    exp = load_experiment(str(pt.write_experiment(tmp_path, workload, algo_opts)))
    _serial(exp, tmp_path / "serial")
    serial = pt.run_file_bytes(tmp_path / "serial")
    assert len(serial) == len(pt.RUN_FILES)
    for ranks, out in mpi_runs.items():
        assert pt.run_file_bytes(out / workload / label) == serial, f"mpiexec -n {ranks}"


@pytest.mark.mpi
@needs_mpi
def test_every_rank_ends_with_the_same_numbers(mpi_runs):
    for ranks, out in mpi_runs.items():
        summaries = [json.loads((out / f"summary-rank{r}.json").read_text())
                     for r in range(ranks)]
        assert len(summaries[0]) == len(CASES)
        assert all(s == summaries[0] for s in summaries), f"mpiexec -n {ranks}"


@pytest.mark.mpi
@needs_mpi
def test_failing_job_raises_the_same_error_on_every_rank(mpi_runs):
    for ranks, out in mpi_runs.items():
        messages = {(out / f"error-rank{r}.txt").read_text() for r in range(ranks)}
        assert len(messages) == 1, messages
        message = messages.pop()
        assert message.startswith("MPI rank ") and "ValueError: planted failure" in message


def _ini(tmp_path: Path, budget: float) -> Path:
    path = tmp_path / "long.ini"
    path.write_text(pt.experiment_text("rosenbrock", {"algo": "CMA-ES", "maxmsteps": budget,
                                                      "saveeach": 0.002}, {"d": 5}))
    return path


@pytest.mark.mpi
@needs_mpi
def test_cli_prints_once_and_sigterm_stops_every_rank(tmp_path):
    for budget in (0.004, 0.016, 0.064):  # a loaded machine may finish before the signal
        folder = tmp_path / f"budget{budget}"
        folder.mkdir()
        ini = _ini(folder, budget)
        serial = folder / "serial"
        done = subprocess.run([sys.executable, str(ROOT / "bin" / "es.py"), "-f", str(ini),
                               "-o", str(serial), "-q"], capture_output=True, text=True,
                              env=_env(), timeout=300)
        assert done.returncode == 0, done.stderr
        out = folder / "mpi"
        command = [MPIEXEC, "-n", "2", sys.executable, str(ROOT / "bin" / "es.py"), "-f",
                   str(ini), "-o", str(out), "-q"]
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=_env())
        deadline = time.monotonic() + 120
        while not (out / "statS1.npy").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)  # a deadlock would time out here
        if proc.returncode != 0:
            break
    else:
        pytest.fail("every run finished before SIGTERM arrived")
    assert proc.returncode == 143, stderr  # 128 + SIGTERM
    assert stdout.count("Seed 1: interrupted") == 1, stdout  # rank 0 only
    assert stderr.count("stopping after this generation") == 1, stderr
    assert stderr.count("interrupted; continue") == 1, stderr
    resumed = subprocess.run(command + ["--resume"], capture_output=True, text=True,
                             env=_env(), timeout=300)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert resumed.stdout.count("Seed 1: resuming at generation") == 1, resumed.stdout
    assert resumed.stdout.count("Seed 1: finished") == 1, resumed.stdout
    assert resumed.stderr == ""
    assert pt.run_file_bytes(out) == pt.run_file_bytes(serial)


@pytest.mark.mpi
@needs_mpi
def test_folder_checks_are_rank_zeros_and_stop_every_rank(tmp_path):
    """Rank 0 alone checks the folder (a slower rank would see rank 0's lock) and a refusal
    stops every rank at once, printed once."""
    ini = _ini(tmp_path, 0.004)
    out = tmp_path / "mpi"
    command = [MPIEXEC, "-n", "2", sys.executable, str(ROOT / "bin" / "es.py"), "-f", str(ini),
               "-o", str(out), "-q"]
    for _ in range(3):  # the race needed a few starts to show
        shutil.rmtree(out, ignore_errors=True)
        first = subprocess.run(command, capture_output=True, text=True, env=_env(), timeout=120)
        assert first.returncode == 0, first.stderr
        assert first.stderr == ""
    other = tmp_path / "other.ini"  # other settings: the folder's seed 1 is not one of its runs
    other.write_text(ini.read_text().replace("algo = CMA-ES", "algo = sNES"))
    refused = subprocess.run([*command[:6], str(other), *command[7:], "-s", "2"],
                             capture_output=True, text=True, env=_env(), timeout=120)
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert refused.stderr.count("es.py: ") == 1, refused.stderr


@pytest.mark.mpi
@needs_mpi
def test_a_save_that_fails_on_rank_zero_stops_every_rank(tmp_path):
    """Rank 0 alone writes the run's files; when a save fails there (here: the output
    folder moved away mid-run), every rank stops with it instead of waiting for rank 0 in
    the next all-gather, and the error is printed once."""
    ini = _ini(tmp_path, 0.5)
    out = tmp_path / "mpi"
    proc = subprocess.Popen([MPIEXEC, "-n", "2", sys.executable, str(ROOT / "bin" / "es.py"),
                             "-f", str(ini), "-o", str(out), "-q"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env())
    deadline = time.monotonic() + 120
    while not (out / "runS1.json").exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.2)  # let the first save end before the folder goes
    out.rename(tmp_path / "moved")
    try:
        _stdout, stderr = proc.communicate(timeout=120)  # a rank left waiting times out here
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("a rank was left waiting after rank 0's save failed")
    assert proc.returncode == 2, stderr
    assert stderr.count("es.py: ") == 1, stderr
    assert "the output folder was removed or moved" in stderr
    assert not out.exists()  # nothing was created in its place


if __name__ == "__main__":
    drive(Path(sys.argv[1]))
