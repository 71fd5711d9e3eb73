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

import importlib

#: Where each public name lives; imported on first use, so that the command line's parsers
#: (which read :mod:`m2p_eval.analysis.settings`) stay light.
_PUBLIC = {
    "Analysis": "outputs",
    "AnalysisSettings": "settings",
    "Reading": "settings",
    "adjust": "corrections",
    "analyze": "pipeline",
    "compare_conditions": "conditions",
    "compare_unpaired": "conditions",
    "mas_table": "comparisons",
    "pair_table": "comparisons",
    "per_piece": "human_vs_generated",
    "power_analysis": "human_vs_generated",
    "strengths": "comparisons",
    "write": "outputs",
}


def __getattr__(name: str):
    if name == "flag_participants":
        from m2p_eval.study.screening import flag_participants

        return flag_participants
    if name in _PUBLIC:
        return getattr(importlib.import_module(f"m2p_eval.analysis.{_PUBLIC[name]}"), name)
    raise AttributeError(f"module 'm2p_eval.analysis' has no attribute {name!r}")


__all__ = [
    "Analysis",
    "AnalysisSettings",
    "Reading",
    "adjust",
    "analyze",
    "compare_conditions",
    "compare_unpaired",
    "example_ratings",
    "flag_participants",
    "mas_table",
    "pair_table",
    "per_piece",
    "power_analysis",
    "strengths",
    "write",
]


def example_ratings():
    """Six participants' ratings of the human and the generated clip of two pieces (made up
    for the examples: piece1's generated motion rated lower by everyone, piece2's alike).

    >>> example_ratings().head(2)
      participant_id   piece  condition  rating
    0             p1  piece1      human       5
    1             p1  piece1  generated       2
    """
    import pandas as pd

    human = {"piece1": [5, 4, 4, 5, 3, 3], "piece2": [3, 4, 2, 5, 3, 4]}
    generated = {"piece1": [2, 3, 1, 2, 2, 1], "piece2": [4, 3, 3, 4, 4, 2]}
    rows = [
        (f"p{k + 1}", piece, condition, ratings[piece][k])
        for k in range(6)
        for piece in ("piece1", "piece2")
        for condition, ratings in (("human", human), ("generated", generated))
    ]
    return pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])
