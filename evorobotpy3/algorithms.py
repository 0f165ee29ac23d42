"""Imports every built-in strategy module so that each registers its ``algo =`` name."""

from . import cmaes, hillclimber, openaies, snes, xnes  # noqa: F401
