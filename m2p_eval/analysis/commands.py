"""``m2p-eval analyze results.csv``: its options (``add_analyze``, an argparse table, the one
function here over 80 lines) and the thin layer from them to :func:`m2p_eval.analysis.analyze`
and :func:`m2p_eval.analysis.write`."""

from __future__ import annotations

import argparse

from m2p_eval.analysis.settings import (
    BARS,
    CLIP_TERMS,
    CORRECTIONS,
    ZERO_METHODS,
    AnalysisSettings,
    Reading,
)
from m2p_eval.command import add_command

DEFAULTS = AnalysisSettings()


def add_analyze(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "analyze",
        "the per-piece Wilcoxon signed-rank analysis of results.csv, the paper's figure, a report",
        "m2p-eval analyze results.csv\n"
        "m2p-eval analyze results.csv -o analysis/ --correction holm --equivalence-margin 0.5 --power",
        analyze_command,
        description=(
            "For each piece, compare each participant's rating of the human and the generated clip "
            "with a two-sided Wilcoxon signed-rank test (the paper's analysis); write per_piece.csv, "
            "figure.png/.pdf (the paper's Figure 3), answers.png/.pdf, flags.csv (raters to look "
            "at) and report.md/.html/results.json. Needs only the columns participant_id, piece, "
            "condition, rating."
        ),
    )
    p.add_argument("results", help="the survey's export (results.csv)")
    p.add_argument("-o", "--out", default="analysis", help="output folder (default: %(default)s/)")
    p.add_argument(
        "--alpha",
        type=float,
        default=DEFAULTS.alpha,
        help="significance level (default %(default)s)",
    )
    p.add_argument(
        "--correction",
        choices=CORRECTIONS,
        default=DEFAULTS.correction,
        help="multiple comparisons over pieces (default %(default)s, as the paper)",
    )
    p.add_argument(
        "--zero-method",
        choices=ZERO_METHODS,
        default=DEFAULTS.zero_method,
        help="equal ratings: dropped (wilcox, as R), pratt, or zsplit (default %(default)s)",
    )
    p.add_argument(
        "--continuity",
        action="store_true",
        help="R's continuity correction in the normal approximation",
    )
    p.add_argument(
        "--equivalence-margin",
        type=float,
        default=DEFAULTS.equivalence_margin,
        help="rating points: also test equivalence per piece (TOST)",
    )
    p.add_argument(
        "--exclude-failed-checks",
        action="store_true",
        help="drop flagged raters (failed checks, straight-lining, too fast, unwatched)",
    )
    p.add_argument(
        "--fast-ms",
        type=float,
        default=DEFAULTS.fast_ms,
        help="flag raters whose median answer came sooner than this many milliseconds after "
        "the clip's end (default %(default)s)",
    )
    p.add_argument(
        "--power", action="store_true", help="participants needed for 80%% power, by simulation"
    )
    p.add_argument(
        "--power-difference",
        type=float,
        default=DEFAULTS.power_difference,
        help="the difference (rating points) the power analysis plans for (default %(default)s)",
    )
    p.add_argument(
        "--simulations",
        type=int,
        default=DEFAULTS.simulations,
        help="simulated studies per size (default %(default)s)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=DEFAULTS.seed,
        help="seed of the power simulation, the bootstraps and the mixed model (default %(default)s)",
    )
    p.add_argument(
        "--mixed-model",
        action="store_true",
        help="also fit an ordinal (cumulative link) mixed model of every piece together, by NUTS "
        "(NumPyro): rating ~ condition + (1 | participant) + (1 | piece) + (1 | "
        "piece:condition), in ordinal::clmm's terms, the last (the clip) as --clip-term says",
    )
    p.add_argument(
        "--clip-term",
        choices=CLIP_TERMS,
        default=DEFAULTS.clip_term,
        help="the mixed model's clip term (1 | piece:condition): auto fits it where the design "
        "tells it from the rating noise (some piece in several conditions, a clip rated twice "
        "or more), on and off always and never (default %(default)s)",
    )
    p.add_argument(
        "--mixed-draws",
        type=int,
        default=DEFAULTS.mixed_draws,
        help="the mixed model's NUTS draws a chain, after as many warm-up steps "
        "(default %(default)s, 4 chains)",
    )
    p.add_argument(
        "--study",
        metavar="STUDY.toml",
        help="the study the ratings are of: measure every clip's motion (energy, beat "
        "alignment, diversity, wrists) and rank the measures against the clips' ratings",
    )
    p.add_argument("--condition-map", help="rename conditions, e.g. real=human,model=generated")
    p.add_argument(
        "--columns",
        help="another tool's column names, e.g. participant_id=subject,rating=response",
    )
    p.add_argument(
        "--labels",
        help="a CSV of text,value mapping more text answers to ratings 1-5 (added to the "
        "five answers in English and Japanese, which are always read)",
    )
    p.add_argument(
        "--wide",
        metavar="KEY.csv",
        help="the file is wide (a row a participant, a column a clip); KEY.csv's columns "
        "column, piece, condition say what each answer column is",
    )
    p.add_argument(
        "--pseudonym-key",
        metavar="FILE",
        help="the key of an imported file's participant pseudonyms (default: "
        ".m2p-pseudonym-key beside the ratings, made on first use)",
    )
    p.add_argument(
        "--bars",
        choices=BARS,
        default=BARS[0],
        help="the figure's error bars: sd (the paper's Figure 3) or ci (each condition's mean "
        "opinion score with its 95%% interval) (default %(default)s)",
    )
    p.add_argument(
        "--keep",
        choices=["first", "last"],
        help="which of a participant's duplicate ratings of one clip to keep (default: refuse)",
    )
    p.add_argument("--format", default="md,html,json", help="report formats (default %(default)s)")
    p.add_argument(
        "--note", help="a line shown atop the report and the figure, e.g. 'simulated raters'"
    )


def analyze_command(args: argparse.Namespace) -> int:
    """argparse -> settings -> :func:`analyze` -> :func:`write` -> what the command prints."""
    from m2p_eval.analysis.imports import parse_columns, read_labels
    from m2p_eval.analysis.outputs import parse_formats
    from m2p_eval.analysis.pipeline import analyze
    from m2p_eval.analysis.ratings import parse_condition_map

    formats = parse_formats(args.format)
    settings = AnalysisSettings(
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
        clip_term=args.clip_term,
        study=args.study,
        bars=args.bars,
        note=args.note,
    )
    settings.check()
    reading = Reading(
        columns=parse_columns(args.columns),
        labels=read_labels(args.labels) if args.labels else {},
        condition_map=parse_condition_map(args.condition_map),
        keep=args.keep,
        wide_key=args.wide,
        pseudonym_key=args.pseudonym_key,
    )
    analysis = analyze(
        args.results, settings, reading, progress=lambda line: print(line, flush=True)
    )
    write_and_print(analysis, settings, args.out, formats)
    return 0


def write_and_print(analysis, settings: AnalysisSettings, folder, formats: set[str]) -> None:
    """Write ``analysis`` into ``folder`` and print what ``m2p-eval analyze`` prints: the table,
    the summary, the note, who was flagged or excluded (paired design), the files written."""
    from m2p_eval.analysis.outputs import write

    out = write(analysis, folder, formats)
    for line in analysis.console:
        print(line)
    if analysis.design == "paired":
        _print_flags(analysis, settings, out)
    print(f"wrote {folder}/: {analysis.files(formats)}")


def _print_flags(analysis, settings: AnalysisSettings, out) -> None:
    """The note, and who was flagged or excluded, below the paired design's table."""
    if settings.note:
        print(f"note: {settings.note}")
    if analysis.excluded:
        excluded = analysis.excluded
        print(f"excluded {len(excluded)} flagged participant(s): {', '.join(excluded)}")
    elif len(analysis.flags):
        print(
            f"{len(analysis.flags)} participant(s) flagged (kept; --exclude-failed-checks drops "
            f"them): see {out / 'flags.csv'}"
        )


COMMANDS = {"analyze": add_analyze}
