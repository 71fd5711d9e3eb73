"""Report sections every one-clip design shares: the ordinal mixed model of all pieces
together (``--mixed-model``), the objective measures against the ratings (``--study``), and the
raters flagged; each section gives its report blocks, its tables and its figures."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from m2p_eval.analysis import figures as plots
from m2p_eval.analysis.figures import FigureFiles
from m2p_eval.analysis.report import Block
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.errors import InputError
from m2p_eval.study.survey_texts import RATING_LABELS

Progress = Callable[[str], None]
#: A standard deviation (log odds) whose interval reaches below this may be zero (the prior's
#: floor): a spread of 0.1 log odds moves an answer's probability by about 2 points at most.
NEAR_ZERO_SD = 0.1


@dataclass
class Section:
    """A part of the report and the files it brings: CSV tables by name, figures by stem."""

    blocks: list[Block] = field(default_factory=list)
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: dict[str, FigureFiles] = field(default_factory=dict)

    def __add__(self, other: Section) -> Section:
        return Section(
            self.blocks + other.blocks,
            self.tables | other.tables,
            self.figures | other.figures,
        )


def fit_mixed(
    frame: pd.DataFrame, order: list[str], settings: AnalysisSettings, progress: Progress
):
    """The ordinal mixed model of every piece together, when ``settings.mixed_model`` asks."""
    if not settings.mixed_model:
        return None
    from m2p_eval.analysis.mixed import MixedSettings, fit_mixed_model

    progress(
        f"fitting the ordinal mixed model (NUTS, {MixedSettings().chains} chains x "
        f"{settings.mixed_draws} draws after "
        f"as many warm-up steps, seed {settings.seed}) ..."
    )
    mixed = MixedSettings(
        warmup=settings.mixed_draws,
        draws=settings.mixed_draws,
        seed=settings.seed,
        clip_term=settings.clip_term,
    )
    return fit_mixed_model(frame, order, mixed)


def measure(frame: pd.DataFrame, settings: AnalysisSettings, progress: Progress):
    """With ``settings.study``: every clip's measures and their correlations with the ratings."""
    if not settings.study:
        return None
    from m2p_eval.analysis.measures import clip_measures, correlations

    progress(f"measuring the motion of {settings.study}'s clips ...")
    return correlations(clip_measures(settings.study), frame, settings.seed)


def measures_section(measured, description: str) -> Section:
    """The report's section on the objective measures, with measures.csv,
    measure_correlations.csv and measures.png/.pdf."""
    from m2p_eval.analysis.measures import BOOTSTRAP, MEASURES

    table, clips = measured
    tables = {"measures.csv": clips, "measure_correlations.csv": table}
    figures = {"measures": plots.measures_figure(clips, table, MEASURES, description)}
    by_clip = table[table["level"] == "clip"].dropna(subset=["tau"])
    best = by_clip.loc[by_clip["tau"].abs().idxmax()] if len(by_clip) else None
    blocks = [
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
        ("img", ("measures.png", "Each measure against the clips' mean ratings")),
    ]

    return Section(blocks, tables, figures)


def mixed_setting(settings: AnalysisSettings) -> str:
    """The provenance line's words for the mixed model (none without it, as before)."""
    if not settings.mixed_model:
        return ""
    from m2p_eval.analysis.mixed import MixedSettings

    chains = MixedSettings().chains
    return (
        f" mixed_model=numpyro-nuts chains={chains} draws={settings.mixed_draws} "
        f"seed={settings.seed} clip_term={settings.clip_term}"
    )


def mixed_sentence(fit) -> str:
    """One sentence for a paper: each condition's effect against the reference."""
    d = fit.diagnostics
    terms = "; ".join(
        f"{row.parameter}: {row.estimate:+.2f} log odds (95% CrI {row.ci_low:+.2f} to "
        f"{row.ci_high:+.2f}; odds ratio {np.exp(row.estimate):.2f})"
        for row in fit.effects().itertuples()
    )
    return (
        f" An ordinal (cumulative logit) mixed model of all ratings together, {fit.formula}"
        + f", fitted by NUTS ({d['chains']} chains x {d['draws']} draws; max R-hat "
        f"{d['max_r_hat']:.3f}, min effective samples {d['min_ess']:.0f}, {d['divergences']} "
        f"divergent transitions), gives {terms}; positive: answers nearer '{RATING_LABELS[5]}'."
        + (
            " (Its diagnostics warn: see the report's mixed-model section.)"
            if fit.warnings()
            else ""
        )
    )


def mixed_section(fit, frame: pd.DataFrame, description: str) -> Section:
    """The report's section on the mixed model, with mixed_model.csv, mixed_answers.csv and
    mixed_answers.png/.pdf."""
    predicted = _predicted_answers(fit)
    d = fit.diagnostics
    warnings = fit.warnings()
    blocks = [
        ("h2", "All pieces together: ordinal mixed model"),
        (
            "p",
            "The five answers are ordered categories, not numbers: a cumulative link (logit) "
            f"mixed model, {fit.formula} (as R's ordinal::clmm writes it; piece:condition is "
            "the clip)" + f", over {d['ratings']} ratings of {d['participants']} participants and "
            f"{d['pieces']} pieces"
            + (f" ({d['clips']} clips)" if fit.clip_term else "")
            + f". An effect is the log odds ratio of a higher answer (nearer '{RATING_LABELS[5]}') "
            f"than for {fit.reference}, for the same participant and piece; 95% intervals are "
            "equal-tailed posterior quantiles. An effect's estimate is its posterior mean; a "
            "standard deviation's is its posterior median (mean beside: these posteriors are "
            "skewed). Priors: effects N(0, 2.5), standard deviations "
            "half-normal(2), the first threshold N(0, 3), the log gaps between thresholds "
            f"N(0, 1). Fitted by NUTS ({d['software']}; {d['chains']} chains, {d['warmup']} "
            f"warm-up steps and {d['draws']} draws each, target acceptance "
            f"{d['target_accept']:g}, seed {d['seed']}) in "
            f"{d['seconds']:.1f} s.",
        ),
        ("table", fit.parameters.drop(columns="formula")),
        ("p", _spread_caveat(fit)),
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
        ("img", ("mixed_answers.png", "Observed and model answer shares")),
        (
            "p",
            "Check of the fit: each condition's observed share of the five answers beside the "
            "share the model expects for these same participants and pieces.",
        ),
    ]

    tables = {"mixed_model.csv": fit.parameters, "mixed_answers.csv": fit.answers}
    return Section(blocks, tables, {"mixed_answers": _shares_figure(fit, frame, description)})


def _spread_caveat(fit) -> str:
    """What a standard deviation above zero does and does not say."""
    spreads = fit.parameters[fit.parameters["kind"] == "spread"]
    near_zero = [
        f"{row.parameter} (interval {row.ci_low:.2f} to {row.ci_high:.2f})"
        for row in spreads.itertuples()
        if row.ci_low < NEAR_ZERO_SD
    ]
    text = (
        "The half-normal(2) prior holds every standard deviation's posterior off zero, so a "
        "standard deviation above zero is the prior's floor, not evidence of a spread, unless "
        f"its interval excludes small values (here: below {NEAR_ZERO_SD:g} log odds)"
    )
    if near_zero:
        return text + "; these reach that low, and may be zero: " + ", ".join(near_zero) + "."
    return text + "; none of these reaches that low."


def _shares_figure(fit, frame: pd.DataFrame, description: str) -> FigureFiles:
    """Each condition's observed share of the five answers beside the model's."""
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
    return plots.answers_figure(shares, description)


def _predicted_answers(fit) -> pd.DataFrame:
    """The predicted answers of a typical participant for a typical piece, with intervals."""
    wide = fit.answers.pivot(index="condition", columns="answer", values="estimate")
    low = fit.answers.pivot(index="condition", columns="answer", values="ci_low")
    high = fit.answers.pivot(index="condition", columns="answer", values="ci_high")
    return pd.DataFrame(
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


def mixed_data(fit) -> dict | None:
    """The mixed model in results.json."""
    if fit is None:
        return None
    return {
        "reference": fit.reference,
        "clip_term": fit.clip_term,
        "formula": fit.formula,
        "parameters": fit.parameters,
        "answers": fit.answers,
        "diagnostics": fit.diagnostics,
        "warnings": fit.warnings(),
    }


def rater_blocks(flags: pd.DataFrame, excluded: list[str], flagged: str = "") -> list[Block]:
    """The report's "Raters" section: how many were flagged and excluded, who and why, and
    ``flagged`` (:func:`flagged_sentence`: the conclusion with and without them)."""
    said = f"{len(flags)} participant(s) flagged" + (
        f", {len(excluded)} excluded." if excluded else " (kept)."
    )
    return [
        ("h2", "Raters"),
        ("p", said),
        *([("table", flags)] if len(flags) else []),
        *([("p", flagged + ".")] if flagged else []),
    ]


def flagged_sentence(inputs: Inputs, conclusion: Callable[[pd.DataFrame], str]) -> str:
    """How the conclusion changes without the flagged participants: "N participant(s)
    flagged; with them excluded the conclusion is ...; with them, ..." where ``conclusion``
    states a design's headline for a set of ratings (empty when nobody was flagged)."""
    if not len(inputs.flags):
        return ""
    every, kept = inputs.with_and_without_flagged()

    def said(frame: pd.DataFrame | None) -> str:
        if frame is None:
            return "no participant is left"
        try:
            return conclusion(frame)
        except InputError:  # too few ratings left for the design's tests
            return "too few ratings are left to test"

    return (
        f"{len(inputs.flags)} participant(s) flagged; with them excluded the conclusion is "
        f"{said(kept)}; with them, {said(every)}"
    )


@dataclass(frozen=True)
class Inputs:
    """The ratings one design analyses, after reading and screening: ``frame`` (one row a
    rating, the flagged participants left out when excluded), ``facts`` about the file (path,
    sha256, rows, duplicates dropped, its provenance lines), ``flags`` (participant_id,
    reasons), ``excluded`` (participant ids), ``source`` (the ratings' name as given), ``keep``
    (which duplicate rating was kept, if any), ``unscreened`` (the ratings before any were left
    out)."""

    frame: pd.DataFrame
    facts: dict
    flags: pd.DataFrame
    excluded: list[str]
    settings: AnalysisSettings
    source: str
    progress: Progress
    keep: str | None = None
    unscreened: pd.DataFrame | None = None  # every participant's ratings, the flagged included

    @property
    def participants(self) -> int:
        return int(self.frame["participant_id"].nunique())

    def with_and_without_flagged(self) -> tuple[pd.DataFrame, pd.DataFrame | None]:
        """The ratings with the flagged participants and without them (None: none is left)."""
        flagged = self.flags["participant_id"].astype(str)
        every = self.frame if self.unscreened is None else self.unscreened
        kept = every[~every["participant_id"].astype(str).isin(flagged)]
        return every, (kept if len(kept) else None)

    def flags_table(self) -> pd.DataFrame:
        """flags.csv: each flagged participant, why, and whether they were left out."""
        return self.flags.assign(excluded=self.flags["participant_id"].isin(self.excluded))


def data_blocks(inputs: Inputs, tests: str, command=None) -> list[Block]:
    """The report's "Settings and data": the input (rows, hash, what it says made it), the
    duplicates, the participants' pseudonyms (where the ids were replaced), ``tests`` (the
    tests' settings, in words), ``command`` (the equivalent command line, if given), the
    software."""
    from m2p_eval.analysis.outputs import versions

    facts = inputs.facts
    lines = [
        f"input: {facts['path']} ({facts['rows']} rows, sha256 {facts['sha256']})",
        *[f"input says: {line}" for line in facts["provenance"]],
        f"duplicates dropped (--keep {inputs.keep}): {facts['duplicates_dropped']}"
        if facts["duplicates_dropped"]
        else "duplicate ratings: none",
    ]
    if facts.get("pseudonym_key"):
        lines.append("participants: keyed pseudonyms of the file's ids (HMAC-SHA256)")
    lines += [tests, *([command] if command is not None else [])]
    lines.append("software: " + ", ".join(f"{k} {v}" for k, v in versions().items()))
    return [("h2", "Settings and data"), ("list", lines)]
