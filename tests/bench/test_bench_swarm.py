"""bench/swarm.py --against: its worker protocol and the build of another git ref's xdisc."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import ROOT, load_bench

pytest.importorskip("xdisc.core")


def bench():
    return load_bench("swarm.py")


def test_worker_runs_the_episodes_of_its_own_xdisc():
    from xdisc import Simulator

    b = bench()
    wk = b.Worker(ROOT)
    try:
        params = b.params_of("foraging", "normal")
        answer = wk.ask(cmd="setup", task="foraging", nrobots=10, maxsteps=40,
                        params=params.tolist())
        assert answer["xdisc"] == str((ROOT / "xdisc").resolve())
        run = wk.ask(cmd="run", seed=3)
        assert run["cpu"] >= 0.0 and run["wall"] >= 0.0
        assert run["steps"] == Simulator("foraging", nrobots=10, maxsteps=40).evaluate(
            params, [3])[1]
    finally:
        wk.close()
    assert wk.proc.returncode == 0


def test_modes_side_by_side_measure_both_modes_on_the_same_seeds():
    from xdisc import Simulator

    b = bench()
    r = b.modes_side_by_side("foraging", "normal", episodes=2, maxsteps=30, rounds=2)
    ratio = r["ratio_reference_vs_corrected"]
    assert r["rounds"] == 2 and 0.0 < ratio["min"] <= ratio["median"] <= ratio["max"]
    params = b.params_of("foraging", "normal")
    for mode in ("corrected", "reference"):
        sim = Simulator("foraging", nrobots=10, maxsteps=30, simulation=mode)
        assert r["steps_per_round"][mode] == sim.evaluate(params, [1, 2])[1]


def test_the_worker_runs_the_mode_it_is_asked_for():
    from xdisc import Simulator

    b = bench()
    wk = b.Worker(ROOT)
    try:
        params = b.params_of("foraging", "normal")
        for mode in ("reference", "corrected"):
            wk.ask(cmd="setup", task="foraging", nrobots=10, maxsteps=40,
                   params=params.tolist(), simulation=mode)
            want = Simulator("foraging", nrobots=10, maxsteps=40, simulation=mode)
            assert wk.ask(cmd="run", seed=5)["steps"] == want.evaluate(params, [5])[1]
    finally:
        wk.close()


def test_build_dir_must_be_ours(tmp_path):
    b = bench()
    (tmp_path / "something").write_text("not a build")
    with pytest.raises(ValueError, match="not empty"):
        b.build_ref("HEAD", tmp_path)
    with pytest.raises(ValueError, match="not a commit"):
        b.build_ref("no-such-ref-anywhere", tmp_path / "new")
    assert np.isfinite(b.params_of("aggregation", "normal")).all()


@pytest.fixture
def no_cython(monkeypatch):
    """The bench module, in an environment where Cython cannot be imported."""
    b = bench()
    real = b.importlib.util.find_spec
    monkeypatch.setattr(b.importlib.util, "find_spec",
                        lambda name, *a: None if name == "Cython" else real(name, *a))
    return b


def test_a_failed_build_leaves_a_folder_that_can_be_built_again(tmp_path, no_cython):
    """A build that stopped half-way (here: no Cython) leaves the folder marked as ours, so the
    next run rebuilds there instead of refusing a non-empty folder."""
    b = no_cython
    with pytest.raises(ValueError, match="needs Cython"):
        b.build_ref("HEAD", tmp_path)
    (tmp_path / "xdisc").mkdir()                      # what an interrupted build leaves
    with pytest.raises(ValueError, match="needs Cython"):
        b.build_ref("HEAD", tmp_path)
    assert not (tmp_path / ".xdisc-commit").exists()


def test_a_build_folder_with_only_the_commit_stamp_is_ours(tmp_path, no_cython):
    """Build folders made before the marker existed hold the stamp alone: still accepted."""
    b = no_cython
    (tmp_path / ".xdisc-commit").write_text("0" * 40 + "\n")
    (tmp_path / "xdisc").mkdir()
    with pytest.raises(ValueError, match="needs Cython"):     # past the folder's guard
        b.build_ref("HEAD", tmp_path)
