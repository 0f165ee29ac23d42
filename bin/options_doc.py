#!/usr/bin/env python3
"""Print docs/options.md, the reference of every .ini option, generated from the schema."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import environments  # noqa: E402  (registers the tasks and their [ENV] options)
from evorobotpy3.optionsdoc import render_options_reference  # noqa: E402

if __name__ == "__main__":
    sys.stdout.write(render_options_reference(environments.BUILTIN_TASKS))
