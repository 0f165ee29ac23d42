"""Flipping ``algo =`` is enough: every ready file runs under every ES; the options of other
algorithms are accepted, reported and kept out of the settings; what cannot apply is a
one-line error saying whose option it is and what to change."""

from __future__ import annotations

import dataclasses
import re
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import ROOT, run_script

import environments
from evorobotpy3.config import load_experiment, sort_algo_values
from evorobotpy3.options import ConfigError
from evorobotpy3.runtime import runner

READY = sorted(environments.READY_DIR.glob("*.ini")) + sorted(
    (ROOT / "docs" / "results").glob("*/*.ini"))
FLIPS = ("CMA-ES", "sNES", "xNES", "OpenAI-ES")


def flipped(path: Path, algo: str, folder: Path) -> Path:
    """A copy of ``path`` whose [EXP] algo line says ``algo`` (the rest unchanged)."""
    text = path.read_text(encoding="utf-8")
    new, count = re.subn(r"(?m)^algo = .*$", f"algo = {algo}", text, count=1)
    assert count == 1, f"{path} has no algo line"
    target = folder / path.name
    target.write_text(new, encoding="utf-8")
    return target


def test_the_walk_covers_every_ready_file():
    names = {p.name for p in READY}
    assert {"halfcheetah.ini", "hopper.ini", "aggregation.ini", "foraging.ini",
            "rosenbrock.ini", "quickstart.ini", "cartpole.ini", "pendulum.ini",
            "aggregation_reduced.ini", "hopper_reduced.ini"} <= names


def test_every_ready_file_runs_a_generation_under_every_es(tmp_path):
    """Each ready file × CMA-ES, sNES, xNES, OpenAI-ES: the file loads with only its algo
    line changed, and one generation runs (episodes cut to 1 × 20 steps to stay fast).
    A file that asks for restarts (rastrigin.ini) is refused under OpenAI-ES, which has no
    spread to restart by, in one line naming the option."""
    start = time.monotonic()
    for path in READY:
        for algo in FLIPS:
            folder = tmp_path / f"{path.stem}-{algo}"
            folder.mkdir()
            if "restarts = " in path.read_text() and algo == "OpenAI-ES":
                with pytest.raises(ConfigError, match=r"\[ALGO\] restarts: OpenAI-ES cannot"):
                    load_experiment(str(flipped(path, algo, folder)))
                continue
            exp = load_experiment(str(flipped(path, algo, folder)))
            assert exp.algo == algo
            assert not set(exp.unused_opts) & {o.name for o in exp.strategy_cls.options}
            short = {"episodes": 1, "pepisodes": min(1, exp.policy_opts.get("pepisodes", 1)),
                     "maxsteps": 20}
            exp = dataclasses.replace(
                exp.with_algo({"maxmsteps": 1e-6}),
                policy_opts={**exp.policy_opts, **{k: v for k, v in short.items()
                                                    if k in exp.policy_opts}})
            outcome = next(runner.evolve(exp, [1], folder / "run"))
            assert outcome.status == "finished" and outcome.summary.generations == 1, (
                path.name, algo)
    assert time.monotonic() - start < 120


def test_openai_es_honours_samplesize_zero_and_accepts_symmetric(tmp_path):
    from evorobotpy3.strategies.strategy import default_samplesize

    exp = load_experiment(str(flipped(environments.READY_DIR / "halfcheetah.ini", "OpenAI-ES",
                                      tmp_path)))
    assert exp.algo_opts["samplesize"] == 0 and exp.unused_opts == {"symmetric": 1}
    assert exp.strategy_cls.evaluations_per_generation(1656, exp.strategy_opts) == 2 * 26
    assert exp.resolved_strategy_options(1656)["samplesize"] == default_samplesize(1656) == 26
    assert "always evaluates mirrored pairs" in exp.unused_reason("symmetric")
    text = flipped(environments.READY_DIR / "rosenbrock.ini", "OpenAI-ES", tmp_path).read_text()
    zero = tmp_path / "zero.ini"
    zero.write_text(text.replace("symmetric = 1", "symmetric = 0"))
    assert load_experiment(str(zero)).unused_opts == {"symmetric": 0}


ROSEN = """[EXP]
environment = rosenbrock
algo = {algo}
[ALGO]
maxmsteps = {budget}
{extra}
[ENV]
d = 6
"""


def ini(write_ini, algo="CMA-ES", extra="", budget=0.0005, name="exp.ini"):
    return write_ini(ROSEN.format(algo=algo, extra=extra, budget=budget), name)


def test_option_of_another_algorithm_is_accepted_and_kept_out_of_the_settings(write_ini):
    plain = load_experiment(str(ini(write_ini, name="plain.ini")))
    other = load_experiment(str(ini(write_ini, extra="noisestddev = 0.05\nstepsize = 0.1")))
    assert other.unused_opts == {"noisestddev": 0.05, "stepsize": 0.1}
    assert "noisestddev" not in other.algo_opts and "noisestddev" not in other.strategy_opts
    assert other.settings() == plain.settings()
    assert other.fingerprint() == plain.fingerprint()
    assert other.unused_reason("noisestddev") == "an option of OpenAI-ES"
    assert other.sources[("ALGO", "noisestddev")] == "file"
    other.build_strategy(np.zeros(6))  # the strategy never sees the other options


def test_info_reports_options_not_used(write_ini):
    proc = run_script("es.py", "-f", ini(write_ini, extra="noisestddev = 0.05"), "--info")
    assert proc.returncode == 0, proc.stderr
    assert "not used by CMA-ES:" in proc.stdout
    assert re.search(r"noisestddev +0\.05 +\(file; an option of OpenAI-ES\)", proc.stdout)


def test_checkpoint_stays_resumable_when_an_unused_line_is_removed(write_ini, tmp_path):
    with_line = load_experiment(str(ini(write_ini, extra="noisestddev = 0.05",
                                        name="a.ini")))
    first = next(runner.evolve(with_line, [1], tmp_path))
    assert first.status == "finished"
    without = load_experiment(str(ini(write_ini, budget=0.001, name="b.ini")))
    second = next(runner.evolve(without, [1], tmp_path, resume=True))
    assert second.status == "finished" and second.summary.resumed
    assert second.summary.steps > first.summary.steps


@pytest.mark.parametrize("extra, words", [
    ("noisestdev = 0.05", ["[ALGO] noisestdev", "did you mean 'noisestddev'", "accepts:"]),
    ("noisestddev = -1", ["[ALGO] noisestddev", "> 0", "an option of OpenAI-ES",
                          "CMA-ES does not use it"]),
    ("popsize = zero", ["[ALGO] popsize", "integer", "an option of hillclimber"]),
])
def test_bad_names_and_bad_values_of_other_algorithms_are_errors(write_ini, extra, words):
    path = ini(write_ini, extra=extra)
    with pytest.raises(ConfigError) as info:
        load_experiment(str(path))
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"


@pytest.mark.parametrize("line, owners", [("symmetric = 1", "CMA-ES, sNES, xNES"),
                                          ("wdecay = 1", "CMA-ES, sNES, xNES, OpenAI-ES")])
def test_an_option_the_hill_climber_cannot_honour_says_whose_it_is(write_ini, tmp_path, line,
                                                                   owners):
    path = ini(write_ini, algo="hillclimber", extra=line)
    name = line.split()[0]
    proc = run_script("es.py", "-f", path, "-o", tmp_path / "out")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert f"[ALGO] {name}: {line} is an option of {owners}" in lines[0]
    assert f"set {name} = 0 or remove the line" in lines[0]
    assert not (tmp_path / "out").exists()
    zero = ini(write_ini, algo="hillclimber", extra=f"{name} = 0", name="zero.ini")
    assert load_experiment(str(zero)).unused_opts == {name: 0}


def test_one_function_sorts_the_algo_values_of_a_file_and_of_a_variant(write_ini):
    """sort_algo_values sorts a file's [ALGO] lines (texts) and a variant's values (typed)
    alike: the algorithm's own options, the unused ones of other algorithms, the errors."""
    path = write_ini("[EXP]\nenvironment = rosenbrock\nalgo = CMA-ES\n[ALGO]\n"
                     "maxmsteps = 0.01\nsymmetric = 1\nnoisestddev = 0.05\n[ENV]\nd = 3\n")
    exp = load_experiment(str(path))
    sources: dict = {}
    typed = {"maxmsteps": 0.01, "symmetric": 1, "noisestddev": 0.05}
    opts, unused = sort_algo_values(exp.strategy_cls, typed, exp.path, sources)
    assert (opts, unused) == (exp.algo_opts, exp.unused_opts) == (opts, {"noisestddev": 0.05})
    assert {k: v for k, v in sources.items() if k[0] == "ALGO"} == {
        k: v for k, v in exp.sources.items() if k[0] == "ALGO"}
    with pytest.raises(ConfigError, match=r"unknown option \(did you mean 'symmetric'\?\)"):
        sort_algo_values(exp.strategy_cls, {"symetric": 1}, exp.path, {})
    with pytest.raises(ConfigError, match="an option of OpenAI-ES; CMA-ES does not use it"):
        sort_algo_values(exp.strategy_cls, {"noisestddev": -1.0}, exp.path, {})


def test_with_algo_keeps_the_files_values_for_its_algorithm_and_the_loops_for_another():
    exp = load_experiment("rosenbrock.ini", [environments.READY_DIR])
    same = exp.with_algo({"wdecay": 1})
    assert same.algo_opts["symmetric"] == 1 and same.algo_opts["wdecay"] == 1
    assert same.sources[("ALGO", "wdecay")] == "variant"
    assert same.sources[("ALGO", "symmetric")] == "file"
    assert same.with_algo({"wdecay": 0}).settings() == exp.settings()
    other = exp.with_algo({}, algo="OpenAI-ES")
    assert other.unused_opts == {} and other.algo_opts["samplesize"] == 20  # OpenAI-ES's
    assert other.algo_opts["statinterval"] == 10  # the loop's, from the file
    assert other.sources[("ALGO", "statinterval")] == "file"
    assert other.sources[("ALGO", "samplesize")] == "default"
    back = other.with_algo({"symmetric": 1}, algo="CMA-ES")
    assert back.settings() == exp.settings()
    with pytest.raises(ConfigError, match="unknown option"):
        exp.with_algo({"noisestddev": 0.1})  # a variant sets the algorithm's own options
