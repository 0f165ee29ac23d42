"""The optional dependencies: each in the setup.py extra that evorobotpy3.extras names, the
core install without the analysis' and the benches' peers, and every bench that lacks one
stopping with one line naming the package and the extra (exit 2)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import ROOT, assert_one_line

from evorobotpy3.extras import OPTIONAL, missing_message


def _setup_keywords() -> dict:
    """The literal keyword arguments of setup() in setup.py (the extras, requirements)."""
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    call = next(node for node in ast.walk(tree) if isinstance(node, ast.Call)
                and getattr(node.func, "id", "") == "setup")
    out = {}
    for keyword in call.keywords:
        try:
            out[keyword.arg] = ast.literal_eval(keyword.value)
        except ValueError:
            continue
    return out


def _name(requirement: str) -> str:
    return requirement.split(">")[0].split("=")[0].split("<")[0].strip().lower()


def test_each_optional_package_is_in_the_extra_named_for_it():
    extras = _setup_keywords()["extras_require"]
    for module, (package, extra) in OPTIONAL.items():
        assert package in {_name(r) for r in extras[extra]}, (module, package, extra)


def test_the_core_install_has_no_peer_and_no_test_tool():
    core = {_name(r) for r in _setup_keywords()["install_requires"]}
    assert not core & {"cma", "pybullet-envs-gymnasium", "scikit-posthocs", "pandas",
                       "pytest", "imageio-ffmpeg", "pygame", "mpi4py"}


def test_missing_message_names_the_package_and_the_extra(monkeypatch):
    assert missing_message("numpy") is None
    for module in ("cma", "pybullet_envs_gymnasium", "mpi4py"):
        monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    line = missing_message("cma", "pybullet_envs_gymnasium", "mpi4py")
    assert line is not None and "\n" not in line
    assert "cma, pybullet-envs-gymnasium, mpi4py" in line
    assert "pip install -e '.[bench,mpi]'" in line


#: bench → the optional module it needs (and so the one a test hides from it)
BENCH_NEEDS = {"cma_vs_pycma.py": "cma", "es_update.py": "cma", "ipop_rastrigin.py": "cma",
               "locomotion_env.py": "pybullet_envs_gymnasium", "parallel.py": "mpi4py"}


def test_every_bench_importing_an_optional_module_is_listed():
    for bench in sorted((ROOT / "bench").glob("*.py")):
        text = bench.read_text(encoding="utf-8")
        for module in OPTIONAL:
            if f"import {module}" in text or f"from {module}" in text:
                assert BENCH_NEEDS.get(bench.name) == module, (bench.name, module)


@pytest.mark.parametrize("bench", sorted(BENCH_NEEDS))
def test_a_bench_without_its_dependency_says_what_to_install(bench):
    module = BENCH_NEEDS[bench]
    hide = (f"import sys, runpy; sys.modules[{module!r}] = None; "
            f"sys.path.insert(0, {str(ROOT / 'bench')!r}); "
            f"sys.argv = [{bench!r}, '--quick']; "
            f"runpy.run_path({str(ROOT / 'bench' / bench)!r}, run_name='__main__')")
    done = subprocess.run([sys.executable, "-c", hide], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    package, extra = OPTIONAL[module]
    assert_one_line(done.returncode, done.stderr, bench, [package, f"pip install -e '.[{extra}]'"])
    assert done.stdout == ""


def test_the_installed_commands_are_named_after_the_project_and_run():
    keywords = _setup_keywords()
    assert "scripts" not in keywords  # no generic es.py, compare.py on PATH
    assert keywords["package_dir"] == {"evorobotpy3_commands": "bin"}
    source = (ROOT / "setup.py").read_text(encoding="utf-8")
    assert 'f"evorobotpy3-{name} = evorobotpy3_commands.{name}:console"' in source
    for name in ("es", "compare", "plotstat", "plotave", "transfer"):
        assert "\ndef console() -> int:" in (ROOT / "bin" / f"{name}.py").read_text()
    installed = Path(sys.executable).parent / "evorobotpy3-es"
    if installed.exists():  # the environment was installed with this setup.py
        done = subprocess.run([str(installed), "--version"], capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0 and done.stdout.startswith("evorobotpy3 "), done.stderr
    else:  # run the entry point as the installed wrapper would
        done = subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, "
                               f"{str(ROOT / 'bin')!r}); import es; sys.argv = "
                               "['evorobotpy3-es', '--version']; sys.exit(es.console())"],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0 and done.stdout.startswith("evorobotpy3 "), done.stderr
