"""Our environments the Gymnasium way: ``gym.make("environments:evorobotpy3/…")`` in a fresh
interpreter, ``check_env`` on the swarm ids, and a framework that never imports them."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import ROOT

import environments  # noqa: F401  (registers the ids)

SWARM_IDS = ("evorobotpy3/SwarmAggregation-v0", "evorobotpy3/SwarmForaging-v0")


def fresh_python(code: str, cwd) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env={"PYTHONPATH": str(ROOT),
                                                       "PATH": "/usr/bin:/bin"})


def test_module_colon_id_makes_our_envs_without_an_import(tmp_path):
    code = ("import gymnasium as gym\n"
            "for i in ('HopperBulletEnv-v5', 'HalfCheetahBulletEnv-v0', 'SwarmForaging-v0'):\n"
            "    env = gym.make('environments:evorobotpy3/' + i)\n"
            "    obs, _ = env.reset(seed=1)\n"
            "    print(env.spec.id, obs.shape)\n"
            "    env.close()\n")
    done = fresh_python(code, tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:3] == ["evorobotpy3/HopperBulletEnv-v5 (15,)",
                                           "evorobotpy3/HalfCheetahBulletEnv-v0 (26,)",
                                           "evorobotpy3/SwarmForaging-v0 (10, 16)"]


def test_the_framework_never_imports_environments(tmp_path):
    code = ("import sys, evorobotpy3, evorobotpy3.runtime.runner, evorobotpy3.optionsdoc\n"
            "assert 'environments' not in sys.modules, 'environments imported'\n")
    done = fresh_python(code, tmp_path)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("env_id", SWARM_IDS)
def test_check_env_passes_on_the_swarm_ids(env_id, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    env = gymnasium.make(env_id)
    check_env(env.unwrapped)
    env.close()
