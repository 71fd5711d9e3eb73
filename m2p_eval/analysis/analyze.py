"""What ``m2p-eval analyze results.csv`` does: the per-piece table, the paper's figure, the report."""

from __future__ import annotations

import argparse
import io
import os
import platform
import tempfile
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import scipy

from m2p_eval import __version__
from m2p_eval.analysis import perception_plots as plots
from m2p_eval.analysis.conditions import (
    compare_conditions,
    compare_unpaired,
    condition_order,
    is_paired,
)
from m2p_eval.analysis.imports import ImportOptions, parse_columns, read_labels
from m2p_eval.analysis.perception import (
    POWER_GRID,
    AnalysisSettings,
    adjust,
    natural_key,
    overall,
    per_piece,
    power_analysis,
    rater_flags,
)
from m2p_eval.analysis.ratings import parse_condition_map, read_results
from m2p_eval.analysis.report import format_value, write_report
from m2p_eval.errors import InputError
from m2p_eval.provenance import header_text

FORMATS = ("md", "html", "json")
MIXED_FILES = ", mixed_model.csv, mixed_answers.csv, mixed_answers.png/.pdf"
MEASURE_FILES = ", measures.csv, measure_correlations.csv, measures.png/.pdf"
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


def settings_from(args: argparse.Namespace) -> AnalysisSettings:
    if not 0 < args.alpha < 1:
        raise InputError(f"--alpha {args.alpha}: expected a number between 0 and 1.")
    if args.equivalence_margin is not None and not args.equivalence_margin > 0:
        raise InputError(
            f"--equivalence-margin {args.equivalence_margin}: expected a positive number of rating points."
        )
    if args.simulations < 100:
        raise InputError(f"--simulations {args.simulations}: expected at least 100.")
    if args.mixed_draws < 100:
        raise InputError(f"--mixed-draws {args.mixed_draws}: expected at least 100.")
    return AnalysisSettings(
        alpha=args.alpha,
        correction=args.correction,
        zero_method=args.zero_method,
        continuity=args.continuity,
        equivalence_margin=args.equivalence_margin,
        exclude_flagged=args.exclude_failed_checks,
        fast_ms=args.fast_ms,
        power=args.power,
        power_difference=args.power_difference,
        simulations=args.simulations,
        seed=args.seed,
        mixed_model=args.mixed_model,
        mixed_draws=args.mixed_draws,
    )


def summary_sentence(table: pd.DataFrame, settings: AnalysisSettings) -> str:
    tested = table[table["n_pairs"] > 0]
    different = int(tested["significant"].sum())
    same = len(tested) - different
    test = "p" if settings.correction == "none" else f"{settings.correction}-adjusted p"
    sentence = f"no significant difference for {same} of {len(tested)} pieces ({test} >= {settings.alpha:g})"
    untested = len(table) - len(tested)
    if untested:
        sentence += f"; {untested} piece(s) had no participant who rated both clips"
    return sentence


def methods_text(settings: AnalysisSettings, table: pd.DataFrame, participants: int) -> str:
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
        f"of {len(table)} pieces on a five-point scale (1 = clearly generated, 5 = clearly human). "
        "For each piece, each participant's two ratings were compared with a two-sided Wilcoxon "
        f"signed-rank test on the differences human - generated; {zero}; p-values are exact when "
        "there are no ties or zero differences and otherwise from the normal approximation with "
        f"the tie-corrected variance{continuity} (here: {how}); alpha = {settings.alpha:g}, "
        f"{correction}. The statistic is R+ (R's V), the sum of the ranks of positive "
        "differences; the effect size is the matched-pairs rank-biserial correlation "
        "(R+ - R-) / (R+ + R-)."
    )


def _print_table(table: pd.DataFrame) -> None:
    print(
        f"{'piece':<14}{'n':>4}{'human':>13}{'generated':>13}{'V':>7}{'p':>9}{'p adj':>9}{'r':>7}"
    )
    for row in table.itertuples():
        mark = " *" if row.significant else ""
        print(
            f"{str(row.piece)[:13]:<14}{row.n_pairs:>4}"
            f"{row.mean_human:>7.2f} ±{_sd(row.sd_human):>4}{row.mean_generated:>7.2f} ±{_sd(row.sd_generated):>4}"
            f"{format_value(row.statistic):>7}{row.p_value:>9.4f}{row.p_adjusted:>9.4f}{format_value(row.rank_biserial):>7}{mark}"
        )


def _sd(value: float) -> str:
    return "–" if pd.isna(value) else f"{value:.2f}"


def _csv_with_provenance(table: pd.DataFrame, provenance: dict[str, str]) -> str:
    buffer = io.StringIO()
    buffer.write(header_text(provenance))
    table.to_csv(buffer, index=False, lineterminator="\n", float_format="%.10g")
    return buffer.getvalue()


def analyze_command(args: argparse.Namespace) -> int:
    settings = settings_from(args)
    formats = {f.strip() for f in args.format.split(",") if f.strip()}
    if not formats or formats - set(FORMATS):
        raise InputError(
            f"--format {args.format!r}: expected some of {', '.join(FORMATS)}, comma-separated."
        )
    options = ImportOptions(
        columns=parse_columns(args.columns),
        labels=read_labels(args.labels) if args.labels else {},
        key=Path(args.wide) if args.wide else None,
    )
    frame, facts = read_results(
        args.results, parse_condition_map(args.condition_map), args.keep, options
    )
    flags = rater_flags(frame, settings)
    excluded = flags["participant_id"].tolist() if settings.exclude_flagged else []
    if excluded:
        frame = frame[~frame["participant_id"].isin(excluded)]
        if frame.empty:
            raise InputError(
                f"{args.results}: every participant was flagged; nothing is left to analyse."
            )
    if "left_condition" in frame.columns:
        if settings.mixed_model or args.study:
            raise InputError(
                f"{args.results}: --mixed-model and --study are for ratings of one clip at a "
                "time; a side-by-side study has its own models (Bradley-Terry strengths, the "
                "mean appropriateness score)."
            )
        return _analyze_sides(frame, facts, flags, excluded, settings, formats, args)
    if set(frame["condition"]) != {"human", "generated"} or not is_paired(frame):
        return _analyze_conditions(frame, facts, flags, excluded, settings, formats, args)
    table = per_piece(frame, settings)
    whole = overall(frame, settings)
    power = power_analysis(frame, settings) if settings.power else None
    mixed = _fit_mixed(frame, condition_order(set(frame["condition"])), settings)
    measured = _measure(args, frame, settings)
    sentence = summary_sentence(table, settings)
    participants = int(frame["participant_id"].nunique())
    out = Path(args.out)

    description = (
        f"m2p-eval {__version__} analyze {Path(args.results).name} (sha256 {facts['sha256'][:16]}); "
        f"alpha {settings.alpha:g}, correction {settings.correction}, zeros {settings.zero_method}, "
        f"continuity {'on' if settings.continuity else 'off'}"
    )
    provenance = _provenance(
        facts,
        args,
        settings=(
            f"alpha={settings.alpha:g} correction={settings.correction} zero_method={settings.zero_method} "
            f"continuity={settings.continuity} equivalence_margin={settings.equivalence_margin} "
            f"exclude_flagged={settings.exclude_flagged} seed={settings.seed}"
            + _mixed_setting(settings)
        ),
        difference="human - generated (1 = clearly generated ... 5 = clearly human)",
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".analyze-", dir=out.parent) as staging_name:
        staging = Path(staging_name)
        ordered = list(TABLE_COLUMNS) + [c for c in table.columns if c not in TABLE_COLUMNS]
        (staging / "per_piece.csv").write_text(_csv_with_provenance(table[ordered], provenance))
        (staging / "flags.csv").write_text(
            _csv_with_provenance(
                flags.assign(excluded=flags["participant_id"].isin(excluded)), provenance
            )
        )
        plots.figure3(
            table,
            staging / "figure",
            description,
            settings.alpha,
            settings.correction,
            note=provenance.get("note", ""),
            bars=args.bars,
        )
        plots.answers_figure(whole["answers"], staging / "answers", description)
        by_piece = answers_by_piece(frame)
        plots.answers_figure(by_piece, staging / "answers_by_piece", description)
        if power is not None:
            curves = {f"planned difference {settings.power_difference:g}": power["planned_curve"]}
            for row in power["per_piece"].itertuples():
                curves[f"{row.piece} (observed {row.observed_difference:+.2f})"] = [
                    getattr(row, f"n{n}") for n in POWER_GRID
                ]
            plots.power_figure(POWER_GRID, curves, staging / "power", description)
            (staging / "power.csv").write_text(_csv_with_provenance(power["per_piece"], provenance))
        mixed_blocks = (
            [] if mixed is None else _mixed_section(mixed, frame, staging, provenance, description)
        )
        if measured is not None:
            mixed_blocks += _measures_section(measured, staging, provenance, description)
        blocks = _report_blocks(
            table,
            whole,
            flags,
            excluded,
            power,
            settings,
            facts,
            sentence,
            participants,
            staging,
            args,
            mixed,
            mixed_blocks,
        )
        data = {
            "summary": sentence,
            "settings": provenance,
            "per_piece": table[ordered],
            "overall": {k: v for k, v in whole.items() if k != "answers"},
            "answers": {c: whole["answers"].loc[c].tolist() for c in whole["answers"].index},
            "answers_by_piece": {label: counts.tolist() for label, counts in by_piece.iterrows()},
            "flags": flags,
            "excluded": excluded,
            "input": facts,
            "power": None
            if power is None
            else {
                "grid": list(POWER_GRID),
                "per_piece": power["per_piece"],
                "planned_difference": settings.power_difference,
                "planned_curve": power["planned_curve"],
                "planned_n_for_80": power["planned_n_for_80"],
            },
            "mixed_model": _mixed_data(mixed),
            "measures": None if measured is None else measured[0],
            "software": _versions(),
        }
        write_report(staging, blocks, "Perception study: analysis", formats, data)
        out.mkdir(parents=True, exist_ok=True)
        for path in sorted(staging.iterdir()):
            os.replace(path, out / path.name)
    _print_table(table)
    print(sentence)
    if args.note:
        print(f"note: {args.note}")
    if excluded:
        print(f"excluded {len(excluded)} flagged participant(s): {', '.join(excluded)}")
    elif len(flags):
        print(
            f"{len(flags)} participant(s) flagged (kept; --exclude-failed-checks drops them): see {out / 'flags.csv'}"
        )
    print(
        f"wrote {out}/: per_piece.csv, figure.png/.pdf, answers.png/.pdf, answers_by_piece.png/.pdf, "
        + ", ".join(
            f"report.{f}" if f != "json" else "results.json" for f in FORMATS if f in formats
        )
        + (", power.csv, power.png/.pdf" if power is not None else "")
        + (MIXED_FILES if mixed is not None else "")
        + (MEASURE_FILES if measured is not None else "")
    )
    return 0


def _provenance(facts: dict, args: argparse.Namespace, **entries: str) -> dict[str, str]:
    """The header every output file of one analyze run shares: what made it, from which
    input, ``entries`` (settings, the difference's direction, ...), and the --note line."""
    provenance = {
        "made_by": f"m2p-eval {__version__} analyze",
        "input": f"{facts['path']} (sha256 {facts['sha256']})",
        **entries,
    }
    if args.note:
        provenance["note"] = " ".join(args.note.split())
    return provenance


def _analyze_conditions(frame, facts, flags, excluded, settings, formats, args) -> int:
    """Three or more conditions, or ratings that pair nothing (balanced subsets): per piece an
    omnibus test (Friedman, or Kruskal-Wallis when unpaired) and every pair of conditions with
    Holm's correction (signed-rank, or rank-sum when unpaired), a figure of every condition,
    the counterbalancing (votes per piece and condition), the report."""
    paired = is_paired(frame)
    order = condition_order(set(frame["condition"]))
    if paired:
        omnibus, pairs = compare_conditions(frame, settings)
        test, pair_test, omnibus_name = "Friedman", "signed-rank", "friedman"
        columns = ("n_blocks", "chi2", "kendall_w")
    else:
        omnibus, pairs = compare_unpaired(frame, settings)
        test, pair_test, omnibus_name = "Kruskal-Wallis", "rank-sum", "kruskal"
        columns = ("n_ratings", "h", "epsilon_squared")
    several = len(order) >= 3
    mixed = _fit_mixed(frame, order, settings)
    measured = _measure(args, frame, settings)
    if not several:  # two conditions: the pair's p-value is corrected over the pieces
        pairs["p_holm"] = adjust(pairs["p_value"].to_numpy(), settings.correction)
        pairs["significant"] = pairs["p_holm"] < settings.alpha
        pairs = pairs.rename(columns={"p_holm": "p_adjusted"})
    # two conditions unpaired: the rank-sum test is the piece's test; no omnibus test
    decisive = omnibus if several else pairs
    votes = frame.pivot_table(
        index="piece", columns="condition", values="rating", aggfunc="size", fill_value=0
    )
    votes = votes.reindex(
        index=sorted(votes.index, key=natural_key), columns=order, fill_value=0
    ).reset_index()
    out = Path(args.out)
    description = (
        f"m2p-eval {__version__} analyze {Path(args.results).name} (sha256 {facts['sha256'][:16]}); "
        f"{len(order)} conditions, {'paired' if paired else 'unpaired'}; alpha {settings.alpha:g}, "
        f"correction {settings.correction}"
    )
    provenance = _provenance(
        facts,
        args,
        conditions=", ".join(order),
        design="paired (participants rated several conditions of a piece)"
        if paired
        else "unpaired (each participant rated each piece in one condition)",
        settings=(
            f"alpha={settings.alpha:g} correction={settings.correction} ({test} over pieces) "
            f"pairs=holm within each piece zero_method={settings.zero_method} "
            f"continuity={settings.continuity} exclude_flagged={settings.exclude_flagged}"
            + _mixed_setting(settings)
        ),
        difference="first - second (1 = clearly generated ... 5 = clearly human)",
    )
    differ = decisive.loc[decisive["significant"], "piece"].nunique()
    which = test if several else f"{pair_test}, Holm" if len(order) > 2 else pair_test
    sentence = (
        f"the {len(order)} conditions ({', '.join(order)}) differ for {differ} of "
        f"{len(omnibus)} pieces ({which}, p < {settings.alpha:g}"
        + (f", {settings.correction}" if settings.correction != "none" and several else "")
        + ")"
    )
    participants = int(frame["participant_id"].nunique())
    correction = (
        f", corrected over pieces ({settings.correction})" if settings.correction != "none" else ""
    )
    if paired:
        methods = (
            f"{participants} participants rated the clips of {len(omnibus)} pieces in "
            f"{len(order)} conditions ({', '.join(order)}) on five points (1 = clearly generated, "
            "5 = clearly human). Per piece, a Friedman test compared the conditions over the "
            "participants who rated every condition of that piece (Kendall's W as its effect size)"
            + correction
            + "; every pair of conditions was compared with a Wilcoxon signed-rank test on the "
            "participants who rated both, Holm-corrected over the pairs of the piece; the effect "
            "size is the matched-pairs rank-biserial correlation."
        )
    else:
        methods = (
            f"{participants} participants each rated a balanced subset of the clips of "
            f"{len(omnibus)} pieces in {len(order)} conditions ({', '.join(order)}), each piece "
            "in one condition only, on five points (1 = clearly generated, 5 = clearly human); "
            "the votes per piece and condition are in the table below. Nothing is paired, so per "
            "piece the conditions were compared between participants: "
            + (
                "a Kruskal-Wallis test across the conditions (epsilon squared as its effect "
                f"size){correction}, and "
                if several
                else ""
            )
            + "a two-sided Wilcoxon rank-sum (Mann-Whitney U) test for every pair of conditions "
            "(exact without ties when both groups are under 8, else the normal approximation "
            "with tie and continuity corrections)"
            + (", Holm-corrected over the pairs of the piece" if several else correction)
            + "; the effect size is the rank-biserial correlation 2U / (n1 n2) - 1."
        )
    if mixed is not None:
        methods += _mixed_sentence(mixed)
    tables = {f"{omnibus_name}.csv": omnibus} if several else {}
    tables |= {"pairwise.csv": pairs, "votes.csv": votes}
    tables["flags.csv"] = flags.assign(excluded=flags["participant_id"].isin(excluded))

    def make(staging: Path) -> None:
        marks = decisive.groupby("piece", sort=False)["significant"].any().reset_index()
        marks = marks.set_index("piece").reindex(omnibus["piece"]).reset_index()
        plots.conditions_figure(frame, order, marks, staging / "figure", description)
        blocks = [
            ("h1", "Perception study: analysis"),
            *([("p", "Note: " + provenance["note"])] if args.note else []),
            ("p", sentence[0].upper() + sentence[1:] + "."),
            ("h2", "For a paper"),
            ("p", methods),
        ]
        if several:
            blocks += [("h2", f"Per piece: all conditions ({test})"), ("table", omnibus)]
        blocks += [
            ("img", (staging / "figure.png", "Figure: every condition's ratings per piece")),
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
            *(
                []
                if mixed is None
                else _mixed_section(mixed, frame, staging, provenance, description)
            ),
            *(
                []
                if measured is None
                else _measures_section(measured, staging, provenance, description)
            ),
            ("h2", "Counterbalancing: votes per piece and condition"),
            ("table", votes),
            *_rater_blocks(flags, excluded),
        ]
        data = {
            "summary": sentence,
            "settings": provenance,
            "conditions": order,
            "design": "paired" if paired else "unpaired",
            **({omnibus_name: omnibus} if several else {}),
            "pairwise": pairs,
            "votes": votes,
            "flags": flags,
            "excluded": excluded,
            "input": facts,
            "mixed_model": _mixed_data(mixed),
            "measures": None if measured is None else measured[0],
            "software": _versions(),
        }
        write_report(staging, blocks, "Perception study: analysis", formats, data)

    _write_outputs(out, tables, provenance, make)
    if several:
        n, statistic, effect = columns
        print(f"{'piece':<14}{'n':>4}{statistic:>9}{'p':>9}{'effect':>8}")
        for row in omnibus.to_dict("records"):
            print(
                f"{str(row['piece'])[:13]:<14}{row[n]:>4}{format_value(row[statistic]):>9}"
                f"{format_value(row['p_adjusted']):>9}{format_value(row[effect]):>8}"
            )
    else:
        print(f"{'piece':<14}{'n1':>4}{'n2':>4}{'U':>8}{'p adj':>9}{'r':>7}")
        for row in pairs.itertuples():
            print(
                f"{str(row.piece)[:13]:<14}{row.n_first:>4}{row.n_second:>4}"
                f"{format_value(row.statistic):>8}{format_value(row.p_adjusted):>9}"
                f"{format_value(row.rank_biserial):>7}"
            )
    print(sentence)
    written = [f"{omnibus_name}.csv"] if several else []
    written += ["pairwise.csv", "votes.csv", "flags.csv", "figure.png/.pdf"]
    written += [MIXED_FILES.lstrip(", ")] if mixed is not None else []
    written += [MEASURE_FILES.lstrip(", ")] if measured is not None else []
    written += [f"report.{f}" if f != "json" else "results.json" for f in FORMATS if f in formats]
    print(f"wrote {out}/: {', '.join(written)}")
    return 0


def _never(pairs: pd.DataFrame, condition: str, what: str) -> bool:
    """Whether ``condition`` never ``lost`` (or never ``won``) an answer: no loss and no tie."""
    mine = pairs[(pairs["first"] == condition) | (pairs["second"] == condition)]
    if mine.empty:
        return False
    first = mine["first"] == condition
    wins = mine["first_wins"].where(first, mine["second_wins"])
    losses = mine["second_wins"].where(first, mine["first_wins"])
    other = losses if what == "lost" else wins
    return bool((other == 0).all() and (mine["ties"] == 0).all())


def _rater_blocks(flags: pd.DataFrame, excluded: list[str]) -> list[tuple[str, object]]:
    """The report's "Raters" section: how many were flagged and excluded, and who and why."""
    said = f"{len(flags)} participant(s) flagged" + (
        f", {len(excluded)} excluded." if excluded else " (kept)."
    )
    return [("h2", "Raters"), ("p", said), *([("table", flags)] if len(flags) else [])]


def _write_outputs(out: Path, tables: dict[str, pd.DataFrame], provenance, make) -> None:
    """Write ``tables`` (name -> CSV) and whatever ``make(staging)`` writes into ``out`` as one
    step: into a staging folder beside it first, then moved, so no half-written output stays."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".analyze-", dir=out.parent) as staging_name:
        staging = Path(staging_name)
        for name, table in tables.items():
            (staging / name).write_text(_csv_with_provenance(table, provenance))
        make(staging)
        out.mkdir(parents=True, exist_ok=True)
        for path in sorted(staging.iterdir()):
            os.replace(path, out / path.name)


def _analyze_sides(frame, facts, flags, excluded, settings, formats, args) -> int:
    """A side-by-side design: ``preference`` (which of two conditions looks more human) or,
    with ``matched_side``, ``appropriateness`` (which motion fits the music that plays)."""
    from m2p_eval.analysis.comparisons import BOOTSTRAP, mas_table, pair_table, strengths

    appropriateness = "matched_side" in frame.columns
    design = "appropriateness" if appropriateness else "preference"
    order = condition_order(set(frame["left_condition"]) | set(frame["right_condition"]))
    participants = int(frame["participant_id"].nunique())
    out = Path(args.out)
    description = (
        f"m2p-eval {__version__} analyze {Path(args.results).name} (sha256 {facts['sha256'][:16]}); "
        f"{design}, {len(order)} conditions; alpha {settings.alpha:g}, seed {settings.seed}"
    )
    provenance = _provenance(
        facts,
        args,
        design=design,
        conditions=", ".join(order),
        settings=(
            f"alpha={settings.alpha:g} correction={settings.correction} seed={settings.seed} "
            f"exclude_flagged={settings.exclude_flagged}"
        ),
        answers="1 = left clearly, 2 = left probably, 3 = no preference, 4 = right probably, "
        "5 = right clearly",
    )
    votes = frame.assign(
        pair=[
            a if a == b else " vs ".join(sorted((a, b), key=order.index))
            for a, b in zip(frame["left_condition"], frame["right_condition"], strict=True)
        ]
    ).pivot_table(index="piece", columns="pair", values="rating", aggfunc="size", fill_value=0)
    columns = sorted(votes.columns, key=lambda pair: [order.index(c) for c in pair.split(" vs ")])
    votes = votes.reindex(index=sorted(votes.index, key=natural_key), columns=columns)
    votes = votes.reset_index()
    if appropriateness:
        table = mas_table(frame, order, settings.alpha, settings.correction, settings.seed)
        good = table.loc[table["significant"] & (table["mas"] > 0), "condition"].tolist()
        sentence = (
            f"the matched motion was preferred for {len(good)} of {len(table)} conditions"
            + (f" ({', '.join(good)})" if good else "")
            + f" (sign test, p < {settings.alpha:g}"
            + (f", {settings.correction}" if settings.correction != "none" else "")
            + ")"
        )
        methods = (
            f"{participants} participants saw, side by side with one audio track, the motion a "
            "condition made for the excerpt that plays and the same condition's motion made for "
            "another excerpt (left and right at random), and said which fits the music better "
            "on five points. Each answer was scored towards the matched motion (+2 clearly, +1 "
            "probably, 0 no preference, -1, -2); the mean appropriateness score (MAS, 0 = "
            f"chance) has a 95% interval from {BOOTSTRAP} bootstrap resamples of the participants; "
            "a two-sided sign test compared the answers preferring the matched motion with "
            "those preferring the mismatched one (no preference left out)"
            + (
                f", corrected over conditions ({settings.correction})."
                if settings.correction != "none"
                else "."
            )
        )
        tables = {"appropriateness.csv": table, "votes.csv": votes}
        heading = [("h2", "Mean appropriateness score per condition"), ("table", table)]
        figure_text = (
            "Bars: MAS with bootstrap 95% intervals; * marks conditions whose matched motion "
            "the sign test finds preferred."
        )
        data = {"appropriateness": table}
    else:
        pairs = pair_table(frame, order, settings.alpha)
        fitted = strengths(frame, order, settings.seed)
        best = fitted.sort_values("strength", ascending=False)["condition"].tolist()
        differ = int(pairs["significant"].sum())
        sentence = (
            f"{differ} of {len(pairs)} pairs of conditions differ (sign test, Holm, p < "
            f"{settings.alpha:g}); Bradley-Terry ranks them {' > '.join(best)}"
        )
        methods = (
            f"{participants} participants saw two conditions' motion of the same excerpt side by "
            "side with one audio track (left and right at random) and said which looks more "
            "human on five points (ties allowed). Per pair of conditions, the preference share "
            "counts a tie as half a win for each; a two-sided sign test compared the wins of "
            "each side (ties left out), Holm-corrected over the pairs. Bradley-Terry strengths "
            "(log-odds, centred on 0) are a logistic regression fitted by maximum likelihood to every "
            "answer, with a weak Gaussian prior (0.01 times the sum of squared strengths), "
            f"with 95% percentile intervals from {BOOTSTRAP} bootstrap resamples of the participants "
            f"(seed {settings.seed})."
        )
        tables = {"preference.csv": pairs, "strengths.csv": fitted, "votes.csv": votes}
        unbeaten = [c for c in order if _never(pairs, c, "lost")]
        unbeating = [c for c in order if _never(pairs, c, "won")]
        caveat = []
        if unbeaten or unbeating:
            who = " and ".join(
                f"{', '.join(names)} never {what} a comparison"
                for names, what in ((unbeaten, "lost"), (unbeating, "won"))
                if names
            )
            caveat = [
                (
                    "p",
                    f"Note: {who}; no maximum-likelihood strength exists for such a condition, "
                    "and the one shown is set by the weak prior: it says which way, not how far. "
                    "Read the preference shares.",
                )
            ]
        heading = [
            ("h2", "Bradley-Terry strengths"),
            ("table", fitted),
            *caveat,
            ("h2", "Each pair of conditions"),
            ("table", pairs),
        ]
        figure_text = (
            "Left: how often the row's condition was preferred to the column's (ties split); "
            "green: the row's significantly preferred, red: the column's, grey: neither (sign "
            "test, Holm). Right: Bradley-Terry strengths with bootstrap 95% intervals."
        )
        data = {"preference": pairs, "strengths": fitted}
    tables["flags.csv"] = flags.assign(excluded=flags["participant_id"].isin(excluded))

    def make(staging: Path) -> None:
        if appropriateness:
            plots.appropriateness_figure(table, staging / "figure", description)
        else:
            plots.preference_matrix(pairs, fitted, staging / "figure", description)
        blocks = [
            ("h1", f"Perception study ({design}): analysis"),
            *([("p", "Note: " + provenance["note"])] if args.note else []),
            ("p", sentence[0].upper() + sentence[1:] + "."),
            ("h2", "For a paper"),
            ("p", methods),
            *heading,
            ("img", (staging / "figure.png", f"Figure: the {design} study")),
            ("p", figure_text),
            (
                "h2",
                "Counterbalancing: answers per piece and "
                + ("condition" if appropriateness else "pair"),
            ),
            ("table", votes),
            *_rater_blocks(flags, excluded),
        ]
        report = {
            "summary": sentence,
            "design": design,
            "settings": provenance,
            "conditions": order,
            **data,
            "votes": votes,
            "flags": flags,
            "excluded": excluded,
            "input": facts,
            "software": _versions(),
        }
        write_report(staging, blocks, f"Perception study ({design}): analysis", formats, report)

    _write_outputs(out, tables, provenance, make)
    print(sentence)
    written = [*tables, "figure.png/.pdf"]
    written += [f"report.{f}" if f != "json" else "results.json" for f in FORMATS if f in formats]
    print(f"wrote {out}/: {', '.join(written)}")
    return 0


def answers_by_piece(frame: pd.DataFrame) -> pd.DataFrame:
    """How often each answer 1 to 5 was given, one row a piece and condition ("piece human")."""
    from m2p_eval.analysis.perception import natural_key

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


def _versions() -> dict[str, str]:
    return {
        "m2p-eval": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pandas": pd.__version__,
        "matplotlib": matplotlib.__version__,
    }


def _fit_mixed(frame: pd.DataFrame, order: list[str], settings: AnalysisSettings):
    """The ordinal mixed model of every piece together, when --mixed-model asks for it."""
    if not settings.mixed_model:
        return None
    from m2p_eval.analysis.mixed import MixedSettings, fit_mixed_model

    print(
        f"fitting the ordinal mixed model (NUTS, {MixedSettings().chains} chains x "
        f"{settings.mixed_draws} draws after "
        f"as many warm-up steps, seed {settings.seed}) ...",
        flush=True,
    )
    mixed = MixedSettings(
        warmup=settings.mixed_draws, draws=settings.mixed_draws, seed=settings.seed
    )
    return fit_mixed_model(frame, order, mixed)


def _measure(args: argparse.Namespace, frame: pd.DataFrame, settings: AnalysisSettings):
    """With --study: every clip's measures and their correlations with the ratings."""
    if not args.study:
        return None
    from m2p_eval.analysis.measures import clip_measures, correlations

    print(f"measuring the motion of {args.study}'s clips ...", flush=True)
    return correlations(clip_measures(args.study), frame, settings.seed)


def _measures_section(measured, staging: Path, provenance, description) -> list:
    """The report's section on the objective measures; writes measures.csv,
    measure_correlations.csv and measures.png/.pdf into ``staging``."""
    from m2p_eval.analysis.measures import BOOTSTRAP, MEASURES

    table, clips = measured
    (staging / "measures.csv").write_text(_csv_with_provenance(clips, provenance))
    (staging / "measure_correlations.csv").write_text(_csv_with_provenance(table, provenance))
    plots.measures_figure(clips, table, MEASURES, staging / "measures", description)
    by_clip = table[table["level"] == "clip"].dropna(subset=["tau"])
    best = by_clip.loc[by_clip["tau"].abs().idxmax()] if len(by_clip) else None
    return [
        ("h2", "Objective measures against the ratings"),
        (
            "p",
            f"Each of the {len(clips)} rated clips' motion, recomputed from the study as render "
            "drew it, measured alone (the measure does not know the condition): motion energy "
            "(mean squared joint speed, px²/s²), mean speed, the beat-align scores of its "
            "kinematic accents against the excerpt's note onsets and beats (0.1 s), diversity "
            "of its 1.5 s windows, and each wrist's correlation with the pitch it plays. Kendall "
            f"tau-b with the clips' mean ratings, bootstrap 95% intervals over clips ({BOOTSTRAP} "
            "resamples)"
            + (
                f"; the strongest: {best['measure']} (tau {best['tau']:+.2f}, "
                f"[{best['ci_low']:+.2f}, {best['ci_high']:+.2f}])."
                if best is not None
                else "."
            ),
        ),
        ("table", table),
        ("img", (staging / "measures.png", "Each measure against the clips' mean ratings")),
    ]


def _mixed_setting(settings: AnalysisSettings) -> str:
    """The provenance line's words for the mixed model (none without it, as before)."""
    if not settings.mixed_model:
        return ""
    from m2p_eval.analysis.mixed import MixedSettings

    chains = MixedSettings().chains
    return f" mixed_model=numpyro-nuts chains={chains} draws={settings.mixed_draws} seed={settings.seed}"


def _mixed_sentence(fit) -> str:
    """One sentence for a paper: each condition's effect against the reference."""
    d = fit.diagnostics
    terms = "; ".join(
        f"{row.parameter}: {row.estimate:+.2f} log odds (95% CrI {row.ci_low:+.2f} to "
        f"{row.ci_high:+.2f}; odds ratio {np.exp(row.estimate):.2f})"
        for row in fit.effects().itertuples()
    )
    return (
        " An ordinal (cumulative logit) mixed model of all ratings together, rating ~ condition "
        "+ (1 | participant) + (1 | piece)"
        + (" + (1 | clip)" if fit.clip_term else "")
        + f", fitted by NUTS ({d['chains']} chains x {d['draws']} draws; max R-hat "
        f"{d['max_r_hat']:.3f}, min effective samples {d['min_ess']:.0f}, {d['divergences']} "
        f"divergent transitions), gives {terms}; positive: answers nearer 'clearly human'."
        + (
            " (Its diagnostics warn: see the report's mixed-model section.)"
            if fit.warnings()
            else ""
        )
    )


def _mixed_section(fit, frame: pd.DataFrame, staging: Path, provenance, description) -> list:
    """The report's section on the mixed model; writes mixed_model.csv, mixed_answers.csv and
    mixed_answers.png/.pdf into ``staging``."""
    (staging / "mixed_model.csv").write_text(_csv_with_provenance(fit.parameters, provenance))
    (staging / "mixed_answers.csv").write_text(_csv_with_provenance(fit.answers, provenance))
    observed = (
        frame.groupby("condition")["rating"]
        .value_counts()
        .unstack(fill_value=0)
        .reindex(index=fit.conditions, columns=range(1, 6), fill_value=0)
    )
    rows = []
    for condition in fit.conditions:
        rows += [
            (f"{condition} observed", observed.loc[condition]),
            (f"{condition} model", fit.fitted_shares.loc[condition]),
        ]
    shares = pd.DataFrame([r for _, r in rows], index=[label for label, _ in rows])
    plots.answers_figure(shares, staging / "mixed_answers", description)
    wide = fit.answers.pivot(index="condition", columns="answer", values="estimate")
    low = fit.answers.pivot(index="condition", columns="answer", values="ci_low")
    high = fit.answers.pivot(index="condition", columns="answer", values="ci_high")
    predicted = pd.DataFrame(
        {
            "condition": fit.conditions,
            **{
                f"P({k})": [
                    f"{wide.loc[c, k]:.2f} [{low.loc[c, k]:.2f}, {high.loc[c, k]:.2f}]"
                    for c in fit.conditions
                ]
                for k in ("1", "2", "3", "4", "5")
            },
            "expected answer": [
                f"{wide.loc[c, 'mean']:.2f} [{low.loc[c, 'mean']:.2f}, {high.loc[c, 'mean']:.2f}]"
                for c in fit.conditions
            ],
        }
    )
    d = fit.diagnostics
    warnings = fit.warnings()
    return [
        ("h2", "All pieces together: ordinal mixed model"),
        (
            "p",
            "The five answers are ordered categories, not numbers: a cumulative link (logit) "
            "mixed model, rating ~ condition + (1 | participant) + (1 | piece)"
            + (" + (1 | clip)" if fit.clip_term else "")
            + f", over {d['ratings']} ratings of {d['participants']} participants and "
            f"{d['pieces']} pieces"
            + (f" ({d['clips']} clips)" if fit.clip_term else "")
            + ". An effect is the log odds ratio of a higher answer (nearer 'clearly human') "
            f"than for {fit.reference}, for the same participant and piece; 95% intervals are "
            "equal-tailed posterior quantiles. Priors: effects N(0, 2.5), standard deviations "
            "half-normal(2), the first threshold N(0, 3), the log gaps between thresholds "
            f"N(0, 1). Fitted by NUTS ({d['software']}; {d['chains']} chains, {d['warmup']} "
            f"warm-up steps and {d['draws']} draws each, target acceptance "
            f"{d['target_accept']:g}, seed {d['seed']}) in "
            f"{d['seconds']:.1f} s.",
        ),
        ("table", fit.parameters),
        (
            "p",
            f"Convergence: max R-hat {d['max_r_hat']:.3f} (want <= 1.01), min effective "
            f"samples {d['min_ess']:.0f} (want >= 400), {d['divergences']} divergent "
            "transitions (want 0). "
            + (
                "Warning: " + "; ".join(warnings) + ": do not report these numbers; rerun with "
                "more --mixed-draws."
                if warnings
                else "All within their limits."
            ),
        ),
        (
            "p",
            "What it means on the five-point scale: the predicted answers of a typical "
            "participant for a typical piece (their effects 0), with 95% intervals, and the "
            "expected answer (1-5).",
        ),
        ("table", predicted),
        ("img", (staging / "mixed_answers.png", "Observed and model answer shares")),
        (
            "p",
            "Check of the fit: each condition's observed share of the five answers beside the "
            "share the model expects for these same participants and pieces.",
        ),
    ]


def _mixed_data(fit) -> dict | None:
    """The mixed model in results.json."""
    if fit is None:
        return None
    return {
        "reference": fit.reference,
        "clip_term": fit.clip_term,
        "parameters": fit.parameters,
        "answers": fit.answers,
        "diagnostics": fit.diagnostics,
        "warnings": fit.warnings(),
    }


def _report_blocks(
    table,
    whole,
    flags,
    excluded,
    power,
    settings,
    facts,
    sentence,
    participants,
    staging,
    args,
    mixed=None,
    mixed_blocks=(),
) -> list:
    significant = table.loc[table["significant"], "piece"].tolist()
    blocks: list = [
        ("h1", "Perception study: analysis"),
        *([("p", "Note: " + " ".join(args.note.split()))] if args.note else []),
        ("p", sentence[0].upper() + sentence[1:] + "."),
    ]
    paragraph = methods_text(settings, table, participants)
    paragraph += (
        f" The ratings differed significantly for {len(significant)} of {len(table)} pieces"
        + (f" ({', '.join(significant)})" if significant else "")
        + f" and not for the other {len(table) - len(significant)}. "
        f"Across pieces, a participant's mean difference was {whole['mean_difference']:+.2f} rating points "
        f"(SD {_sd(whole['sd_difference'])}; signed-rank V = {format_value(whole['statistic'])}, "
        f"p = {format_value(whole['p_value'])}, n = {whole['participants']})."
    )
    if settings.equivalence_margin is not None:
        counts = table["equivalence"].value_counts()
        paragraph += (
            f" With an equivalence margin of ±{settings.equivalence_margin:g} rating points (two one-sided "
            f"signed-rank tests), {counts.get('equivalent', 0)} pieces were equivalent, "
            f"{counts.get('different', 0)} different and {counts.get('inconclusive', 0)} inconclusive."
        )
    if mixed is not None:
        paragraph += _mixed_sentence(mixed)
    blocks += [("h2", "For a paper"), ("p", paragraph)]
    shown = table[
        list(TABLE_COLUMNS)
        + (["p_equivalence", "equivalence"] if settings.equivalence_margin else [])
    ]
    blocks += [
        ("h2", "Per piece"),
        ("table", shown),
        ("img", (staging / "figure.png", "Figure: per-piece ratings")),
    ]
    notes = [f"{row.piece}: {row.note}" for row in table.itertuples() if row.note]
    unpaired = [f"{row.piece}: {row.n_unpaired}" for row in table.itertuples() if row.n_unpaired]
    if notes:
        blocks.append(("list", notes))
    bars_text = (
        "Bars: mean opinion score of each condition over all its ratings; error bars: its "
        "Student-t 95% interval"
        if args.bars == "ci"
        else "Bars: mean rating of each condition; error bars: sample standard deviation (n - 1)"
    )
    blocks += [("p", bars_text + "; * marks pieces whose ratings differ at the chosen alpha.")]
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
    blocks += [
        ("h2", "Mean opinion scores"),
        (
            "p",
            "Each condition's mean rating over all its ratings of the piece (not only the paired "
            "ones), with its Student-t 95% confidence interval and the number of votes, as "
            "ITU-T P.800.2 asks. The ratings are ordinal: read the means with the answer "
            "counts below.",
        ),
        ("table", mos),
        *mixed_blocks,
    ]
    if settings.equivalence_margin is not None:
        blocks += [
            ("h2", "Equivalence"),
            (
                "p",
                (
                    "'No significant difference' is not evidence that the motions look alike. Equivalent: both "
                    f"one-sided tests reject a difference of {settings.equivalence_margin:g} rating points or more "
                    "(p_equivalence < alpha). Different: the two-sided test is significant and equivalence is not "
                    "shown. Inconclusive: neither — the study cannot tell these motions apart, nor show they are "
                    "alike."
                ),
            ),
        ]
    answers = whole["answers"].reset_index()
    answers.columns = ["condition"] + [
        f"{k} {label}"
        for k, label in zip(
            range(1, 6),
            (
                "clearly generated",
                "probably generated",
                "can't tell",
                "probably human",
                "clearly human",
            ),
            strict=True,
        )
    ]
    blocks += [
        ("h2", "All pieces together"),
        (
            "p",
            (
                f"Each participant's mean difference (human - generated) over the pieces they rated both clips of: "
                f"{whole['mean_difference']:+.3f} (SD {_sd(whole['sd_difference'])}), signed-rank V = "
                f"{format_value(whole['statistic'])}, p = {format_value(whole['p_value'])} ({whole['method']}), "
                f"rank-biserial r = {format_value(whole['rank_biserial'])}."
            ),
        ),
        ("table", answers),
        ("img", (staging / "answers.png", "Answers per condition")),
        ("h2", "Answers per piece"),
        (
            "p",
            "The ratings are ordinal: the share of each of the five answers, per piece and "
            "condition, is the honest picture of them (the means above summarise it).",
        ),
        ("img", (staging / "answers_by_piece.png", "Answers per piece and condition")),
    ]
    blocks += [
        ("h2", "Raters"),
        (
            "p",
            (
                f"{participants} participants analysed; rules: a failed attention check, the same answer to every "
                f"clip, a median answer under {settings.fast_ms:.0f} ms after the clip ended, a clip watched less "
                f"than {settings.min_watched_fraction:.0%} through. "
                + (
                    f"Excluded (--exclude-failed-checks): {len(excluded)}."
                    if excluded
                    else "Flagged participants are kept unless --exclude-failed-checks is given."
                )
            ),
        ),
    ]
    blocks.append(("table", flags) if len(flags) else ("p", "No participant was flagged."))
    if unpaired:
        blocks.append(
            (
                "p",
                "Left out of a piece for rating only one of its two clips: "
                + ", ".join(unpaired)
                + ".",
            )
        )
    if power is not None:
        planned = power["planned_n_for_80"]
        blocks += [
            ("h2", "Power"),
            (
                "p",
                (
                    f"Studies simulated by drawing participants' paired differences with replacement from these "
                    f"ratings ({settings.simulations} studies per size, seed {settings.seed}). To detect a difference "
                    f"of {settings.power_difference:g} rating points (the observed spread, each piece centred, "
                    f"shifted by it) with 80% power at alpha {settings.alpha:g}, a piece needs "
                    + (
                        f"{planned} participants."
                        if planned
                        else f"more than {POWER_GRID[-1]} participants."
                    )
                    + " Per piece, to detect its observed difference:"
                ),
            ),
            (
                "table",
                power["per_piece"][["piece", "observed_difference", "n_for_80"]].assign(
                    n_for_80=lambda f: f["n_for_80"].map(
                        lambda n: f"> {POWER_GRID[-1]}" if pd.isna(n) else str(int(n))
                    )
                ),
            ),
            ("img", (staging / "power.png", "Power curves")),
        ]
    blocks += [
        ("h2", "Settings and data"),
        (
            "list",
            [
                f"input: {facts['path']} ({facts['rows']} rows, sha256 {facts['sha256']})",
                *[f"input says: {line}" for line in facts["provenance"]],
                f"duplicates dropped (--keep {args.keep}): {facts['duplicates_dropped']}"
                if facts["duplicates_dropped"]
                else "duplicate ratings: none",
                f"alpha {settings.alpha:g}; correction {settings.correction} (raw p-values reported beside it); zero "
                f"differences: {settings.zero_method}; continuity correction: {'on' if settings.continuity else 'off'}",
                f"command: m2p-eval analyze {args.results} -o {args.out}"
                + (f" --correction {settings.correction}" if settings.correction != "none" else "")
                + (
                    f" --equivalence-margin {settings.equivalence_margin:g}"
                    if settings.equivalence_margin
                    else ""
                )
                + (" --exclude-failed-checks" if settings.exclude_flagged else "")
                + (" --power" if settings.power else "")
                + (
                    f" --mixed-model --mixed-draws {settings.mixed_draws}"
                    if settings.mixed_model
                    else ""
                ),
                "software: " + ", ".join(f"{k} {v}" for k, v in _versions().items()),
            ],
        ),
    ]
    return blocks
