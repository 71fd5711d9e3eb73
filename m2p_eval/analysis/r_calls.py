"""Each test of the analysis as the R call that gives the same number (R's stats package), from
the analysis's settings: what the reports print after their methods, so that a reader can check
a p-value in R. ``tests/analysis/test_r_calls.py`` runs every call a report prints through SciPy
and compares it with the report's numbers.

The names in the calls are a piece's data: ``first`` and ``second`` a pair of conditions'
ratings (paired by participant, or each condition's own for the rank-sum test), ``ratings`` one
condition's, ``p`` the raw p-values a correction is over, ``piece`` a data frame of one piece's
``participant_id, condition, rating``.
"""

from __future__ import annotations

from m2p_eval.analysis.settings import AnalysisSettings

#: ``--correction`` as R's ``p.adjust`` names it.
P_ADJUST = {"none": "none", "holm": "holm", "bonferroni": "bonferroni", "fdr_bh": "BH"}
#: The Friedman test of a piece, over the participants who rated every condition.
FRIEDMAN = "friedman.test(rating ~ condition | participant_id, data = piece)"
#: The Kruskal-Wallis test of a piece rated between participants.
KRUSKAL = "kruskal.test(rating ~ condition, data = piece)"
#: The sign test of the side-by-side designs: one side's answers against the other's, no
#: preference left out.
SIGN_TEST = "binom.test(wins, wins + losses, p = 0.5)"


def _flag(on: bool) -> str:
    return "TRUE" if on else "FALSE"


def signed_rank(
    settings: AnalysisSettings,
    first: str = "first",
    second: str | None = "second",
    mu: float | None = None,
    alternative: str = "two.sided",
) -> str:
    """``wilcox.test`` of the paired differences ``first - second``, or of ``first`` against
    ``mu`` (rating points). R drops zero differences; another ``zero_method`` has no R call, and
    the text says so."""
    arguments = [first]
    if second is not None:
        arguments += [second, "paired = TRUE"]
    if mu is not None:
        arguments.append(f"mu = {mu:g}")
    if alternative != "two.sided":
        arguments.append(f'alternative = "{alternative}"')
    arguments.append(f"correct = {_flag(settings.continuity)}")
    call = f"wilcox.test({', '.join(arguments)})"
    if settings.zero_method != "wilcox":
        call += (
            f" (but with zero differences kept by {settings.zero_method}'s rule, which "
            "wilcox.test does not have: it drops them)"
        )
    return call


def rank_sum(settings: AnalysisSettings, first: str = "first", second: str = "second") -> str:
    """``wilcox.test`` of two independent samples (Wilcoxon's rank-sum test)."""
    return f"wilcox.test({first}, {second}, correct = {_flag(settings.continuity)})"


def p_adjust(correction: str) -> str:
    """``p.adjust`` of a correction (``none``: the raw p-values)."""
    return f'p.adjust(p, method = "{P_ADJUST[correction]}")'


def in_r(names: str, *steps: str) -> str:
    """The sentence that ends a methods paragraph: what the calls' ``names`` hold, then each
    step, a call and what it is applied to ("per piece", "over the pieces")."""
    return f"In R ({names}): " + "; ".join(steps) + "."
