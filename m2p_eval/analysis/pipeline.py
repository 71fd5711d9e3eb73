"""``m2p_eval.analysis.analyze``: a study's ratings in, every table, figure and report out.

The ratings (a DataFrame, or a results.csv) are read and checked
(:mod:`m2p_eval.analysis.ratings`), the participants screened
(:mod:`m2p_eval.study.screening`; dropped with ``exclude_flagged``), and the design decides the
analysis: human and generated clips both rated by each participant (the paper's,
:mod:`m2p_eval.analysis.two_conditions`), several conditions or balanced subsets
(:mod:`m2p_eval.analysis.several_conditions`), or clips side by side
(:mod:`m2p_eval.analysis.side_by_side`). Nothing is written: :func:`write` does that.
"""

from __future__ import annotations

import io
from pathlib import Path

import pandas as pd

from m2p_eval.analysis.conditions import condition_order, is_paired
from m2p_eval.analysis.imports import ImportOptions
from m2p_eval.analysis.outputs import Analysis
from m2p_eval.analysis.ratings import parse_results, read_results
from m2p_eval.analysis.sections import Inputs, Progress
from m2p_eval.analysis.settings import AnalysisSettings, Reading
from m2p_eval.errors import InputError
from m2p_eval.study.screening import flag_participants

#: What a DataFrame of ratings is called in messages and provenance.
DATAFRAME = "<DataFrame>"


def analyze(
    ratings: pd.DataFrame | str | Path,
    settings: AnalysisSettings | None = None,
    reading: Reading | None = None,
    progress: Progress | None = None,
) -> Analysis:
    """Analyse a perception study's ratings: the tests, tables, figures and report.

    ``ratings``: one row a rating with at least ``participant_id, piece, condition, rating``
    (1 = clearly generated ... 5 = clearly human; a side-by-side design has ``left_condition,
    right_condition`` and 1 = left clearly ... 5 = right clearly), as a DataFrame or the path of
    the survey's results.csv (``reading`` says how to read another tool's file). ``progress``
    hears of the slow steps (the mixed model, the measures). The design is the ratings': the
    paper's (Li & Maezawa, ISMIR 2018: per piece a two-sided Wilcoxon signed-rank test of
    each participant's human - generated ratings), several conditions (Friedman or
    Kruskal-Wallis, Holm-corrected pairs), preference (Bradley-Terry) or appropriateness (the
    mean appropriateness score). Bad ratings raise :class:`m2p_eval.errors.InputError`.

    >>> from m2p_eval.analysis import analyze, example_ratings
    >>> result = analyze(example_ratings())
    >>> result.design, sorted(result.tables)
    ('paired', ['flags.csv', 'per_piece.csv'])
    >>> result.tables["per_piece.csv"][["piece", "n_pairs", "statistic", "p_value"]]
        piece  n_pairs  statistic   p_value
    0  piece1        6       21.0  0.025597
    1  piece2        6       12.0  0.738883
    >>> result.summary
    'no significant difference for 1 of 2 pieces (p >= 0.05)'
    """
    settings = settings or AnalysisSettings()
    settings.check()
    inputs = _read(ratings, settings, reading or Reading(), progress or (lambda _: None))
    frame = inputs.frame
    if "left_condition" in frame.columns:
        from m2p_eval.analysis.side_by_side import analyze_side_by_side

        if settings.mixed_model or settings.study:
            raise InputError(
                f"{inputs.source} holds {holdings(frame)}; --mixed-model and --study are for "
                "ratings of one clip at a time: analyse it without them for its own models "
                "(Bradley-Terry strengths, the mean appropriateness score)."
            )
        return analyze_side_by_side(inputs)
    paper = set(frame["condition"]) == {"human", "generated"} and is_paired(frame)
    if not paper and (settings.power or settings.equivalence_margin is not None):
        option = "--power" if settings.power else "--equivalence-margin"
        instead = "the midpoint test" if frame["condition"].nunique() == 1 else "its tests"
        raise InputError(
            f"{inputs.source} holds {holdings(frame)}; {option} is for the paper's design "
            "(human and generated clips of each piece, both rated by each participant): "
            f"analyse it without {option} for {instead}."
        )
    if frame["condition"].nunique() == 1:
        from m2p_eval.analysis.one_condition import analyze_one_condition

        return analyze_one_condition(inputs)
    if not paper:
        from m2p_eval.analysis.several_conditions import analyze_conditions

        if frame["condition"].nunique() == 2 and "human" not in set(frame["condition"]):
            first, second = condition_order(set(frame["condition"]))
            inputs.progress(
                f"note: {first} and {second} are compared as two generated systems; if one of "
                f"them is recorded motion, say so: --condition-map {first}=human"
            )

        return analyze_conditions(inputs)
    from m2p_eval.analysis.two_conditions import analyze_two_conditions

    return analyze_two_conditions(inputs)


def holdings(frame: pd.DataFrame) -> str:
    """What a file of ratings holds, in words: "96 ratings of 2 conditions (beats, flat) of 16
    pieces by 12 participants, paired" (for a refusal, to say what the file is)."""
    if "left_condition" in frame.columns:
        names = sorted(set(frame["left_condition"]) | set(frame["right_condition"]))
        kind = "appropriateness" if "matched_side" in frame.columns else "preference"
        return (
            f"{len(frame)} side-by-side answers ({kind}) of {len(names)} conditions "
            f"({', '.join(names)}) by {frame['participant_id'].nunique()} participants"
        )
    names = condition_order(set(frame["condition"]))
    return (
        f"{len(frame)} ratings of {len(names)} condition{'s' if len(names) > 1 else ''} "
        f"({', '.join(names)}) of {frame['piece'].nunique()} pieces by "
        f"{frame['participant_id'].nunique()} participants"
        + ("" if len(names) == 1 else ", paired" if is_paired(frame) else ", unpaired")
    )


def _read(
    ratings: pd.DataFrame | str | Path,
    settings: AnalysisSettings,
    reading: Reading,
    progress: Progress,
) -> Inputs:
    """The checked ratings, the facts about them and the participants flagged (left out with
    ``exclude_flagged``)."""
    options = ImportOptions(
        columns=dict(reading.columns),
        labels=dict(reading.labels),
        key=Path(reading.wide_key) if reading.wide_key else None,
        pseudonym_key=Path(reading.pseudonym_key) if reading.pseudonym_key else None,
    )
    condition_map = dict(reading.condition_map)
    if isinstance(ratings, pd.DataFrame):
        buffer = io.StringIO()
        ratings.to_csv(buffer, index=False, lineterminator="\n")
        raw, source = buffer.getvalue().encode(), DATAFRAME
        frame, facts = parse_results(raw, Path(source), condition_map, reading.keep, options)
    else:
        source = str(ratings)
        frame, facts = read_results(ratings, condition_map, reading.keep, options)
    for warning in facts["warnings"]:
        progress(f"warning: {warning}")
    if facts["pseudonym_key"]:
        progress(
            f"{source}: participant ids replaced by keyed pseudonyms (key {facts['pseudonym_key']}"
            ": keep it with the ratings, not with the report)"
        )
    flags = flag_participants(frame, settings.screening())
    unscreened = frame
    excluded = flags["participant_id"].tolist() if settings.exclude_flagged else []
    if excluded:
        frame = frame[~frame["participant_id"].isin(excluded)]
        if frame.empty:
            raise InputError(
                f"{source}: every participant was flagged, so --exclude-failed-checks leaves "
                "nothing to analyse; analyse without it (flags.csv then says who was flagged "
                "and why)."
            )
    return Inputs(
        frame, facts, flags, excluded, settings, source, progress, reading.keep, unscreened
    )
