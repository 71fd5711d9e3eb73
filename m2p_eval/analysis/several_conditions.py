"""Three or more conditions, or ratings that pair nothing (balanced subsets).

Per piece an omnibus test (Friedman when paired, Kruskal-Wallis when not) and every pair of
conditions (signed-rank, or rank-sum when unpaired) with Holm's correction over the pairs of the
piece (:mod:`m2p_eval.analysis.conditions`); with two unpaired conditions the rank-sum test is
the piece's test, corrected over the pieces. A figure of every condition, the counterbalancing
(votes per piece and condition), the report.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from m2p_eval import __version__
from m2p_eval.analysis import figures as plots
from m2p_eval.analysis import r_calls
from m2p_eval.analysis.conditions import (
    compare_conditions,
    compare_unpaired,
    condition_order,
    is_paired,
)
from m2p_eval.analysis.corrections import adjust
from m2p_eval.analysis.outputs import Analysis, make_provenance, note_blocks, versions
from m2p_eval.analysis.report import Block, format_value
from m2p_eval.analysis.sections import (
    Inputs,
    Section,
    fit_mixed,
    flagged_sentence,
    measure,
    measures_section,
    mixed_data,
    mixed_section,
    mixed_sentence,
    mixed_setting,
    rater_blocks,
)
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.analysis.two_conditions import MEASURE_FILES, MIXED_FILES
from m2p_eval.study.screening import natural_key
from m2p_eval.study.survey_texts import RATING_ENDS, RATING_SCALE


def analyze_conditions(inputs: Inputs) -> Analysis:
    """The analysis of several conditions (paired or not) or of two unpaired ones."""
    frame, settings = inputs.frame, inputs.settings
    paired = is_paired(frame)
    order = condition_order(set(frame["condition"]))
    several = len(order) >= 3
    omnibus, pairs = (compare_conditions if paired else compare_unpaired)(frame, settings)
    test, pair_test, omnibus_name = (
        ("Friedman", "signed-rank", "friedman")
        if paired
        else ("Kruskal-Wallis", "rank-sum", "kruskal")
    )
    mixed = fit_mixed(frame, order, settings, inputs.progress)
    measured = measure(frame, settings, inputs.progress)
    if not several:  # two conditions: the pair's p-value is corrected over the pieces
        pairs["p_holm"] = adjust(pairs["p_value"].to_numpy(), settings.correction)
        pairs["significant"] = pairs["p_holm"] < settings.alpha
        pairs = pairs.rename(columns={"p_holm": "p_adjusted"})
    # two conditions unpaired: the rank-sum test is the piece's test; no omnibus test
    decisive = omnibus if several else pairs
    flagged = flagged_sentence(inputs, lambda ratings: _pieces_differing(ratings, settings))
    votes = votes_table(frame, order)
    description, provenance = _provenance(inputs, order, paired, test)
    differ = decisive.loc[decisive["significant"], "piece"].nunique()
    which = test if several else f"{pair_test}, Holm" if len(order) > 2 else pair_test
    sentence = (
        f"the {len(order)} conditions ({', '.join(order)}) differ for {differ} of "
        f"{len(omnibus)} pieces ({which}, p < {settings.alpha:g}"
        + (f", {settings.correction}" if settings.correction != "none" and several else "")
        + ")"
    )
    methods = _methods(inputs, order, len(omnibus), paired, several)
    if mixed is not None:
        methods += mixed_sentence(mixed)
    tables = {f"{omnibus_name}.csv": omnibus} if several else {}
    tables |= {"pairwise.csv": pairs, "votes.csv": votes, "flags.csv": inputs.flags_table()}
    extra = Section()
    if mixed is not None:
        extra += mixed_section(mixed, frame, description)
    if measured is not None:
        extra += measures_section(measured, description)
    marks = decisive.groupby("piece", sort=False)["significant"].any().reset_index()
    marks = marks.set_index("piece").reindex(omnibus["piece"]).reset_index()
    figure = plots.conditions_figure(frame, order, marks, description)
    tests = (test, omnibus, pair_test, pairs)
    blocks = _blocks(provenance, sentence, methods, several, tests, votes, inputs, extra.blocks)
    blocks += rater_blocks(inputs.flags, inputs.excluded, flagged)
    omnibus_part = {omnibus_name: omnibus} if several else {}
    results = _results(inputs, provenance, sentence, order, paired, omnibus_part, pairs, votes)
    results |= {
        "flagged_conclusion": flagged,
        "mixed_model": mixed_data(mixed),
        "measures": None if measured is None else measured[0],
        "software": versions(),
    }
    listed = [f"{omnibus_name}.csv"] if several else []
    listed += ["pairwise.csv", "votes.csv", "flags.csv", "figure.png/.pdf"]
    listed += [MIXED_FILES] if mixed is not None else []
    listed += [MEASURE_FILES] if measured is not None else []
    return Analysis(
        design="conditions",
        summary=sentence,
        title="Perception study: analysis",
        provenance=provenance,
        tables=tables | extra.tables,
        figures={"figure": figure} | extra.figures,
        blocks=blocks,
        results=results,
        flags=inputs.flags,
        excluded=inputs.excluded,
        console=[*_console_table(omnibus, pairs, paired, several), sentence]
        + ([flagged] if flagged else []),
        listed=(listed, []),
    )


def _provenance(inputs: Inputs, order: list[str], paired: bool, test: str):
    """The figure's description and the files' provenance header."""
    settings = inputs.settings
    description = (
        f"m2p-eval {__version__} analyze {Path(inputs.source).name} (sha256 "
        f"{inputs.facts['sha256'][:16]}); {len(order)} conditions, "
        f"{'paired' if paired else 'unpaired'}; alpha {settings.alpha:g}, "
        f"correction {settings.correction}"
    )
    provenance = make_provenance(
        inputs.facts,
        settings.note,
        conditions=", ".join(order),
        design="paired (participants rated several conditions of a piece)"
        if paired
        else "unpaired (each participant rated each piece in one condition)",
        settings=(
            f"alpha={settings.alpha:g} correction={settings.correction} ({test} over pieces) "
            f"pairs=holm within each piece zero_method={settings.zero_method} "
            f"continuity={settings.continuity} exclude_flagged={settings.exclude_flagged}"
            + mixed_setting(settings)
        ),
        difference=f"first - second ({RATING_SCALE})",
    )
    return description, provenance


def _blocks(provenance, sentence, methods, several, tests, votes, inputs, extra) -> list[Block]:
    """The report; ``tests``: the omnibus test's name and table, the pairs' test and table;
    ``extra``: the mixed model's and the measures' sections."""
    settings = inputs.settings
    test, omnibus, pair_test, pairs = tests
    blocks: list[Block] = [
        ("h1", "Perception study: analysis"),
        *note_blocks(provenance),
        ("p", sentence[0].upper() + sentence[1:] + "."),
        ("h2", "For a paper"),
        ("p", methods),
    ]
    if several:
        blocks += [("h2", f"Per piece: all conditions ({test})"), ("table", omnibus)]
    blocks += [
        ("img", ("figure.png", "Figure: every condition's ratings per piece")),
        (
            "p",
            "Bars: mean rating of each condition; error bars: sample standard deviation "
            "(n - 1); * marks pieces whose conditions differ at the chosen alpha.",
        ),
        (
            "h2",
            f"Per piece: each pair of conditions ({pair_test}"
            + (", Holm)" if several else f", {settings.correction})"),
        ),
        ("table", pairs),
        *extra,
        ("h2", "Counterbalancing: votes per piece and condition"),
        ("table", votes),
    ]
    return blocks


def _results(inputs, provenance, sentence, order, paired, omnibus_part, pairs, votes) -> dict:
    """results.json's content, but for the mixed model, the measures and the software."""
    return {
        "summary": sentence,
        "settings": provenance,
        "conditions": order,
        "design": "paired" if paired else "unpaired",
        **omnibus_part,
        "pairwise": pairs,
        "votes": votes,
        "flags": inputs.flags,
        "excluded": inputs.excluded,
        "input": inputs.facts,
    }


def _pieces_differing(frame: pd.DataFrame, settings: AnalysisSettings) -> str:
    """The headline's count for these ratings: the pieces whose conditions differ (the
    omnibus test of three or more conditions, else the pair's test corrected over pieces)."""
    paired = is_paired(frame)
    omnibus, pairs = (compare_conditions if paired else compare_unpaired)(frame, settings)
    if frame["condition"].nunique() >= 3:
        differ = omnibus.loc[omnibus["significant"], "piece"].nunique()
    else:
        corrected = adjust(pairs["p_value"].to_numpy(), settings.correction) < settings.alpha
        differ = pairs.loc[corrected, "piece"].nunique()
    return f"conditions differ for {differ} of {len(omnibus)} pieces"


def votes_table(frame: pd.DataFrame, order: list[str]) -> pd.DataFrame:
    """The counterbalancing: one row a piece, the number of ratings of each condition.

    >>> from m2p_eval.analysis import example_ratings
    >>> votes_table(example_ratings(), ["human", "generated"]).columns.tolist()
    ['piece', 'human', 'generated']
    """
    votes = frame.pivot_table(
        index="piece", columns="condition", values="rating", aggfunc="size", fill_value=0
    )
    votes = votes.reindex(index=sorted(votes.index, key=natural_key), columns=order, fill_value=0)
    return votes.reset_index()


def _methods(inputs: Inputs, order: list[str], pieces: int, paired: bool, several: bool) -> str:
    """The methods paragraph for a paper, paired or unpaired."""
    settings, participants = inputs.settings, inputs.participants
    correction = (
        f", corrected over pieces ({settings.correction})" if settings.correction != "none" else ""
    )
    if paired and not several:
        return (
            f"{participants} participants rated the clips of {pieces} pieces in two "
            f"conditions ({', '.join(order)}) on five points ({RATING_ENDS}). Per piece, a "
            "two-sided Wilcoxon signed-rank test compared the conditions over the participants "
            f"who rated both{correction}; the effect size is the matched-pairs rank-biserial "
            "correlation. " + _tests_in_r(settings, True, several)
        )
    if paired:
        return (
            f"{participants} participants rated the clips of {pieces} pieces in "
            f"{len(order)} conditions ({', '.join(order)}) on five points ({RATING_ENDS}). "
            "Per piece, a Friedman test compared the conditions over the "
            "participants who rated every condition of that piece (Kendall's W as its effect size)"
            + correction
            + "; every pair of conditions was compared with a Wilcoxon signed-rank test on the "
            "participants who rated both, Holm-corrected over the pairs of the piece; the effect "
            "size is the matched-pairs rank-biserial correlation. "
            + _tests_in_r(settings, True, several)
        )
    return (
        f"{participants} participants each rated a balanced subset of the clips of "
        f"{pieces} pieces in {len(order)} conditions ({', '.join(order)}), each piece "
        f"in one condition only, on five points ({RATING_ENDS}); "
        "the votes per piece and condition are in the table below. Nothing is paired, so per "
        "piece the conditions were compared between participants: "
        + (
            "a Kruskal-Wallis test across the conditions (epsilon squared as its effect "
            f"size){correction}, and "
            if several
            else ""
        )
        + "a two-sided Wilcoxon rank-sum (Mann-Whitney U) test for every pair of conditions "
        "(exact without ties when both groups are under 50, else the normal approximation "
        "with the tie correction"
        + (" and the continuity correction)" if settings.continuity else ")")
        + (", Holm-corrected over the pairs of the piece" if several else correction)
        + "; the effect size is the rank-biserial correlation 2U / (n1 n2) - 1. "
        + _tests_in_r(settings, False, several)
    )


def _tests_in_r(settings: AnalysisSettings, paired: bool, several: bool) -> str:
    """The R calls of the tests: per piece the omnibus test (three or more conditions), each
    pair's signed-rank or rank-sum test, and the corrections."""
    if paired:
        names = "first, second: a pair of conditions' ratings of a piece, paired by participant"
        omnibus, pair = r_calls.FRIEDMAN, r_calls.signed_rank(settings)
    else:
        names = "first, second: two conditions' ratings of a piece"
        omnibus, pair = r_calls.KRUSKAL, r_calls.rank_sum(settings)
    pieces = f"{r_calls.p_adjust(settings.correction)} over the pieces"
    if not several:
        return r_calls.in_r(names, f"{pair} per piece", pieces)
    return r_calls.in_r(
        f"piece: a piece's ratings, one row a rating; {names}",
        f"{omnibus} per piece",
        pieces,
        f"{pair} per pair of conditions",
        f"{r_calls.p_adjust('holm')} over the pairs of a piece",
    )


def _console_table(omnibus, pairs, paired: bool, several: bool) -> list[str]:
    """The omnibus tests (several conditions) or the rank-sum tests, as the command prints;
    the piece column 14 characters wide, or as wide as the longest name (at most 42)."""
    w = min(42, max(14, *(len(str(piece)) + 2 for piece in omnibus["piece"])))
    if several:
        n, statistic, effect = (
            ("n_blocks", "chi2", "kendall_w") if paired else ("n_ratings", "h", "epsilon_squared")
        )
        lines = [f"{'piece':<{w}}{'n':>4}{statistic:>9}{'p':>9}{'effect':>8}"]
        for row in omnibus.to_dict("records"):
            lines.append(
                f"{str(row['piece'])[: w - 1]:<{w}}{row[n]:>4}{format_value(row[statistic]):>9}"
                f"{format_value(row['p_adjusted']):>9}{format_value(row[effect]):>8}"
            )
        return lines
    if paired:  # two conditions, paired: the signed-rank test of each piece
        lines = [f"{'piece':<{w}}{'n':>4}{'V':>8}{'p adj':>9}{'r':>7}"]
        for row in pairs.itertuples():
            lines.append(
                f"{str(row.piece)[: w - 1]:<{w}}{row.n_pairs:>4}{format_value(row.statistic):>8}"
                f"{format_value(row.p_adjusted):>9}{format_value(row.rank_biserial):>7}"
            )
        return lines
    lines = [f"{'piece':<{w}}{'n1':>4}{'n2':>4}{'U':>8}{'p adj':>9}{'r':>7}"]
    for row in pairs.itertuples():
        lines.append(
            f"{str(row.piece)[: w - 1]:<{w}}{row.n_first:>4}{row.n_second:>4}"
            f"{format_value(row.statistic):>8}{format_value(row.p_adjusted):>9}"
            f"{format_value(row.rank_biserial):>7}"
        )
    return lines
