"""The variant grid: one command runs variants × seeds into one folder per variant."""

from __future__ import annotations

import json

import pytest
from helpers import run_script

from evorobotpy3.config import load_experiment
from evorobotpy3.options import ConfigError
from evorobotpy3.runtime.runner import PAPER_VARIANTS, parse_variants

GRID = """
[EXP]
environment = rosenbrock
algo = CMA-ES
[ALGO]
maxmsteps = 0.0006
sigma0 = 0.3
[ENV]
d = 5
"""


def test_paper_variants_are_the_twelve():
    assert len(PAPER_VARIANTS) == 12
    assert PAPER_VARIANTS[:4] == ("CMA-ES", "CMA-ES_s", "CMA-ES_wd", "CMA-ES_swd")


def test_parse_variants_sets_symmetric_and_wdecay(write_ini):
    exp = load_experiment(str(write_ini(GRID)))
    grid = dict(parse_variants("all", exp))
    assert set(grid) == set(PAPER_VARIANTS)
    swd = grid["CMA-ES_swd"]
    assert swd.algo_opts["symmetric"] == 1 and swd.algo_opts["wdecay"] == 1
    assert swd.algo_opts["sigma0"] == 0.3          # the file's value for the same algorithm
    assert grid["sNES"].algo_opts["maxmsteps"] == pytest.approx(0.0006)  # loop options carry
    assert grid["xNES_s"].sources[("ALGO", "symmetric")] == "variant"
    hc = dict(parse_variants("hillclimber", exp))["hillclimber"]
    assert hc.algo == "hillclimber" and "sigma0" not in hc.algo_opts


def test_variants_of_other_algorithms_ignore_the_files_unused_options(write_ini):
    """Only the loop's options carry over to another algorithm, also those the file gave
    for that algorithm while it was not used."""
    text = GRID.replace("sigma0 = 0.3", "sigma0 = 0.3\nnoisestddev = 0.05")
    exp = load_experiment(str(write_ini(text)))
    assert exp.unused_opts == {"noisestddev": 0.05}
    openai = dict(parse_variants("OpenAI-ES", exp))["OpenAI-ES"]
    assert openai.algo_opts["noisestddev"] == 0.02 and openai.unused_opts == {}
    assert dict(parse_variants("CMA-ES_s", exp))["CMA-ES_s"].unused_opts == exp.unused_opts


def test_parse_variants_rejects_unknown_labels(write_ini):
    exp = load_experiment(str(write_ini(GRID)))
    with pytest.raises(ConfigError, match="unknown algorithm 'CMA-ES_x'"):
        parse_variants("CMA-ES_x", exp)


def test_grid_runs_every_variant_and_skips_finished_runs(write_ini, tmp_path):
    ini = write_ini(GRID)
    out = tmp_path / "results"
    args = ("-f", str(ini), "--variants", "CMA-ES,CMA-ES_s,sNES_swd,hillclimber", "-s", "1",
            "-n", "2", "-o", str(out), "-q")
    proc = run_script("es.py", *args)
    assert proc.returncode == 0, proc.stderr
    for label in ("CMA-ES", "CMA-ES_s", "sNES_swd", "hillclimber"):
        folder = out / label
        for seed in (1, 2):
            payload = json.loads((folder / f"runS{seed}.json").read_text())
            assert payload["variant"] == label and payload["finished"] is True
            assert payload["wall_time"] >= 0
        resolved = load_experiment(str(folder / "experiment.ini"))
        assert resolved.algo == payload["algo"]
    assert json.loads((out / "sNES_swd" / "runS1.json").read_text())["options"]["wdecay"] == 1
    before = (out / "CMA-ES_s" / "statS2.npy").read_bytes()
    again = run_script("es.py", *args)
    assert again.returncode == 0
    assert again.stdout.count("already finished") == 8
    assert (out / "CMA-ES_s" / "statS2.npy").read_bytes() == before
