"""Restarts with an increasing population (IPOP, ``[ALGO] restarts``): the rule, the loop
that applies it, its checkpoint and its refusals; the Rastrigin task it is evaluated on."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from environments.functions import rastrigin_rows
from evorobotpy3 import seeds
from evorobotpy3.config import load_experiment
from evorobotpy3.options import ConfigError
from evorobotpy3.runtime import runfiles
from evorobotpy3.runtime.evaluation import SerialEvaluator
from evorobotpy3.runtime.evoalgo import Run
from evorobotpy3.runtime.restarts import MAX_CONDITION, RestartRule

INI = """
[EXP]
environment = rastrigin
algo = {algo}
[ALGO]
maxmsteps = {budget}
sigma0 = 2
{restarts}
[ENV]
d = 4
"""

FILES = ("statS1.npy", "bestS1.npy", "bestgS1.npy", "S1.fit")


def _exp(tmp_path: Path, algo: str = "CMA-ES", budget: float = 0.03,
         restarts: str = "restarts = 4", name: str = "r.ini"):
    path = tmp_path / name
    path.write_text(INI.format(algo=algo, budget=budget, restarts=restarts), encoding="utf-8")
    return load_experiment(str(path))


def _run(exp, folder: Path, stop_after: int | None = None, resume: bool = False) -> Run:
    task = exp.build_task()
    run = Run(exp, task, 1, folder, SerialEvaluator(task))
    if resume:
        run.load_checkpoint()
    if stop_after is not None:
        run.should_stop = lambda: run.gen >= stop_after
    run.run()
    return run


def _files(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in FILES}


# ------------------------------------------------------------------ the rule
def test_the_rule_doubles_the_population_and_looks_back_as_auger_and_hansen():
    rule = RestartRule(restarts=9)
    assert [rule.population(10, r) for r in range(4)] == [10, 20, 40, 80]
    assert RestartRule(restarts=2, popfactor=1.5).population(10, 2) == 22
    assert rule.window(10, 10) == 40 and rule.window(10, 7) == 10 + 43


def test_tolfun_needs_a_full_window_of_equal_best_fitnesses():
    rule = RestartRule(restarts=1, tolfun=1e-12)
    flat = np.full(40, -3.0)
    spread = {"spread": 1.0}
    assert rule.reasons(flat[:39], np.full(10, -3.0), spread, 1.0, 40) == []
    assert rule.reasons(flat, np.full(10, -3.0), spread, 1.0, 40) == ["tolfun"]
    # one candidate of the latest generation outside the range: not converged
    latest = np.full(10, -3.0)
    latest[4] = -3.1
    assert rule.reasons(flat, latest, spread, 1.0, 40) == []
    # invalid candidates (-inf) do not count
    latest[4] = -np.inf
    assert rule.reasons(flat, latest, spread, 1.0, 40) == ["tolfun"]


def test_tolx_and_the_condition_limit():
    rule = RestartRule(restarts=1, tolx=1e-12)
    history = np.arange(5.0)
    assert rule.reasons(history, history, {"spread": 1.9e-12}, 2.0, 40) == ["tolx"]
    assert rule.reasons(history, history, {"spread": 2.1e-12}, 2.0, 40) == []
    assert rule.reasons(history, history, {"spread": 1.0, "condition": 2 * MAX_CONDITION},
                        2.0, 40) == ["condition"]


@pytest.mark.parametrize("algo", ["CMA-ES", "sNES", "xNES"])
def test_each_search_starts_at_its_spread_sigma0_and_contracts(algo):
    from evorobotpy3.registry import get_strategy
    es = get_strategy(algo)(np.full(6, 3.0), {"sigma0": 0.7})
    assert es.convergence()["spread"] == pytest.approx(0.7)
    for gen in range(300):
        X = es.ask(np.random.default_rng(gen))
        es.tell(-np.einsum("ij,ij->i", X, X))
    assert es.convergence()["spread"] < 1e-3


# ------------------------------------------------------------------ the loop
def test_ipop_restarts_from_new_genomes_with_doubled_populations(tmp_path):
    exp = _exp(tmp_path)
    run = _run(exp, tmp_path / "o")
    record = json.loads((tmp_path / "o" / "runS1.json").read_text())
    restarts = record["restarts"]
    assert len(restarts) >= 2, restarts
    lam0 = 4 + int(np.floor(3 * np.log(4)))
    assert [r["samplesize"] for r in restarts] == [lam0 * 2 ** k
                                                   for k in range(1, len(restarts) + 1)]
    gens = [r["after_generation"] for r in restarts]
    assert gens == sorted(gens) and len(set(gens)) == len(gens)
    # the last search is the last restart's: its population, its own initial genome
    last = len(restarts)
    assert run.strategy.lam == lam0 * 2 ** last
    assert record["options_resolved"]["samplesize"] == lam0 * 2 ** last
    x0 = exp.build_task().initial_genome(seeds.restart_seed(1, last))
    assert np.array_equal(run.strategy.x0, x0)
    assert np.all(np.abs(x0) <= 5.0)


@pytest.mark.parametrize("algo", ["sNES", "xNES"])
def test_the_natural_es_restart_too(tmp_path, algo):
    exp = _exp(tmp_path, algo=algo, restarts="restarts = 3\nrates = textbook")
    run = _run(exp, tmp_path / "o")
    assert len(run.restart_gens) >= 1
    assert run.strategy.lam == 8 * 2 ** len(run.restart_gens)   # λ0 = 4 + ⌊3 ln 4⌋


def test_ipop_finds_the_rastrigin_optimum_where_one_search_does_not(tmp_path):
    plain = _run(_exp(tmp_path, budget=0.05, restarts="restarts = 0", name="p.ini"),
                 tmp_path / "plain")
    ipop = _run(_exp(tmp_path, budget=0.05, restarts="restarts = 9"), tmp_path / "ipop")
    assert -plain.bestfit > 0.5          # a local minimum
    assert -ipop.bestfit < 1e-8


def test_a_run_interrupted_after_restarts_resumes_bit_identically(tmp_path):
    exp = _exp(tmp_path)
    whole = _run(exp, tmp_path / "whole")
    first = whole.restart_gens[0]
    part = tmp_path / "part"
    # stop once inside the second search, then resume: the same files
    _run(exp, part, stop_after=first + 7)
    with np.load(part / "checkpointS1.npz", allow_pickle=False) as data:
        assert list(data["restart_gens"]) == [first]
        assert data["restart_history"].size == 7
    _run(exp, part, resume=True)
    assert _files(part) == _files(tmp_path / "whole")
    assert (json.loads((part / "runS1.json").read_text())["restarts"]
            == json.loads((tmp_path / "whole" / "runS1.json").read_text())["restarts"])


def test_without_restarts_the_files_and_the_checkpoint_are_those_of_before(tmp_path):
    given = _run(_exp(tmp_path, restarts="restarts = 0\ntolfun = 1e-12", name="z.ini"),
                 tmp_path / "given")
    omitted = _run(_exp(tmp_path, restarts=""), tmp_path / "omitted")
    assert _files(tmp_path / "given") == _files(tmp_path / "omitted")
    assert given.exp.fingerprint() == omitted.exp.fingerprint()
    with np.load(tmp_path / "omitted" / "checkpointS1.npz", allow_pickle=False) as data:
        assert "restart_gens" not in data.files and "restart_history" not in data.files
    assert "restarts" not in json.loads((tmp_path / "omitted" / "runS1.json").read_text())


@pytest.mark.parametrize("algo", ["hillclimber", "OpenAI-ES"])
def test_strategies_without_a_spread_refuse_restarts_naming_the_option(tmp_path, algo):
    with pytest.raises(ConfigError) as err:
        _exp(tmp_path, algo=algo, restarts="restarts = 1")
    text = str(err.value)
    assert "[ALGO] restarts" in text and "CMA-ES, sNES and xNES" in text and "r.ini" in text
    # the variant grid refuses it before any run, like the file
    exp = _exp(tmp_path)
    with pytest.raises(ConfigError, match=rf"\[ALGO\] restarts: {algo} cannot"):
        exp.with_algo({}, algo)


def test_a_strategy_of_a_hand_built_experiment_is_checked_by_the_loop(tmp_path):
    import dataclasses

    from evorobotpy3.registry import get_strategy

    exp = _exp(tmp_path)
    hill = dataclasses.replace(exp, algo="hillclimber", strategy_cls=get_strategy("hillclimber"),
                               algo_opts={**exp.algo_opts, "symmetric": 0})
    hill = dataclasses.replace(hill, algo_opts={k: v for k, v in hill.algo_opts.items()
                                                if k in {"maxmsteps", "statinterval",
                                                         "saveeach", "restarts", "popfactor",
                                                         "tolfun", "tolx"}})
    with pytest.raises(ConfigError, match="restarts"):
        Run(hill, hill.build_task(), 1, tmp_path / "o", SerialEvaluator(hill.build_task()))


@pytest.mark.parametrize("restarts", [40, 5000])
def test_the_memory_of_the_last_restart_is_checked_before_the_run(tmp_path, restarts):
    exp = _exp(tmp_path, restarts=f"restarts = {restarts}")
    with pytest.raises(ConfigError) as err:
        Run(exp, exp.build_task(), 1, tmp_path / "o", SerialEvaluator(exp.build_task()))
    assert "restarts" in str(err.value) and "samplesize" in str(err.value)


def test_the_disk_estimate_counts_the_last_restarts_state(tmp_path):
    folder = tmp_path / "o"
    none = Run(_exp(tmp_path, restarts="", name="n.ini"), _exp(tmp_path).build_task(), 1,
               folder, SerialEvaluator(_exp(tmp_path).build_task()))
    exp = _exp(tmp_path, restarts="restarts = 6")
    six = Run(exp, exp.build_task(), 1, folder, SerialEvaluator(exp.build_task()))
    lam_last = 8 * 2 ** 6
    # CMA-ES keeps two λ × d arrays (directions and steps), and the estimate doubles state
    assert six.estimated_file_bytes() - none.estimated_file_bytes() >= 2 * 2 * 8 * (
        lam_last - 8) * 4


def test_a_checkpoint_with_impossible_restarts_is_refused_naming_the_member(tmp_path):
    exp = _exp(tmp_path)
    folder = tmp_path / "o"
    whole = _run(exp, folder)
    assert len(whole.restart_gens) >= 2
    path = folder / "checkpointS1.npz"
    arrays = dict(runfiles.load_checkpoint(path))
    arrays["restart_gens"] = arrays["restart_gens"][::-1].copy()
    runfiles.save_checkpoint(path, arrays)
    task = exp.build_task()
    run = Run(exp, task, 1, folder, SerialEvaluator(task))
    with pytest.raises(ValueError, match="restart_gens"):
        run.load_checkpoint()


def test_rastrigin_is_zero_at_the_origin_and_positive_elsewhere():
    X = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, -0.5, 2.0]])
    values = rastrigin_rows(X)
    assert values[0] == 0.0
    assert values[1] == pytest.approx(1.0)
    assert np.all(values[1:] > 0)
