"""Shared test helpers: the repository's paths, and running bin/ scripts as a user would.

Importable from every test folder (``tests/`` is on ``sys.path``, see ``conftest.py``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests"
BIN = ROOT / "bin"
CORPUS = TESTS / "corpus"


def run_script(script: str | Path, *args: object, cwd: Path | None = None,
               timeout: float = 600,
               env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``bin/<script>`` (or a script path) with this interpreter; return the process."""
    full_env = dict(os.environ)
    full_env.setdefault("OPENBLAS_NUM_THREADS", "1")
    if env:
        full_env.update(env)
    return subprocess.run([sys.executable, str(BIN / script), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=full_env)
