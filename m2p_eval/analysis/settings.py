"""The analysis' settings and their choices, as plain data (no SciPy): the command line reads
its defaults and choices here, so they are written once."""

from __future__ import annotations

from dataclasses import dataclass

#: Corrections for multiple comparisons over pieces.
CORRECTIONS = ("none", "holm", "bonferroni", "fdr_bh")
#: The figure's error bars: the paper's SD, or each mean opinion score's 95% interval.
BARS = ("sd", "ci")
#: What the signed-rank test does with equal ratings (zero differences).
ZERO_METHODS = ("wilcox", "pratt", "zsplit")


@dataclass(frozen=True)
class AnalysisSettings:
    alpha: float = 0.05
    correction: str = "none"
    zero_method: str = "wilcox"
    continuity: bool = False
    equivalence_margin: float | None = None
    exclude_flagged: bool = False
    fast_ms: float = 400.0  # a median answer sooner than this after the clip ended is flagged
    min_watched_fraction: float = 0.9
    power: bool = False
    power_difference: float = 0.5
    simulations: int = 1000
    seed: int = 0
    mixed_model: bool = False
    mixed_draws: int = 1000  # NUTS draws a chain, after as many warm-up steps
