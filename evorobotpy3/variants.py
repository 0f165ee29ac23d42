"""The paper's variant labels, written once: ``CMA-ES``, ``CMA-ES_s``, ``CMA-ES_swd``, …

A label is an ES family (CMA-ES, sNES, xNES) plus an optional suffix naming the two switches
of the paper (§2.4): ``_s`` symmetric sampling, ``_wd`` weight decay, ``_swd`` both.  Any
other algorithm (``OpenAI-ES``, ``hillclimber``) is its own label and belongs to the family
``others``.  The run files, the variant grid (``--variants``) and the analysis all name
variants through these functions.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

__all__ = ["OTHERS", "PAPER_ES", "PAPER_VARIANTS", "SUFFIXES", "base_of", "family_of",
           "parse_label", "suffix_of", "variant_label"]

#: The ES families of the paper, each with the variants <ES>, <ES>_s, <ES>_wd, <ES>_swd.
PAPER_ES: tuple[str, ...] = ("CMA-ES", "sNES", "xNES")

#: Suffix → (symmetric, wdecay) values of ``[ALGO]``.
SUFFIXES: dict[str, tuple[int, int]] = {"": (0, 0), "_s": (1, 0), "_wd": (0, 1),
                                        "_swd": (1, 1)}

#: The paper's 12 variants in its order: every family with each suffix.
PAPER_VARIANTS: tuple[str, ...] = tuple(f"{es}{suffix}" for es in PAPER_ES
                                        for suffix in SUFFIXES)

#: Family of every algorithm that is not one of :data:`PAPER_ES`.
OTHERS = "others"

_LABEL = re.compile(rf"^({'|'.join(map(re.escape, PAPER_ES))})"
                    rf"({'|'.join(re.escape(s) for s in SUFFIXES if s)})?$")


def variant_label(algo: str, algo_opts: Mapping[str, Any]) -> str:
    """The paper's name of a configured variant (``algo`` and its ``symmetric``/``wdecay``)."""
    if algo not in PAPER_ES:
        return algo
    switches = (int(algo_opts.get("symmetric", 0) or 0) == 1,
                int(algo_opts.get("wdecay", 0) or 0) == 1)
    suffix = next(s for s, (sym, wd) in SUFFIXES.items() if (bool(sym), bool(wd)) == switches)
    return algo + suffix


def parse_label(label: str) -> tuple[str, dict[str, int]]:
    """``'CMA-ES_swd'`` → ``('CMA-ES', {'symmetric': 1, 'wdecay': 1})``.

    A label that is not a paper variant is an algorithm name with no overrides.
    """
    match = _LABEL.match(label)
    if not match:
        return label, {}
    symmetric, wdecay = SUFFIXES[match.group(2) or ""]
    return match.group(1), {"symmetric": symmetric, "wdecay": wdecay}


def base_of(label: str) -> str:
    """The algorithm of a label: ``'CMA-ES_swd'`` → ``'CMA-ES'``; other labels are their own."""
    return parse_label(label)[0]


def family_of(label: str) -> str:
    """``'CMA-ES'``, ``'sNES'`` or ``'xNES'`` for the paper's variants, else :data:`OTHERS`."""
    base = base_of(label)
    return base if base in PAPER_ES else OTHERS


def suffix_of(label: str) -> str | None:
    """The suffix of a paper variant (``''``, ``'_s'``, ``'_wd'``, ``'_swd'``), else None."""
    algo, overrides = parse_label(label)
    if algo not in PAPER_ES:
        return None
    switches = (overrides["symmetric"], overrides["wdecay"])
    return next(s for s, values in SUFFIXES.items() if values == switches)
