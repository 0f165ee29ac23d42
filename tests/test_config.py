"""The .ini schema: valid files resolve, malformed files give one located line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import ROOT, run_script

import environments
from evorobotpy3.config import load_experiment
from evorobotpy3.options import ConfigError

GOOD = """
[EXP]
environment = rosenbrock
algo = OpenAI-ES
[ALGO]
maxmsteps = 0.01
samplesize = 5
[ENV]
d = 10
"""


def test_valid_file_resolves_values_and_sources(write_ini):
    exp = load_experiment(str(write_ini(GOOD)))
    assert exp.environment == "rosenbrock" and exp.algo == "OpenAI-ES"
    assert exp.algo_opts["samplesize"] == 5 and exp.algo_opts["noisestddev"] == 0.02
    assert exp.algo_opts["maxmsteps"] == pytest.approx(0.01)
    assert exp.sources[("ALGO", "samplesize")] == "file"
    assert exp.sources[("ALGO", "noisestddev")] == "default"
    assert exp.env_opts == {"d": 10}


def test_ready_experiment_found_by_name():
    exp = load_experiment("rosenbrock.ini", [environments.READY_DIR])
    assert Path(exp.path) == environments.READY_DIR / "rosenbrock.ini"
    exp2 = load_experiment("rosenbrock", [environments.READY_DIR])
    assert exp2.path == exp.path


# Each malformed file, and words its one-line error must contain (file, section, option,
# what is allowed).
MALFORMED = {
    "unknown_section": ("[EXP]\nenvironment = rosenbrock\n[ALOG]\nmaxmsteps = 1\n",
                        ["[ALOG]", "did you mean 'ALGO'", "allowed"]),
    "unknown_option": ("[EXP]\nenvironment = rosenbrock\nalgo = OpenAI-ES\n[ALGO]\n"
                       "noisestdev = 0.1\n",
                       ["[ALGO]", "noisestdev", "did you mean 'noisestddev'"]),
    "wrong_type_int": ("[EXP]\nenvironment = rosenbrock\n[ALGO]\nsamplesize = ten\n",
                       ["[ALGO]", "samplesize", "integer", "'ten'"]),
    "wrong_type_float": ("[EXP]\nenvironment = rosenbrock\n[ALGO]\nmaxmsteps = lots\n",
                         ["[ALGO]", "maxmsteps", "number", "'lots'"]),
    "out_of_range": ("[EXP]\nenvironment = rosenbrock\n[ALGO]\nnoisestddev = -0.5\n",
                     ["[ALGO]", "noisestddev", "> 0"]),
    "choice": ("[EXP]\nenvironment = rosenbrock\n[ALGO]\nwdecay = 2\n",
               ["[ALGO]", "wdecay", "one of 0, 1"]),
    "missing_environment": ("[EXP]\nalgo = OpenAI-ES\n", ["[EXP]", "environment", "missing"]),
    "unknown_environment": ("[EXP]\nenvironment = rosenbrok\n",
                            ["[EXP]", "environment", "did you mean 'rosenbrock'"]),
    "unknown_algo": ("[EXP]\nenvironment = rosenbrock\nalgo = CMAES\n",
                     ["[EXP]", "algo", "allowed", "OpenAI-ES"]),
    "no_section_header": ("environment = rosenbrock\n", ["line 1", "SECTION"]),
    "duplicate_option": ("[EXP]\nenvironment = rosenbrock\nenvironment = rosenbrock\n",
                         ["[EXP]", "environment", "twice"]),
    "bad_line": ("[EXP]\nenvironment = rosenbrock\nthis is not an option\n",
                 ["line 3", "name = value"]),
    "env_option_unknown": ("[EXP]\nenvironment = rosenbrock\n[ENV]\ndim = 5\n",
                           ["[ENV]", "dim", "accepts: d"]),
    "env_option_range": ("[EXP]\nenvironment = rosenbrock\n[ENV]\nd = 1\n",
                         ["[ENV]", "d", ">= 2"]),
    "policy_for_rosenbrock": ("[EXP]\nenvironment = rosenbrock\n[POLICY]\nnhiddens = 5\n",
                              ["[POLICY]", "nhiddens", "takes no [POLICY] options"]),
    "nan_value": ("[EXP]\nenvironment = rosenbrock\n[ALGO]\nmaxmsteps = nan\n",
                  ["[ALGO]", "maxmsteps", "finite"]),
    "zero_budget": ("[EXP]\nenvironment = rosenbrock\n[ALGO]\nmaxmsteps = 0\n",
                    ["[ALGO]", "maxmsteps", "> 0"]),
    "hillclimber_rate": ("[EXP]\nenvironment = rosenbrock\nalgo = hillclimber\n[ALGO]\n"
                         "mutrate = 1.5\n", ["[ALGO]", "mutrate", "in (0, 1]"]),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_file_raises_located_error(case, write_ini):
    text, words = MALFORMED[case]
    path = write_ini(text, f"{case}.ini")
    with pytest.raises(ConfigError) as info:
        load_experiment(str(path))
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message, f"{word!r} not in {message!r}"
    assert "\n" not in message


def test_missing_file_suggests_ready_experiments():
    with pytest.raises(ConfigError) as info:
        load_experiment("rosenbrok.ini", [environments.READY_DIR])
    assert "rosenbrok.ini" in str(info.value)
    assert "did you mean 'rosenbrock.ini'" in str(info.value)


@pytest.mark.parametrize("case", ["unknown_option", "out_of_range", "missing_environment"])
def test_cli_prints_one_line_and_exits_2(case, write_ini, tmp_path):
    path = write_ini(MALFORMED[case][0], f"{case}.ini")
    proc = run_script("es.py", "-f", str(path), "-o", str(tmp_path / "out"))
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("es.py: ") and str(path) in lines[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_cli_missing_file(tmp_path):
    proc = run_script("es.py", "-f", str(tmp_path / "nope.ini"))
    assert proc.returncode == 2 and "no such experiment file" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_info_reports_every_option_and_source(write_ini):
    proc = run_script("es.py", "-f", str(write_ini(GOOD)), "--info")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "parameters   10" in out
    assert "OpenAI-ES" in out
    assert "samplesize           5              (file)" in out
    assert "noisestddev          0.02           (default)" in out
    assert "10 per generation" in out
    assert "budget       10000 environment steps" in out


def test_options_reference_is_in_sync():
    from evorobotpy3.optionsdoc import render_options_reference

    committed = (ROOT / "docs" / "options.md").read_text(encoding="utf-8")
    assert committed == render_options_reference(environments.BUILTIN_TASKS), (
        "docs/options.md is stale: run python bin/options_doc.py > docs/options.md")


@pytest.mark.parametrize("algo", ["CMA-ES", "sNES", "xNES", "OpenAI-ES", "hillclimber"])
def test_written_experiment_ini_reloads_to_the_same_settings(algo, write_ini, tmp_path):
    """A result folder's experiment.ini (every resolved value, mixed-case names such as
    xNES's eta_B included) loads back to the same experiment."""
    from evorobotpy3.runtime.runner import write_experiment_ini

    exp = load_experiment(str(write_ini(f"[EXP]\nenvironment = rosenbrock\nalgo = {algo}\n")))
    written = write_experiment_ini(exp, tmp_path / "out")
    again = load_experiment(str(written))
    assert again.settings() == exp.settings() and again.algo_opts == exp.algo_opts


def test_an_option_at_its_legacy_value_leaves_the_fingerprint_unchanged(write_ini):
    """An option added after runs were made, at the value the older code behaved as, is
    not part of the settings: the runs begun before it keep their fingerprint."""
    import dataclasses

    from evorobotpy3.options import Option

    text = "[EXP]\nenvironment = rosenbrock\nalgo = CMA-ES\n[ENV]\nd = 5\n"
    exp = load_experiment(str(write_ini(text)))
    before = exp.fingerprint()
    newer = Option("newer", str, "paper", "an option added later", choices=("paper", "old"),
                   legacy="old")
    spec = dataclasses.replace(exp.task_spec, env_options=(*exp.task_spec.env_options, newer))
    old = dataclasses.replace(exp, task_spec=spec, env_opts={**exp.env_opts, "newer": "old"})
    new = dataclasses.replace(old, env_opts={**exp.env_opts, "newer": "paper"})
    assert old.fingerprint() == before and "[ENV] newer" not in old.settings()
    assert new.fingerprint() != before and new.settings()["[ENV] newer"] == "paper"


def test_a_task_whose_numbers_changed_carries_its_revision_in_the_fingerprint(write_ini):
    """The locomotion envs' numbers changed after their first release (revision 1: the
    contact cache emptied at reset), so their settings name it; rosenbrock's do not."""
    from evorobotpy3.options import settings_change

    loco = load_experiment(str(ROOT / "environments" / "hopper.ini"))
    assert loco.settings()["[EXP] task revision"] == 1
    assert loco.task_spec.revision == 1
    rosen = load_experiment(str(write_ini("[EXP]\nenvironment = rosenbrock\nalgo = CMA-ES\n")))
    assert "[EXP] task revision" not in rosen.settings()
    before = {k: v for k, v in loco.settings().items() if k != "[EXP] task revision"}
    message = settings_change(before, loco.settings())
    assert "[EXP] task revision absent -> 1" in message and "numbers changed" in message


def test_active_cmaes_carries_its_revision_and_the_paper_cmaes_none(write_ini):
    """Active CMA-ES's c_σ changed after its first release (revision 1): its settings name
    it, so a checkpoint of the earlier rule is refused with the reason; active = 0 (the
    paper's algorithm) and the other strategies keep the fingerprint they always had."""
    from evorobotpy3.options import settings_change

    base = "[EXP]\nenvironment = rosenbrock\nalgo = {algo}\n[ALGO]\n{extra}"
    active = load_experiment(str(write_ini(base.format(algo="CMA-ES", extra="active = 1\n"))))
    paper = load_experiment(str(write_ini(base.format(algo="CMA-ES", extra=""))))
    snes = load_experiment(str(write_ini(base.format(algo="sNES", extra=""))))
    assert active.settings()["[ALGO] revision"] == 1
    assert "[ALGO] revision" not in paper.settings() and "[ALGO] revision" not in snes.settings()
    before = {k: v for k, v in active.settings().items() if k != "[ALGO] revision"}
    message = settings_change(before, active.settings())
    assert "[ALGO] revision absent -> 1" in message
    assert "algorithm's numbers for these options changed" in message


def test_every_option_that_cannot_apply_to_a_flipped_algorithm_is_named_at_once(tmp_path):
    """Flipping hopper.ini to the hill climber names symmetric and wdecay in one line."""
    text = (ROOT / "environments" / "hopper.ini").read_text(encoding="utf-8")
    text = "\n".join("algo = hillclimber" if line.startswith("algo =") else line
                     for line in text.splitlines())
    ini = tmp_path / "flip.ini"
    ini.write_text(text.replace("wdecay = 0", "wdecay = 1") + "\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_experiment(str(ini))
    message = str(info.value)
    assert "2 options cannot apply to hillclimber" in message and "\n" not in message
    assert "symmetric = 1" in message and "wdecay = 1" in message
    assert info.value.section == "ALGO" and info.value.option == "symmetric, wdecay"
