"""The paper's design: each participant rated the human and the generated clip of a piece.

Per piece a two-sided Wilcoxon signed-rank test of the differences human - generated
(:func:`m2p_eval.analysis.human_vs_generated.per_piece`), the mean opinion scores, the answers
per condition and piece, optionally equivalence, power, the mixed model and the objective
measures; the report's sections in the order a reader meets them.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from m2p_eval import __version__
from m2p_eval.analysis import figures as plots
from m2p_eval.analysis import r_calls
from m2p_eval.analysis.human_vs_generated import POWER_GRID, overall, per_piece, power_analysis
from m2p_eval.analysis.outputs import Analysis, CommandLine, make_provenance, note_blocks, versions
from m2p_eval.analysis.report import Block, format_value
from m2p_eval.analysis.sections import (
    Inputs,
    Section,
    data_blocks,
    fit_mixed,
    flagged_sentence,
    measure,
    measures_section,
    mixed_data,
    mixed_section,
    mixed_sentence,
    mixed_setting,
)
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.study.screening import natural_key
from m2p_eval.study.survey_texts import RATING_ENDS, RATING_LABELS, RATING_SCALE

#: per_piece.csv's first columns (the rest follow in the table's order).
TABLE_COLUMNS = (
    "piece",
    "n_pairs",
    "mean_human",
    "sd_human",
    "mean_generated",
    "sd_generated",
    "median_human",
    "median_generated",
    "statistic",
    "p_value",
    "p_adjusted",
    "rank_biserial",
    "significant",
)
MIXED_FILES = "mixed_model.csv, mixed_answers.csv, mixed_answers.png/.pdf"
MEASURE_FILES = "measures.csv, measure_correlations.csv, measures.png/.pdf"
#: Where the screening's rules are stated.
SCREENING_RULES = "m2p_eval.study.screening"
ANSWER_NAMES = tuple(RATING_LABELS.values())


def analyze_two_conditions(inputs: Inputs) -> Analysis:
    """The paired human/generated analysis of ``inputs``: every table, figure and section."""
    frame, settings = inputs.frame, inputs.settings
    table = per_piece(frame, settings)
    table = table[list(TABLE_COLUMNS) + [c for c in table.columns if c not in TABLE_COLUMNS]]
    whole = overall(frame, settings)
    power = power_analysis(frame, settings) if settings.power else None
    mixed = fit_mixed(frame, ["human", "generated"], settings, inputs.progress)
    measured = measure(frame, settings, inputs.progress)
    sentence = summary_sentence(table, settings)
    flagged = pieces_significant(inputs)
    description, provenance = _provenance(inputs)
    by_piece = answers_by_piece(frame)
    extra = Section()
    if mixed is not None:
        extra += mixed_section(mixed, frame, description)
    if measured is not None:
        extra += measures_section(measured, description)
    figures = {
        "figure": plots.figure3(
            table,
            description,
            settings.alpha,
            settings.correction,
            note=provenance.get("note", ""),
            bars=settings.bars,
        ),
        "answers": plots.answers_figure(whole["answers"], description),
        "answers_by_piece": plots.answers_figure(by_piece, description),
    }
    tables = {"per_piece.csv": table, "flags.csv": inputs.flags_table()}
    if power is not None:
        figures["power"] = _power_figure(power, settings, description)
        tables["power.csv"] = power["per_piece"]
    blocks = [
        *_headline(table, whole, settings, sentence, inputs.participants, mixed, provenance),
        *_per_piece_blocks(table, settings),
        *_mos_blocks(table),
        *extra.blocks,
        *_equivalence_blocks(settings),
        *_answers_blocks(whole),
        *_rater_blocks(inputs, table, flagged),
        *_power_blocks(power, settings),
        *_settings_blocks(inputs),
    ]
    results = _results(inputs, provenance, sentence, table, whole, by_piece, power)
    results |= {
        "flagged_conclusion": flagged,
        "mixed_model": mixed_data(mixed),
        "measures": None if measured is None else measured[0],
        "software": versions(),
    }
    listed_after = (["power.csv, power.png/.pdf"] if power is not None else []) + (
        [MIXED_FILES] if mixed is not None else []
    )
    listed_after += [MEASURE_FILES] if measured is not None else []
    return Analysis(
        design="paired",
        summary=sentence,
        title="Perception study: analysis",
        provenance=provenance,
        tables=tables | extra.tables,
        figures=figures | extra.figures,
        blocks=blocks,
        results=results,
        flags=inputs.flags,
        excluded=inputs.excluded,
        console=[*console_table(table), sentence, *([flagged] if flagged else [])],
        listed=(
            ["per_piece.csv", "figure.png/.pdf", "answers.png/.pdf", "answers_by_piece.png/.pdf"],
            listed_after,
        ),
    )


def _provenance(inputs: Inputs) -> tuple[str, dict[str, str]]:
    """The figures' description and the files' provenance header."""
    settings = inputs.settings
    description = (
        f"m2p-eval {__version__} analyze {Path(inputs.source).name} (sha256 "
        f"{inputs.facts['sha256'][:16]}); alpha {settings.alpha:g}, correction "
        f"{settings.correction}, zeros {settings.zero_method}, "
        f"continuity {'on' if settings.continuity else 'off'}"
    )
    provenance = make_provenance(
        inputs.facts,
        settings.note,
        settings=(
            f"alpha={settings.alpha:g} correction={settings.correction} "
            f"zero_method={settings.zero_method} continuity={settings.continuity} "
            f"equivalence_margin={settings.equivalence_margin} "
            f"exclude_flagged={settings.exclude_flagged} seed={settings.seed}"
            + mixed_setting(settings)
        ),
        difference=f"human - generated ({RATING_SCALE})",
    )
    return description, provenance


def _results(inputs, provenance, sentence, table, whole, by_piece, power) -> dict:
    """results.json's content, but for the mixed model, the measures and the software."""
    return {
        "summary": sentence,
        "settings": provenance,
        "per_piece": table,
        "overall": {k: v for k, v in whole.items() if k != "answers"},
        "answers": {c: whole["answers"].loc[c].tolist() for c in whole["answers"].index},
        "answers_by_piece": {label: counts.tolist() for label, counts in by_piece.iterrows()},
        "flags": inputs.flags,
        "excluded": inputs.excluded,
        "input": inputs.facts,
        "power": _power_data(power, inputs.settings),
    }


def summary_sentence(table: pd.DataFrame, settings: AnalysisSettings) -> str:
    """The result in one sentence: for how many pieces the ratings did not differ."""
    tested = table[table["n_pairs"] > 0]
    different = int(tested["significant"].sum())
    same = len(tested) - different
    test = "p" if settings.correction == "none" else f"{settings.correction}-adjusted p"
    sentence = (
        f"no significant difference for {same} of {len(tested)} pieces "
        f"({test} >= {settings.alpha:g})"
    )
    untested = len(table) - len(tested)
    if untested:
        sentence += f"; {untested} piece(s) had no participant who rated both clips"
    return sentence


def methods_text(settings: AnalysisSettings, table: pd.DataFrame, participants: int) -> str:
    """The methods paragraph for a paper: the design, the test, its zero handling, the
    correction and the effect size."""
    zero = {
        "wilcox": "pairs with equal ratings were dropped (as R's wilcox.test does)",
        "pratt": "pairs with equal ratings were ranked and then left out of the rank sums (Pratt)",
        "zsplit": "the ranks of pairs with equal ratings were split between the two sums",
    }[settings.zero_method]
    methods = sorted(set(table["method"]) - {"all differences zero", "no pairs"})
    how = " and ".join(methods) if methods else "none"
    correction = (
        "without correction for multiple comparisons"
        if settings.correction == "none"
        else {
            "holm": "with Holm's step-down correction",
            "bonferroni": "with Bonferroni's correction",
            "fdr_bh": "with the Benjamini-Hochberg false discovery rate",
        }[settings.correction]
    )
    continuity = " with a continuity correction" if settings.continuity else ""
    return (
        f"Each of {participants} participants rated the recorded (human) and the generated motion "
        f"of {len(table)} pieces on a five-point scale ({RATING_ENDS}). "
        "For each piece, each participant's two ratings were compared with a two-sided Wilcoxon "
        f"signed-rank test on the differences human - generated; {zero}; p-values are exact when "
        "there are no ties or zero differences and otherwise from the normal approximation with "
        f"the tie-corrected variance{continuity} (here: {how}); alpha = {settings.alpha:g}, "
        f"{correction}. The statistic is R+ (R's V), the sum of the ranks of positive "
        "differences; the effect size is the matched-pairs rank-biserial correlation "
        "(R+ - R-) / (R+ + R-). "
        + r_calls.in_r(
            "human, generated: a piece's ratings, paired by participant",
            f"{r_calls.signed_rank(settings, 'human', 'generated')} per piece",
            f"{r_calls.p_adjust(settings.correction)} over the pieces",
        )
    )


def console_table(table: pd.DataFrame) -> list[str]:
    """The per-piece table as the command prints it."""
    lines = [
        f"{'piece':<14}{'n':>4}{'human':>13}{'generated':>13}{'V':>7}{'p':>9}{'p adj':>9}{'r':>7}"
    ]
    for row in table.itertuples():
        mark = " *" if row.significant else ""
        lines.append(
            f"{str(row.piece)[:13]:<14}{row.n_pairs:>4}"
            f"{row.mean_human:>7.2f} ±{_sd(row.sd_human):>4}"
            f"{row.mean_generated:>7.2f} ±{_sd(row.sd_generated):>4}"
            f"{format_value(row.statistic):>7}{row.p_value:>9.4f}{row.p_adjusted:>9.4f}"
            f"{format_value(row.rank_biserial):>7}{mark}"
        )
    return lines


def _sd(value: float) -> str:
    return "–" if pd.isna(value) else f"{value:.2f}"


def answers_by_piece(frame: pd.DataFrame) -> pd.DataFrame:
    """How often each answer 1 to 5 was given, one row a piece and condition ("piece human").

    >>> from m2p_eval.analysis import example_ratings
    >>> answers_by_piece(example_ratings()).iloc[0].tolist()
    [0, 0, 2, 2, 2]
    """
    counts = (
        frame.groupby(["piece", "condition"])["rating"]
        .value_counts()
        .unstack(fill_value=0)
        .reindex(columns=[1, 2, 3, 4, 5], fill_value=0)
    )
    order = sorted(counts.index, key=lambda key: (natural_key(key[0]), key[1] != "human", key[1]))
    counts = counts.loc[order]
    counts.index = [f"{piece} {condition}" for piece, condition in counts.index]
    return counts


def _power_figure(power: dict, settings: AnalysisSettings, description: str):
    curves = {f"planned difference {settings.power_difference:g}": power["planned_curve"]}
    for row in power["per_piece"].itertuples():
        curves[f"{row.piece} (observed {row.observed_difference:+.2f})"] = [
            getattr(row, f"n{n}") for n in POWER_GRID
        ]
    return plots.power_figure(POWER_GRID, curves, description)


def _power_data(power: dict | None, settings: AnalysisSettings) -> dict | None:
    if power is None:
        return None
    return {
        "grid": list(POWER_GRID),
        "per_piece": power["per_piece"],
        "planned_difference": settings.power_difference,
        "planned_curve": power["planned_curve"],
        "planned_n_for_80": power["planned_n_for_80"],
    }


def _headline(table, whole, settings, sentence, participants, mixed, provenance) -> list[Block]:
    """The title, the note, the result in a sentence and the paragraph for a paper."""
    significant = table.loc[table["significant"], "piece"].tolist()
    paragraph = methods_text(settings, table, participants)
    paragraph += (
        f" The ratings differed significantly for {len(significant)} of {len(table)} pieces"
        + (f" ({', '.join(significant)})" if significant else "")
        + f" and not for the other {len(table) - len(significant)}. "
        f"Across pieces, a participant's mean difference was {whole['mean_difference']:+.2f} "
        f"rating points (SD {_sd(whole['sd_difference'])}; signed-rank V = "
        f"{format_value(whole['statistic'])}, p = {format_value(whole['p_value'])}, "
        f"n = {whole['participants']})."
    )
    if settings.equivalence_margin is not None:
        counts = table["equivalence"].value_counts()
        paragraph += (
            f" With an equivalence margin of ±{settings.equivalence_margin:g} rating points (two "
            f"one-sided signed-rank tests), {counts.get('equivalent', 0)} pieces were "
            f"equivalent, {counts.get('different', 0)} different and "
            f"{counts.get('inconclusive', 0)} inconclusive."
        )
    if mixed is not None:
        paragraph += mixed_sentence(mixed)
    return [
        ("h1", "Perception study: analysis"),
        *note_blocks(provenance),
        ("p", sentence[0].upper() + sentence[1:] + "."),
        ("h2", "For a paper"),
        ("p", paragraph),
    ]


def _per_piece_blocks(table: pd.DataFrame, settings: AnalysisSettings) -> list[Block]:
    """The per-piece table, the paper's figure, the pieces' notes and what the bars show."""
    equivalence = ["p_equivalence", "equivalence"] if settings.equivalence_margin else []
    blocks: list[Block] = [
        ("h2", "Per piece"),
        ("table", table[list(TABLE_COLUMNS) + equivalence]),
        ("img", ("figure.png", "Figure: per-piece ratings")),
    ]
    notes = [f"{row.piece}: {row.note}" for row in table.itertuples() if row.note]
    if notes:
        blocks.append(("list", notes))
    bars_text = (
        "Bars: mean opinion score of each condition over all its ratings; error bars: its "
        "Student-t 95% interval"
        if settings.bars == "ci"
        else "Bars: mean rating of each condition; error bars: sample standard deviation (n - 1)"
    )
    return [
        *blocks,
        ("p", bars_text + "; * marks pieces whose ratings differ at the chosen alpha."),
    ]


def _mos_blocks(table: pd.DataFrame) -> list[Block]:
    """Each condition's mean opinion score per piece, as ITU-T P.800.2 asks."""
    mos = pd.DataFrame(
        [
            {
                "piece": row["piece"],
                "condition": condition,
                "votes": row[f"votes_{condition}"],
                "MOS": row[f"mos_{condition}"],
                "95% CI low": row[f"mos_low_{condition}"],
                "95% CI high": row[f"mos_high_{condition}"],
            }
            for _, row in table.iterrows()
            for condition in ("human", "generated")
        ]
    )
    return [
        ("h2", "Mean opinion scores"),
        (
            "p",
            "Each condition's mean rating over all its ratings of the piece (not only the paired "
            "ones), with its Student-t 95% confidence interval and the number of votes, as "
            "ITU-T P.800.2 asks. The ratings are ordinal: read the means with the answer "
            "counts below.",
        ),
        ("table", mos),
    ]


def _equivalence_blocks(settings: AnalysisSettings) -> list[Block]:
    """What equivalent, different and inconclusive mean, with an equivalence margin."""
    if settings.equivalence_margin is None:
        return []
    return [
        ("h2", "Equivalence"),
        (
            "p",
            "'No significant difference' is not evidence that the motions look alike. "
            "Equivalent: both one-sided tests reject a difference of "
            f"{settings.equivalence_margin:g} rating points or more (p_equivalence < alpha). "
            "Different: the two-sided test is significant and equivalence is not shown. "
            "Inconclusive: neither — the study cannot tell these motions apart, nor show they "
            "are alike.",
        ),
    ]


def _answers_blocks(whole: dict) -> list[Block]:
    """All pieces together: the overall test, the answers per condition and per piece."""
    answers = whole["answers"].reset_index()
    answers.columns = ["condition"] + [
        f"{k} {label}" for k, label in zip(range(1, 6), ANSWER_NAMES, strict=True)
    ]
    return [
        ("h2", "All pieces together"),
        (
            "p",
            "Each participant's mean difference (human - generated) over the pieces they rated "
            f"both clips of: {whole['mean_difference']:+.3f} (SD {_sd(whole['sd_difference'])}), "
            f"signed-rank V = {format_value(whole['statistic'])}, p = "
            f"{format_value(whole['p_value'])} ({whole['method']}), rank-biserial r = "
            f"{format_value(whole['rank_biserial'])}.",
        ),
        ("table", answers),
        ("img", ("answers.png", "Answers per condition")),
        ("h2", "Answers per piece"),
        (
            "p",
            "The ratings are ordinal: the share of each of the five answers, per piece and "
            "condition, is the honest picture of them (the means above summarise it).",
        ),
        ("img", ("answers_by_piece.png", "Answers per piece and condition")),
    ]


def pieces_significant(inputs: Inputs) -> str:
    """The conclusion with and without the flagged participants, in pieces significant."""
    settings = inputs.settings

    def significant(frame: pd.DataFrame) -> str:
        table = per_piece(frame, settings)
        return f"{int(table['significant'].sum())} of {len(table)} pieces significant"

    sentence = flagged_sentence(inputs, significant)
    return sentence and f"{sentence} (alpha {settings.alpha:g}, correction {settings.correction})"


def _rater_blocks(inputs: Inputs, table: pd.DataFrame, flagged: str = "") -> list[Block]:
    """The raters analysed, the screening's rules, who was flagged, who rated one clip only."""
    limits, excluded = inputs.settings.screening(), inputs.excluded
    blocks: list[Block] = [
        ("h2", "Raters"),
        (
            "p",
            f"{inputs.participants} participants analysed; rules ({SCREENING_RULES}): a "
            "failed attention check, the same answer to every clip, answers refused or stored "
            "before the clip could end, a median answer under "
            f"{limits.fast_answer_s * 1000:.0f} ms after the clip ended, more than "
            f"{limits.reloads_flagged} trial pages reloaded, more plays than allowed, a clip "
            f"watched less than {limits.watched_fraction:.0%} through (less "
            f"{limits.watch_tolerance_s:g} s), a video reported as not playing, the consent "
            f"and instructions passed faster than {limits.reading_wpm:g} words a minute, a "
            "completion shorter than the clips and the quickest answers take, most clips "
            "fetched whole by requests no media element makes. "
            + (
                f"Excluded (--exclude-failed-checks): {len(excluded)}."
                if excluded
                else "Flagged participants are kept unless --exclude-failed-checks is given."
            ),
        ),
        ("table", inputs.flags) if len(inputs.flags) else ("p", "No participant was flagged."),
        *([("p", flagged + ".")] if flagged else []),
    ]
    unpaired = [f"{row.piece}: {row.n_unpaired}" for row in table.itertuples() if row.n_unpaired]
    if unpaired:
        blocks.append(
            (
                "p",
                "Left out of a piece for rating only one of its two clips: "
                + ", ".join(unpaired)
                + ".",
            )
        )
    return blocks


def _power_blocks(power: dict | None, settings: AnalysisSettings) -> list[Block]:
    """The participants needed for 80% power, planned and per piece."""
    if power is None:
        return []
    planned = power["planned_n_for_80"]
    needed = f"{planned} participants." if planned else f"more than {POWER_GRID[-1]} participants."
    per_piece_needs = power["per_piece"][["piece", "observed_difference", "n_for_80"]].assign(
        n_for_80=lambda f: f["n_for_80"].map(
            lambda n: f"> {POWER_GRID[-1]}" if pd.isna(n) else str(int(n))
        )
    )
    return [
        ("h2", "Power"),
        (
            "p",
            "Studies simulated by drawing participants' paired differences with replacement "
            f"from these ratings ({settings.simulations} studies per size, seed "
            f"{settings.seed}). To detect a difference of {settings.power_difference:g} rating "
            "points (the observed spread, each piece centred, shifted by it) with 80% power at "
            f"alpha {settings.alpha:g}, a piece needs "
            + needed
            + " Per piece, to detect its observed difference:",
        ),
        ("table", per_piece_needs),
        ("img", ("power.png", "Power curves")),
    ]


def _settings_blocks(inputs: Inputs) -> list[Block]:
    """The input, its duplicates, the settings, the equivalent command and the software."""
    settings = inputs.settings
    options = (
        (f" --correction {settings.correction}" if settings.correction != "none" else "")
        + (
            f" --equivalence-margin {settings.equivalence_margin:g}"
            if settings.equivalence_margin
            else ""
        )
        + (" --exclude-failed-checks" if settings.exclude_flagged else "")
        + (" --power" if settings.power else "")
        + (f" --mixed-model --mixed-draws {settings.mixed_draws}" if settings.mixed_model else "")
        + (
            f" --clip-term {settings.clip_term}"
            if settings.mixed_model and settings.clip_term != "auto"
            else ""
        )
    )
    tests = (
        f"alpha {settings.alpha:g}; correction {settings.correction} (raw p-values "
        f"reported beside it); zero differences: {settings.zero_method}; continuity "
        f"correction: {'on' if settings.continuity else 'off'}"
    )
    return data_blocks(inputs, tests, CommandLine(inputs.source, options))
