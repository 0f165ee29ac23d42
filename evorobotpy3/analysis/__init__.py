"""Comparing finished runs: what ``bin/compare.py``, ``plotstat.py`` and ``plotave.py`` use.

* ``results.py`` — reading run folders back: :class:`RunRecord`, :class:`VariantResults`,
  :class:`TaskResults`
* ``stats.py`` — Kruskal–Wallis + Dunn, Mann–Whitney, Spearman (scipy, scikit-posthocs)
* ``tables.py`` — the paper's tables (performance, \\|w\\|, runtime, correlation) as text, CSV,
  LaTeX
* ``plots.py`` — convergence curves, violins, scatter plots (matplotlib)
"""
