"""One condition: a study of generated motion alone (made from MIDI performances, without
recorded motion), each clip rated on its own on the five answers.

Nothing is compared with a reference, so each piece is tested against the scale's midpoint, 3
("can't tell"): a two-sided one-sample Wilcoxon signed-rank test of the piece's ratings minus 3
(:func:`m2p_eval.analysis.signed_rank.signed_rank`, the study's zero method: with ``wilcox``,
answers of exactly 3 are left out), corrected over the pieces (Holm, or the ``correction`` asked
for). A median above the midpoint: the clips looked human; below it: generated. Beside it, per
piece and per clip, the mean opinion score with its Student-t 95 % interval and its votes (ITU-T
P.800.2); with the mixed model, its intercept form: the probability of an answer above the
midpoint (4 or 5) for a typical participant and piece.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from m2p_eval import __version__
from m2p_eval.analysis import figures as plots
from m2p_eval.analysis import r_calls
from m2p_eval.analysis.corrections import adjust
from m2p_eval.analysis.human_vs_generated import mean_opinion
from m2p_eval.analysis.outputs import Analysis, make_provenance, note_blocks, versions
from m2p_eval.analysis.report import Block, format_value
from m2p_eval.analysis.sections import (
    Inputs,
    Section,
    data_blocks,
    fit_mixed,
    flagged_sentence,
    measure,
    measures_section,
    mixed_setting,
    rater_blocks,
)
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.analysis.signed_rank import signed_rank
from m2p_eval.study.screening import natural_key
from m2p_eval.study.survey_texts import RATING_ENDS, RATING_SCALE

#: The scale's midpoint ("can't tell"), the value each piece is tested against.
MIDPOINT = 3
PIECE_COLUMNS = (
    "piece",
    "condition",
    "votes",
    "participants",
    "mos",
    "mos_low",
    "mos_high",
    "sd",
    "median",
    "n_midpoint",
    "statistic",
    "p_value",
    "p_adjusted",
    "significant",
    "looked",
    "rank_biserial",
    "method",
)


def correction_of(settings: AnalysisSettings) -> str:
    """The correction over pieces: Holm unless ``settings`` asks for another."""
    return "holm" if settings.correction == "none" else settings.correction


def against_midpoint(frame: pd.DataFrame, settings: AnalysisSettings) -> pd.DataFrame:
    """One row a piece: its mean opinion score (``mos``, ``mos_low``, ``mos_high``: Student-t
    95 %; ``votes``), ``sd, median`` (rating points), ``n_midpoint`` (answers of 3), the
    signed-rank test of the ratings - 3 (``statistic``: R's V, ``p_value``, ``p_adjusted`` over
    the pieces, ``significant``), ``looked`` (the test's direction: human where the ratings' ranks above the midpoint
    outweigh those below, R+ > R-; generated where they fall short; neither where equal),
    ``rank_biserial`` (-1 to 1) and ``method``.

    >>> import pandas as pd
    >>> from m2p_eval.analysis import AnalysisSettings
    >>> ratings = pd.DataFrame({"participant_id": [f"p{k}" for k in range(8)] * 2,
    ...     "piece": ["piece1"] * 8 + ["piece2"] * 8, "condition": "generated",
    ...     "rating": [4, 5, 4, 4, 5, 3, 4, 5, 2, 3, 2, 4, 2, 3, 1, 2]})
    >>> table = against_midpoint(ratings, AnalysisSettings())
    >>> table[["piece", "votes", "mos", "statistic", "p_value", "p_adjusted", "looked"]]
        piece  votes    mos  statistic   p_value  p_adjusted     looked
    0  piece1      8  4.250       28.0  0.015186    0.030372      human
    1  piece2      8  2.375        3.0  0.095581    0.095581  generated
    """
    rows = []
    for piece in sorted(frame["piece"].unique(), key=natural_key):
        ratings = frame.loc[frame["piece"] == piece, "rating"].to_numpy(dtype=float)
        mos, low, high, votes = mean_opinion(ratings)
        test = signed_rank(ratings - MIDPOINT, settings.zero_method, settings.continuity)
        rows.append(
            {
                "piece": piece,
                "condition": ", ".join(
                    sorted(set(frame.loc[frame["piece"] == piece, "condition"]))
                ),
                "votes": votes,
                "participants": frame.loc[frame["piece"] == piece, "participant_id"].nunique(),
                "mos": mos,
                "mos_low": low,
                "mos_high": high,
                "sd": float(np.std(ratings, ddof=1)) if votes > 1 else np.nan,
                "median": float(np.median(ratings)),
                "n_midpoint": test.n_zero,
                "statistic": test.r_plus,
                "p_value": test.p_value,
                "rank_biserial": test.rank_biserial,
                "method": test.method,
            }
        )
    table = pd.DataFrame(rows)
    table["p_adjusted"] = adjust(table["p_value"].to_numpy(), correction_of(settings))
    table["significant"] = table["p_adjusted"] < settings.alpha
    # the test's own direction: the ranks above the midpoint against those below it
    direction = np.sign(table["rank_biserial"].fillna(0.0))
    table["looked"] = np.select([direction > 0, direction < 0], ["human", "generated"], "neither")
    return table[list(PIECE_COLUMNS)]


def per_clip(frame: pd.DataFrame) -> pd.DataFrame:
    """One row a clip (its ``stimulus_id``, else its piece and condition): ``votes`` and the
    mean opinion score with its Student-t 95 % interval."""
    keys = (
        ["stimulus_id", "piece", "condition"] if "stimulus_id" in frame else ["piece", "condition"]
    )
    rows = []
    for key, ratings in frame.groupby(keys, sort=False)["rating"]:
        mos, low, high, votes = mean_opinion(ratings.to_numpy(dtype=float))
        rows.append(
            dict(zip(keys, key, strict=True))
            | {"votes": votes, "mos": mos, "mos_low": low, "mos_high": high}
        )
    table = pd.DataFrame(rows)
    order = sorted(range(len(table)), key=lambda i: natural_key(str(table["piece"][i])))
    return table.iloc[order].reset_index(drop=True)


def _headline(table: pd.DataFrame, settings: AnalysisSettings) -> str:
    significant = table[table["significant"]]
    human = int((significant["looked"] == "human").sum())
    generated = int((significant["looked"] == "generated").sum())
    return (
        f"the ratings differ from the midpoint ({MIDPOINT}, can't tell) for {len(significant)} "
        f"of {len(table)} pieces (signed-rank, {correction_of(settings)}, p < "
        f"{settings.alpha:g}): {human} looked human, {generated} looked generated"
    )


def analyze_one_condition(inputs: Inputs) -> Analysis:
    """The analysis of ratings of one condition (generated clips alone)."""
    frame, settings = inputs.frame, inputs.settings
    condition = ", ".join(sorted(set(frame["condition"])))
    table = against_midpoint(frame, settings)
    clips = per_clip(frame)
    overall = mean_opinion(frame["rating"].to_numpy(dtype=float))
    sentence = _headline(table, settings) + (
        f"; overall mean opinion score {overall[0]:.2f} (95% CI {overall[1]:.2f} to "
        f"{overall[2]:.2f}, {overall[3]} votes)"
    )
    mixed = fit_mixed(frame, [condition], settings, inputs.progress)
    measured = measure(frame, settings, inputs.progress)
    flagged = flagged_sentence(
        inputs, lambda ratings: _headline(against_midpoint(ratings, settings), settings)
    )
    description, provenance = _provenance(inputs, condition)
    methods = _methods(inputs, condition, len(table)) + (_mixed_sentence(mixed) if mixed else "")
    extra = Section()
    if mixed is not None:
        extra += _mixed_section(mixed)
    if measured is not None:
        extra += measures_section(measured, description)
    figure = plots.mos_figure(table, MIDPOINT, description)
    blocks = _blocks(provenance, sentence, methods, table, clips, inputs, extra.blocks)
    blocks += rater_blocks(inputs.flags, inputs.excluded, flagged)
    blocks += data_blocks(
        inputs,
        f"alpha {settings.alpha:g}; correction over pieces {correction_of(settings)} (raw "
        f"p-values beside it); zero differences: {settings.zero_method}; continuity "
        f"correction: {'on' if settings.continuity else 'off'}",
    )
    results = {
        "summary": sentence,
        "settings": provenance,
        "conditions": [condition],
        "design": "one condition",
        "per_piece": table,
        "per_clip": clips,
        "flags": inputs.flags,
        "excluded": inputs.excluded,
        "input": inputs.facts,
        "flagged_conclusion": flagged,
        "mixed_model": None if mixed is None else _mixed_data(mixed),
        "measures": None if measured is None else measured[0],
        "software": versions(),
    }
    listed = ["per_piece.csv", "per_clip.csv", "flags.csv", "figure.png/.pdf"]
    listed += ["mixed_model.csv"] if mixed is not None else []
    return Analysis(
        design="one condition",
        summary=sentence,
        title="Perception study: analysis",
        provenance=provenance,
        tables={"per_piece.csv": table, "per_clip.csv": clips, "flags.csv": inputs.flags_table()}
        | extra.tables,
        figures={"figure": figure} | extra.figures,
        blocks=blocks,
        results=results,
        flags=inputs.flags,
        excluded=inputs.excluded,
        console=[*_console_table(table), sentence] + ([flagged] if flagged else []),
        listed=(listed, []),
    )


def _provenance(inputs: Inputs, condition: str) -> tuple[str, dict[str, str]]:
    """The figure's description and the files' provenance header."""
    settings = inputs.settings
    description = (
        f"m2p-eval {__version__} analyze {Path(inputs.source).name} (sha256 "
        f"{inputs.facts['sha256'][:16]}); one condition ({condition}) against the midpoint; "
        f"alpha {settings.alpha:g}, correction {correction_of(settings)}"
    )
    provenance = make_provenance(
        inputs.facts,
        settings.note,
        conditions=condition,
        design="one condition (each piece against the scale's midpoint, 3)",
        settings=(
            f"alpha={settings.alpha:g} correction={correction_of(settings)} (over pieces) "
            f"zero_method={settings.zero_method} continuity={settings.continuity} "
            f"exclude_flagged={settings.exclude_flagged}" + mixed_setting(settings)
        ),
        difference=f"rating - {MIDPOINT} ({RATING_SCALE})",
    )
    return description, provenance


def _methods(inputs: Inputs, condition: str, pieces: int) -> str:
    settings = inputs.settings
    return (
        f"{inputs.participants} participants rated the {condition} clips of {pieces} pieces on "
        f"five points ({RATING_ENDS}); "
        + (
            "only recorded motion was shown"
            if condition == "human"
            else "no recorded motion was shown"
        )
        + ". Per piece, the mean "
        "opinion score is given with its Student-t 95% interval and its votes (ITU-T P.800.2), "
        "and a two-sided one-sample Wilcoxon signed-rank test compared the ratings with the "
        f"scale's midpoint ({MIDPOINT}, can't tell; zero differences: {settings.zero_method}), "
        f"corrected over the pieces ({correction_of(settings)}); the effect size is the "
        "rank-biserial correlation. "
        + r_calls.in_r(
            "ratings: a piece's ratings",
            f"{r_calls.signed_rank(settings, 'ratings', None, mu=MIDPOINT)} per piece",
            f"{r_calls.p_adjust(correction_of(settings))} over the pieces",
        )
    )


def _mixed_sentence(fit) -> str:
    row = fit.above_midpoint.iloc[0]
    d = fit.diagnostics
    return (
        " An ordinal (cumulative logit) mixed model of all ratings together, rating ~ 1 + "
        "(1 | participant) + (1 | piece), fitted by NUTS "
        f"({d['chains']} chains x {d['draws']} draws; max R-hat {d['max_r_hat']:.3f}), gives "
        f"a typical participant's probability of answering above the midpoint for a typical "
        f"piece: {row.estimate:.2f} (95% CrI {row.ci_low:.2f} to {row.ci_high:.2f})."
    )


def _mixed_section(fit) -> Section:
    """The mixed model's intercept form: P(above the midpoint), the spreads, the thresholds."""
    above = fit.above_midpoint.rename(columns={"estimate": "p_above_midpoint"})
    warnings = fit.warnings()
    blocks: list[Block] = [
        ("h2", "All pieces together: ordinal mixed model"),
        (
            "p",
            "The probability of an answer above the midpoint (probably or clearly human) "
            "for a typical participant and piece (their effects 0), with its 95% credible "
            "interval; then every parameter."
            + (" Warning: " + "; ".join(warnings) + "." if warnings else ""),
        ),
        ("table", above),
        ("table", fit.parameters),
    ]
    return Section(blocks, {"mixed_model.csv": fit.parameters})


def _mixed_data(fit) -> dict:
    return {
        "above_midpoint": fit.above_midpoint,
        "parameters": fit.parameters,
        "diagnostics": fit.diagnostics,
        "warnings": fit.warnings(),
    }


def _blocks(provenance, sentence, methods, table, clips, inputs, extra) -> list[Block]:
    return [
        ("h1", "Perception study: analysis"),
        *note_blocks(provenance),
        ("p", sentence[0].upper() + sentence[1:] + "."),
        ("h2", "For a paper"),
        ("p", methods),
        ("img", ("figure.png", "Figure: each piece's mean opinion score against the midpoint")),
        (
            "p",
            "Bars: each piece's mean opinion score; error bars: its Student-t 95% interval; "
            "dashed: the midpoint (can't tell); * marks pieces whose ratings differ from it.",
        ),
        ("h2", f"Per piece: against the midpoint (signed-rank, {correction_of(inputs.settings)})"),
        ("table", table),
        ("h2", "Per clip: mean opinion scores"),
        ("table", clips),
        *extra,
    ]


def _console_table(table: pd.DataFrame) -> list[str]:
    """Per piece: votes, MOS, V, adjusted p and which way it looked (* where significant)."""
    width = min(40, max(6, *(len(str(p)) for p in table["piece"]))) + 2
    lines = [f"{'piece':<{width}}{'n':>4}{'MOS':>7}{'V':>7}{'p adj':>9}  looked"]
    for row in table.itertuples():
        lines.append(
            f"{str(row.piece)[: width - 2]:<{width}}{row.votes:>4}{row.mos:>7.2f}"
            f"{format_value(row.statistic):>7}{format_value(row.p_adjusted):>9}  {row.looked}"
            + (" *" if row.significant else "")
        )
    return lines
