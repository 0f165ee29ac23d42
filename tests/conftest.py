"""Test configuration: the repository and ``tests/`` on ``sys.path``, the tasks registered,
and the fixtures shared by every test folder."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

_TESTS = Path(__file__).resolve().parent
sys.path[:0] = [str(_TESTS.parent), str(_TESTS)]

import environments  # noqa: E402,F401  (registers the tasks for every test)


@pytest.fixture
def write_ini(tmp_path: Path):
    """Write an .ini text into tmp_path and return its path."""

    def _write(text: str, name: str = "exp.ini") -> Path:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return _write
