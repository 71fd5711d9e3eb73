"""Corrections of p-values for multiple comparisons (over pieces, or over pairs of conditions)."""

from __future__ import annotations

import numpy as np

from m2p_eval.analysis.settings import CORRECTIONS


def adjust(p_values: list[float] | np.ndarray, method: str) -> np.ndarray:
    """Adjusted p-values: Holm's step-down (Holm 1979), Bonferroni, or Benjamini-Hochberg's
    false discovery rate (1995), capped at 1, in the order given; as R's ``p.adjust``.

    >>> adjust([0.01, 0.04, 0.03], "holm").tolist()
    [0.03, 0.06, 0.06]
    """
    p = np.asarray(p_values, dtype=float)
    m = p.size
    if method == "none" or m == 0:
        return p.copy()
    if method == "bonferroni":
        return np.minimum(1.0, p * m)
    order = np.argsort(p, kind="stable")
    ranked = p[order]
    if method == "holm":
        stepped = np.maximum.accumulate((m - np.arange(m)) * ranked)
    elif method == "fdr_bh":
        stepped = np.minimum.accumulate((m / np.arange(m, 0, -1)) * ranked[::-1])[::-1]
    else:
        raise ValueError(f"correction must be one of {CORRECTIONS}, not {method!r}")
    adjusted = np.empty(m)
    adjusted[order] = np.minimum(1.0, stepped)
    return adjusted
