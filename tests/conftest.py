"""Shared test helpers: paths, and running bin/ scripts as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BIN = ROOT / "bin"

sys.path.insert(0, str(ROOT))

import environments  # noqa: E402,F401  (registers the tasks for every test)


def run_script(script: str, *args: str, cwd: Path | None = None, timeout: float = 600,
               env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``bin/<script>`` with this interpreter; return the completed process."""
    full_env = dict(os.environ)
    full_env.setdefault("OPENBLAS_NUM_THREADS", "1")
    if env:
        full_env.update(env)
    return subprocess.run([sys.executable, str(BIN / script), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=full_env)


@pytest.fixture
def write_ini(tmp_path: Path):
    """Write an .ini text into tmp_path and return its path."""

    def _write(text: str, name: str = "exp.ini") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return _write
