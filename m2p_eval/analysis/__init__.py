"""Statistics, figures and reports of a perception study, as a library.

>>> from m2p_eval.analysis import analyze, example_ratings, write
>>> result = analyze(example_ratings())
>>> result.summary
'no significant difference for 1 of 2 pieces (p >= 0.05)'

:func:`analyze` takes the ratings (a DataFrame, or the survey's results.csv) and
:class:`AnalysisSettings`, and returns an :class:`Analysis` (tables, figures, report);
:func:`write` writes it into a folder, as ``m2p-eval analyze`` does. The tests of each design
are importable too; each returns a DataFrame with the columns its docstring names.
"""

from __future__ import annotations

import pandas as pd

from m2p_eval.analysis.analyze import analyze
from m2p_eval.analysis.comparisons import mas_table, pair_table, strengths
from m2p_eval.analysis.conditions import compare_conditions, compare_unpaired
from m2p_eval.analysis.corrections import adjust
from m2p_eval.analysis.human_vs_generated import per_piece, power_analysis
from m2p_eval.analysis.outputs import Analysis, write
from m2p_eval.analysis.settings import AnalysisSettings, Reading
from m2p_eval.analysis.signed_rank import signed_rank

__all__ = [
    "Analysis",
    "AnalysisSettings",
    "Reading",
    "adjust",
    "analyze",
    "compare_conditions",
    "compare_unpaired",
    "example_ratings",
    "mas_table",
    "pair_table",
    "per_piece",
    "power_analysis",
    "signed_rank",
    "strengths",
    "write",
]


def example_ratings() -> pd.DataFrame:
    """Six participants' ratings of the human and the generated clip of two pieces (made up
    for the examples: piece1's generated motion rated lower by everyone, piece2's alike).

    >>> example_ratings().head(2)
      participant_id   piece  condition  rating
    0             p1  piece1      human       5
    1             p1  piece1  generated       2
    """
    human = {"piece1": [5, 4, 4, 5, 3, 3], "piece2": [3, 4, 2, 5, 3, 4]}
    generated = {"piece1": [2, 3, 1, 2, 2, 1], "piece2": [4, 3, 3, 4, 4, 2]}
    rows = [
        (f"p{k + 1}", piece, condition, ratings[piece][k])
        for k in range(6)
        for piece in ("piece1", "piece2")
        for condition, ratings in (("human", human), ("generated", generated))
    ]
    return pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])
