"""The analysis' settings and their choices, as plain data (no SciPy): the command line reads
its defaults and choices here, so they are written once."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from m2p_eval.errors import InputError
from m2p_eval.study.screening import SCREENING, Limits

#: Corrections for multiple comparisons over pieces.
CORRECTIONS = ("none", "holm", "bonferroni", "fdr_bh")
#: The figure's error bars: the paper's SD, or each mean opinion score's 95% interval.
BARS = ("sd", "ci")
#: What the signed-rank test does with equal ratings (zero differences).
ZERO_METHODS = ("wilcox", "pratt", "zsplit")
#: The mixed model's clip term (1 | piece:condition): where the design identifies it, always, never.
CLIP_TERMS = ("auto", "on", "off")
#: The report's formats: report.md, report.html, results.json.
FORMATS = ("md", "html", "json")


@dataclass(frozen=True)
class AnalysisSettings:
    """What :func:`m2p_eval.analysis.analyze` computes and how it presents it.

    ``alpha``, ``correction``, ``zero_method`` and ``continuity`` are the tests';
    ``equivalence_margin`` (rating points) adds two one-sided tests a piece; ``exclude_flagged``
    drops the participants :mod:`m2p_eval.study.screening` flags; ``power`` simulates
    ``simulations`` studies a size for a ``power_difference`` (rating points); ``mixed_model``
    fits the ordinal mixed model with ``mixed_draws`` NUTS draws a chain; ``study`` (a study.toml)
    measures every clip's motion; ``bars`` is the figure's error bars; ``note`` a line atop the
    report and the figure. ``fast_ms`` is the screening's fast-answer limit in milliseconds; the
    others are :data:`m2p_eval.study.screening.SCREENING`'s.
    """

    alpha: float = 0.05
    correction: str = "none"
    zero_method: str = "wilcox"
    continuity: bool = False
    equivalence_margin: float | None = None
    exclude_flagged: bool = False
    #: a median answer sooner than this after the clip ended is flagged (the screening's limit)
    fast_ms: float = 1000 * SCREENING.fast_answer_s
    power: bool = False
    power_difference: float = 0.5
    simulations: int = 1000
    seed: int = 0
    mixed_model: bool = False
    mixed_draws: int = 1000  # NUTS draws a chain, after as many warm-up steps
    clip_term: str = "auto"  # the mixed model's (1 | piece:condition): auto, on or off
    study: str | Path | None = None
    bars: str = "sd"
    note: str | None = None

    def screening(self) -> Limits:
        """The screening's limits with this analysis' ``fast_ms``."""
        return replace(SCREENING, fast_answer_s=self.fast_ms / 1000)

    def check(self) -> None:
        """Refuse settings no analysis can use, in one sentence naming the option."""
        if not 0 < self.alpha < 1:
            raise InputError(f"--alpha {self.alpha}: expected a number between 0 and 1.")
        margin = self.equivalence_margin
        if margin is not None and not margin > 0:
            raise InputError(
                f"--equivalence-margin {margin}: expected a positive number of rating points."
            )
        if self.simulations < 100:
            raise InputError(f"--simulations {self.simulations}: expected at least 100.")
        if self.mixed_draws < 100:
            raise InputError(f"--mixed-draws {self.mixed_draws}: expected at least 100.")
        for name, value, choices in (
            ("correction", self.correction, CORRECTIONS),
            ("zero-method", self.zero_method, ZERO_METHODS),
            ("bars", self.bars, BARS),
            ("clip-term", self.clip_term, CLIP_TERMS),
        ):
            if value not in choices:
                raise InputError(f"--{name} {value!r}: expected one of {', '.join(choices)}.")


@dataclass(frozen=True)
class Reading:
    """How to read a ratings file (all empty: the survey's own results.csv).

    ``columns``: the file's names for ours (ours -> theirs); ``labels``: answer texts -> 1-5
    (normalised as :func:`m2p_eval.analysis.imports.normalised` does; empty: the five answers
    in English and Japanese); ``condition_map``: a condition's name -> human or generated;
    ``keep``: which of a participant's duplicate ratings of one clip to keep (first, last; None
    refuses duplicates); ``wide_key``: the key file of a wide layout (a row a participant);
    ``pseudonym_key``: the key of an imported file's participant pseudonyms (None: a key file
    beside the ratings, :mod:`m2p_eval.analysis.pseudonyms`).
    """

    columns: dict[str, str] = field(default_factory=dict)
    labels: dict[str, int] = field(default_factory=dict)
    condition_map: dict[str, str] = field(default_factory=dict)
    keep: str | None = None
    wide_key: str | Path | None = None
    pseudonym_key: str | Path | None = None
