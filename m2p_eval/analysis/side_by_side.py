"""Side-by-side designs: ``preference`` (which of two conditions looks more human) and, with
``matched_side``, ``appropriateness`` (which motion fits the music that plays); the statistics
are :mod:`m2p_eval.analysis.comparisons`'."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from m2p_eval import __version__
from m2p_eval.analysis import figures as plots
from m2p_eval.analysis import r_calls
from m2p_eval.analysis.comparisons import BOOTSTRAP, fit_strengths, mas_table, pair_table
from m2p_eval.analysis.conditions import condition_order
from m2p_eval.analysis.outputs import Analysis, make_provenance, note_blocks, versions
from m2p_eval.analysis.report import Block
from m2p_eval.analysis.sections import Inputs, Section, flagged_sentence, rater_blocks
from m2p_eval.study.screening import natural_key


def analyze_side_by_side(inputs: Inputs) -> Analysis:
    """The analysis of a preference or an appropriateness study."""
    frame, settings = inputs.frame, inputs.settings
    appropriateness = "matched_side" in frame.columns
    design = "appropriateness" if appropriateness else "preference"
    order = condition_order(set(frame["left_condition"]) | set(frame["right_condition"]))
    description = (
        f"m2p-eval {__version__} analyze {Path(inputs.source).name} (sha256 "
        f"{inputs.facts['sha256'][:16]}); {design}, {len(order)} conditions; alpha "
        f"{settings.alpha:g}, seed {settings.seed}"
    )
    provenance = make_provenance(
        inputs.facts,
        settings.note,
        design=design,
        conditions=", ".join(order),
        settings=(
            f"alpha={settings.alpha:g} correction={settings.correction} seed={settings.seed} "
            f"exclude_flagged={settings.exclude_flagged}"
        ),
        answers="1 = left clearly, 2 = left probably, 3 = no preference, 4 = right probably, "
        "5 = right clearly",
    )
    votes = side_votes(frame, order)
    made = (_appropriateness if appropriateness else _preference)(inputs, order, description)
    sentence, methods, figure_text, section, data = made
    flagged = flagged_sentence(
        inputs,
        lambda ratings: (_matched_preferred if appropriateness else _pairs_differing)(
            ratings, order, settings
        ),
    )
    tables = section.tables | {"votes.csv": votes, "flags.csv": inputs.flags_table()}
    blocks: list[Block] = [
        ("h1", f"Perception study ({design}): analysis"),
        *note_blocks(provenance),
        ("p", sentence[0].upper() + sentence[1:] + "."),
        ("h2", "For a paper"),
        ("p", methods),
        *section.blocks,
        ("img", ("figure.png", f"Figure: the {design} study")),
        ("p", figure_text),
        (
            "h2",
            "Counterbalancing: answers per piece and "
            + ("condition" if appropriateness else "pair"),
        ),
        ("table", votes),
        *rater_blocks(inputs.flags, inputs.excluded, flagged),
    ]
    results = {
        "summary": sentence,
        "flagged_conclusion": flagged,
        "design": design,
        "settings": provenance,
        "conditions": order,
        **data,
        "votes": votes,
        "flags": inputs.flags,
        "excluded": inputs.excluded,
        "input": inputs.facts,
        "software": versions(),
    }
    return Analysis(
        design=design,
        summary=sentence,
        title=f"Perception study ({design}): analysis",
        provenance=provenance,
        tables=tables,
        figures=section.figures,
        blocks=blocks,
        results=results,
        flags=inputs.flags,
        excluded=inputs.excluded,
        console=[sentence, *([flagged] if flagged else [])],
        listed=([*tables, "figure.png/.pdf"], []),
    )


def side_votes(frame: pd.DataFrame, order: list[str]) -> pd.DataFrame:
    """The counterbalancing: one row a piece, the answers of each pair of conditions shown
    (``a vs b``, in ``order``), or of each condition (appropriateness: both halves one
    condition's)."""
    votes = frame.assign(
        pair=[
            a if a == b else " vs ".join(sorted((a, b), key=order.index))
            for a, b in zip(frame["left_condition"], frame["right_condition"], strict=True)
        ]
    ).pivot_table(index="piece", columns="pair", values="rating", aggfunc="size", fill_value=0)
    columns = sorted(votes.columns, key=lambda pair: [order.index(c) for c in pair.split(" vs ")])
    votes = votes.reindex(index=sorted(votes.index, key=natural_key), columns=columns)
    return votes.reset_index()


def _appropriateness(inputs: Inputs, order: list[str], description: str) -> tuple:
    """The summary, methods, figure caption, section and results.json part of appropriateness."""
    settings = inputs.settings
    table = mas_table(inputs.frame, order, settings.alpha, settings.correction, settings.seed)
    good = table.loc[table["significant"] & (table["mas"] > 0), "condition"].tolist()
    sentence = (
        f"the matched motion was preferred for {len(good)} of {len(table)} conditions"
        + (f" ({', '.join(good)})" if good else "")
        + f" (sign test, p < {settings.alpha:g}"
        + (f", {settings.correction}" if settings.correction != "none" else "")
        + ")"
    )
    methods = (
        f"{inputs.participants} participants saw, side by side with one audio track, the motion "
        "a condition made for the excerpt that plays and the same condition's motion made for "
        "another excerpt (left and right at random), and said which fits the music better "
        "on five points. Each answer was scored towards the matched motion (+2 clearly, +1 "
        "probably, 0 no preference, -1, -2); the mean appropriateness score (MAS, 0 = "
        f"chance) has a 95% interval from {BOOTSTRAP} bootstrap resamples of the participants; "
        "a two-sided sign test compared the answers preferring the matched motion with "
        "those preferring the mismatched one (no preference left out)"
        + (
            f", corrected over conditions ({settings.correction}). "
            if settings.correction != "none"
            else ". "
        )
        + r_calls.in_r(
            "wins, losses: a condition's answers preferring the matched, the mismatched motion",
            f"{r_calls.SIGN_TEST} per condition",
            f"{r_calls.p_adjust(settings.correction)} over the conditions",
        )
    )
    section = Section(
        [("h2", "Mean appropriateness score per condition"), ("table", table)],
        {"appropriateness.csv": table},
        {"figure": plots.appropriateness_figure(table, description)},
    )
    figure_text = (
        "Bars: MAS with bootstrap 95% intervals; * marks conditions whose matched motion "
        "the sign test finds preferred."
    )
    return sentence, methods, figure_text, section, {"appropriateness": table}


def _preference(inputs: Inputs, order: list[str], description: str) -> tuple:
    """The summary, methods, figure caption, section and results.json part of preference."""
    settings = inputs.settings
    pairs = pair_table(inputs.frame, order, settings.alpha)
    fitted, differences = fit_strengths(inputs.frame, order, settings.seed)
    best = fitted.sort_values("strength", ascending=False)["condition"].tolist()
    differ = int(pairs["significant"].sum())
    sentence = (
        f"{differ} of {len(pairs)} pairs of conditions differ (sign test, Holm, p < "
        f"{settings.alpha:g}); Bradley-Terry ranks them {' > '.join(best)}"
    )
    methods = (
        f"{inputs.participants} participants saw two conditions' motion of the same excerpt "
        "side by side with one audio track (left and right at random) and said which looks more "
        "human on five points (ties allowed). Per pair of conditions, the preference share "
        "counts a tie as half a win for each; a two-sided sign test compared the wins of "
        "each side (ties left out), Holm-corrected over the pairs. Bradley-Terry strengths "
        "(log-odds, centred on 0) are a logistic regression fitted by maximum likelihood to "
        "every answer, with a weak Gaussian prior (0.01 times the sum of squared strengths), "
        f"with 95% percentile intervals from {BOOTSTRAP} bootstrap resamples of the "
        f"participants (seed {settings.seed}); the difference between two strengths (the log "
        "odds that the first is preferred) has its interval from the same resamples, and the "
        "share of them in which it is above 0. "
        + r_calls.in_r(
            "wins, losses: a pair's answers preferring its first, its second condition",
            f"{r_calls.SIGN_TEST} per pair of conditions",
            f"{r_calls.p_adjust('holm')} over the pairs",
        )
    )
    section = Section(
        [
            ("h2", "Bradley-Terry strengths"),
            ("table", fitted),
            *_prior_caveat(pairs, order),
            ("h2", "Differences between strengths"),
            (
                "p",
                "Each pair's difference of strengths (log odds that the first is preferred) "
                "with its participant-bootstrap 95% interval: the quantity to compare two "
                "systems by; the matrix's colours read from it.",
            ),
            ("table", differences),
            ("h2", "Each pair of conditions"),
            ("table", pairs),
        ],
        {
            "preference.csv": pairs,
            "strengths.csv": fitted,
            "strength_differences.csv": differences,
        },
        {"figure": plots.preference_matrix(pairs, fitted, differences, description)},
    )
    figure_text = (
        "Left: how often the row's condition was preferred to the column's (ties split); "
        "green: the row's preferred, red: the column's, grey: neither (the 95% bootstrap "
        "interval of their strength difference excludes 0, or not). Right: Bradley-Terry "
        "strengths with bootstrap 95% intervals."
    )
    data = {"preference": pairs, "strengths": fitted, "strength_differences": differences}
    return sentence, methods, figure_text, section, data


def _matched_preferred(frame: pd.DataFrame, order: list[str], settings) -> str:
    """The appropriateness headline's count for these ratings."""
    table = mas_table(frame, order, settings.alpha, settings.correction, settings.seed)
    good = int((table["significant"] & (table["mas"] > 0)).sum())
    return f"the matched motion preferred for {good} of {len(table)} conditions"


def _pairs_differing(frame: pd.DataFrame, order: list[str], settings) -> str:
    """The preference headline's count for these ratings."""
    pairs = pair_table(frame, order, settings.alpha)
    return f"{int(pairs['significant'].sum())} of {len(pairs)} pairs of conditions differ"


def _prior_caveat(pairs: pd.DataFrame, order: list[str]) -> list[Block]:
    """A note when a condition never lost (or never won): its strength is the prior's."""
    unbeaten = [c for c in order if _never(pairs, c, "lost")]
    unbeating = [c for c in order if _never(pairs, c, "won")]
    if not (unbeaten or unbeating):
        return []
    who = " and ".join(
        f"{', '.join(names)} never {what} a comparison"
        for names, what in ((unbeaten, "lost"), (unbeating, "won"))
        if names
    )
    return [
        (
            "p",
            f"Note: {who}; no maximum-likelihood strength exists for such a condition, "
            "and the one shown is set by the weak prior: it says which way, not how far. "
            "Read the preference shares.",
        )
    ]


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
