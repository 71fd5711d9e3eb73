"""More than two conditions (recorded motion and several generated systems): per piece, a
Friedman test across the conditions, over the participants who rated every condition of the
piece, and a signed-rank test for every pair of conditions with Holm's correction over the
pairs of that piece.

The Friedman statistic is SciPy's (ties within a participant get average ranks, with its tie
correction); Kendall's W = chi2 / (n (k - 1)) says how consistently the participants ordered the
conditions (0: not at all, 1: all alike). Pairwise differences are ``first - second`` ratings
(1 = clearly generated ... 5 = clearly human), so a positive difference means the first condition
looked more human; the test is :func:`m2p_eval.analysis.signed_rank.signed_rank` with the
study's zero method, as the paper's analysis uses.

When no participant rated a piece in more than one condition (balanced subsets: ``[survey]
clips_per_participant``), nothing is paired: :func:`compare_unpaired` compares the conditions of
each piece between participants, with a Kruskal-Wallis test (SciPy's, tie-corrected; effect size
epsilon squared = H / (n - 1)) and, for every pair of conditions, a two-sided Wilcoxon rank-sum
(Mann-Whitney U) test (as R's ``wilcox.test``: exact without ties when both samples are under
50, else the normal approximation with the tie correction and, with ``--continuity``, the
continuity correction), Holm-corrected over the pairs of the piece. Its
statistic is U of the first condition; the effect size the rank-biserial correlation
2 U / (n1 n2) - 1 (positive: the first condition rated more human).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd
from scipy.stats import friedmanchisquare, kruskal, mannwhitneyu

from m2p_eval.analysis.corrections import adjust
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.analysis.signed_rank import signed_rank
from m2p_eval.study.screening import natural_key

FRIEDMAN_COLUMNS = (
    "piece",
    "conditions",
    "n_blocks",
    "chi2",
    "p_value",
    "p_adjusted",
    "kendall_w",
    "significant",
)
PAIR_COLUMNS = (
    "piece",
    "first",
    "second",
    "n_pairs",
    "mean_first",
    "mean_second",
    "mean_difference",
    "statistic",
    "p_value",
    "p_holm",
    "significant",
    "rank_biserial",
    "method",
)


KRUSKAL_COLUMNS = (
    "piece",
    "conditions",
    "n_ratings",
    "h",
    "p_value",
    "p_adjusted",
    "epsilon_squared",
    "significant",
)
RANK_SUM_COLUMNS = (
    "piece",
    "first",
    "second",
    "n_first",
    "n_second",
    "mean_first",
    "mean_second",
    "mean_difference",
    "statistic",
    "p_value",
    "p_holm",
    "significant",
    "rank_biserial",
    "method",
)


def is_paired(frame: pd.DataFrame) -> bool:
    """Whether some participant rated some piece in more than one condition."""
    return bool(frame.duplicated(["participant_id", "piece"]).any())


def condition_order(conditions: set[str]) -> list[str]:
    """``human`` first (the reference), then the systems in natural order."""
    return sorted(conditions, key=lambda c: (c != "human", natural_key(c)))


def compare_conditions(
    frame: pd.DataFrame, settings: AnalysisSettings
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(Friedman per piece, signed-rank per pair of conditions and piece) of ratings with
    columns participant_id, piece, condition, rating, each participant rating every condition.

    The first table: ``piece, conditions, n_blocks`` (participants who rated every condition),
    ``chi2, p_value`` (Friedman 1937, as R's ``friedman.test``), ``p_adjusted`` (over the pieces,
    ``settings.correction``), ``kendall_w`` (0-1), ``significant``. The second: ``piece, first,
    second, n_pairs, mean_first, mean_second, mean_difference`` (rating points), ``statistic``
    (R's V), ``p_value`` (Wilcoxon's signed-rank test, as R's ``wilcox.test``), ``p_holm`` (Holm
    1979, over the pairs of a piece), ``significant, rank_biserial, method``.

    >>> import pandas as pd
    >>> from m2p_eval.analysis import AnalysisSettings
    >>> ratings = pd.DataFrame({"participant_id": [f"p{k}" for k in range(6) for _ in range(3)],
    ...     "piece": "piece1", "condition": ["human", "beats", "nobeats"] * 6,
    ...     "rating": [5, 3, 1, 4, 3, 2, 5, 4, 1, 4, 2, 2, 5, 3, 1, 3, 3, 2]})
    >>> omnibus, pairs = compare_conditions(ratings, AnalysisSettings())
    >>> omnibus[["piece", "n_blocks", "chi2", "p_value", "significant"]]
        piece  n_blocks  chi2   p_value  significant
    0  piece1         6  11.0  0.004087         True
    >>> pairs[["first", "second", "statistic", "p_holm"]]
       first   second  statistic    p_holm
    0  human    beats       15.0  0.076868
    1  human  nobeats       21.0  0.076790
    2  beats  nobeats       15.0  0.076868
    """
    order = condition_order(set(frame["condition"]))
    wide = frame.pivot_table(
        index=["piece", "participant_id"], columns="condition", values="rating", aggfunc="first"
    )
    tests, pairs = [], []
    for piece in sorted(frame["piece"].unique(), key=natural_key):
        rows = wide.loc[piece]
        present = [c for c in order if c in rows.columns and rows[c].notna().any()]
        blocks = rows[present].dropna()
        n = len(blocks)
        if len(present) >= 3 and n >= 2 and blocks.nunique(axis=1).gt(1).any():
            chi2, p = friedmanchisquare(*(blocks[c].to_numpy(float) for c in present))
            w = chi2 / (n * (len(present) - 1))
        else:  # too few blocks, or every participant gave one answer to all: nothing to test
            chi2, p, w = np.nan, 1.0, np.nan
        tests.append(
            {
                "piece": piece,
                "conditions": len(present),
                "n_blocks": n,
                "chi2": float(chi2),
                "p_value": float(p),
                "kendall_w": float(w),
            }
        )
        piece_pairs = [
            _signed_rank_row(piece, rows, first, second, settings)
            for first, second in combinations(present, 2)
        ]
        pairs += _holm_within(piece_pairs, settings.alpha)
    friedman = _corrected(pd.DataFrame(tests), settings)
    return friedman[list(FRIEDMAN_COLUMNS)], pd.DataFrame(pairs)[list(PAIR_COLUMNS)]


def _signed_rank_row(
    piece: str, rows: pd.DataFrame, first: str, second: str, settings: AnalysisSettings
) -> dict:
    """One pair of conditions of a piece: its participants' ratings of both (``rows``, one
    column a condition) and their signed-rank test."""
    both = rows[[first, second]].dropna()
    d = (both[first] - both[second]).to_numpy(float)
    if len(d):
        result = signed_rank(d, settings.zero_method, settings.continuity)
        statistic, p_pair = result.r_plus, result.p_value
        effect, method = result.rank_biserial, result.method
    else:
        statistic, p_pair, effect, method = np.nan, 1.0, np.nan, "no pairs"
    return {
        "piece": piece,
        "first": first,
        "second": second,
        "n_pairs": len(d),
        "mean_first": float(both[first].mean()) if len(d) else np.nan,
        "mean_second": float(both[second].mean()) if len(d) else np.nan,
        "mean_difference": float(d.mean()) if len(d) else np.nan,
        "statistic": float(statistic),
        "p_value": float(p_pair),
        "rank_biserial": float(effect),
        "method": method,
    }


def _holm_within(piece_pairs: list[dict], alpha: float) -> list[dict]:
    """A piece's pairs with ``p_holm`` (Holm over that piece's pairs) and ``significant``."""
    holm = adjust([row["p_value"] for row in piece_pairs], "holm")
    for row, p_holm in zip(piece_pairs, holm, strict=True):
        row["p_holm"] = float(p_holm)
        row["significant"] = bool(p_holm < alpha)
    return piece_pairs


def _corrected(tests: pd.DataFrame, settings: AnalysisSettings) -> pd.DataFrame:
    """Per-piece tests with ``p_adjusted`` (over the pieces, ``--correction``), ``significant``."""
    tests["p_adjusted"] = adjust(tests["p_value"].to_numpy(), settings.correction)
    tests["significant"] = tests["p_adjusted"] < settings.alpha
    return tests


def compare_unpaired(
    frame: pd.DataFrame, settings: AnalysisSettings
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(Kruskal-Wallis per piece, rank-sum per pair of conditions and piece) of ratings where
    each participant rated each piece in one condition only.

    The first table: ``piece, conditions, n_ratings, h, p_value`` (Kruskal and Wallis 1952, as
    R's ``kruskal.test``), ``p_adjusted`` (over the pieces), ``epsilon_squared`` (0-1),
    ``significant``. The second: ``piece, first, second, n_first, n_second, mean_first,
    mean_second, mean_difference`` (rating points), ``statistic`` (R's W), ``p_value``
    (Wilcoxon's rank-sum test, as R's ``wilcox.test``; the continuity correction as
    ``settings.continuity`` says),
    ``p_holm`` (Holm 1979, over the pairs of a piece), ``significant, rank_biserial, method``.

    >>> import pandas as pd
    >>> from m2p_eval.analysis import AnalysisSettings
    >>> ratings = pd.DataFrame({"participant_id": [f"p{k}" for k in range(9)],
    ...     "piece": "piece1", "condition": ["human", "beats", "nobeats"] * 3,
    ...     "rating": [5, 3, 1, 4, 3, 2, 5, 2, 1]})
    >>> omnibus, pairs = compare_unpaired(ratings, AnalysisSettings())
    >>> omnibus[["piece", "n_ratings", "h", "p_value"]]
        piece  n_ratings         h   p_value
    0  piece1          9  7.057471  0.029342
    >>> pairs[["first", "second", "statistic", "p_value"]]
       first   second  statistic   p_value
    0  human    beats        9.0  0.043114
    1  human  nobeats        9.0  0.043114
    2  beats  nobeats        8.5  0.067889
    """
    order = condition_order(set(frame["condition"]))
    tests, pairs = [], []
    for piece in sorted(frame["piece"].unique(), key=natural_key):
        rows = frame[frame["piece"] == piece]
        groups = {
            c: rows.loc[rows["condition"] == c, "rating"].to_numpy(float)
            for c in order
            if (rows["condition"] == c).any()
        }
        values = np.concatenate(list(groups.values()))
        n = len(values)
        if len(groups) >= 2 and np.unique(values).size > 1:
            h, p = kruskal(*groups.values())
            epsilon = h / (n - 1)
        else:
            h, p, epsilon = np.nan, 1.0, np.nan
        tests.append(
            {
                "piece": piece,
                "conditions": len(groups),
                "n_ratings": n,
                "h": float(h),
                "p_value": float(p),
                "epsilon_squared": float(epsilon),
            }
        )
        piece_pairs = [
            _rank_sum_row(piece, groups, first, second, settings.continuity)
            for first, second in combinations(order, 2)
        ]
        pairs += _holm_within(piece_pairs, settings.alpha)
    omnibus = _corrected(pd.DataFrame(tests), settings)
    return omnibus[list(KRUSKAL_COLUMNS)], pd.DataFrame(pairs)[list(RANK_SUM_COLUMNS)]


def _rank_sum_row(
    piece: str, groups: dict[str, np.ndarray], first: str, second: str, continuity: bool
) -> dict:
    """One pair of conditions of a piece: the ratings of each (``groups``) and their rank-sum
    test (exact where R's rule allows, else asymptotic, with the continuity correction if
    ``continuity``)."""
    a, b = groups.get(first, np.array([])), groups.get(second, np.array([]))
    if len(a) and len(b) and np.unique(np.concatenate([a, b])).size > 1:
        method = "exact" if _exact(a, b) else "asymptotic"
        result = mannwhitneyu(
            a, b, alternative="two-sided", method=method, use_continuity=continuity
        )
        u, p_pair = float(result.statistic), float(result.pvalue)
        effect = 2 * u / (len(a) * len(b)) - 1
    elif len(a) and len(b):  # every rating the same: no difference to find
        u, p_pair, effect, method = len(a) * len(b) / 2, 1.0, 0.0, "all ratings equal"
    else:
        u, p_pair, effect, method = np.nan, 1.0, np.nan, "no ratings"
    return {
        "piece": piece,
        "first": first,
        "second": second,
        "n_first": len(a),
        "n_second": len(b),
        "mean_first": float(a.mean()) if len(a) else np.nan,
        "mean_second": float(b.mean()) if len(b) else np.nan,
        "mean_difference": float(a.mean() - b.mean()) if len(a) and len(b) else np.nan,
        "statistic": u,
        "p_value": p_pair,
        "rank_biserial": float(effect),
        "method": method,
    }


#: R's rule for an exact rank-sum p-value (``wilcox.test``'s ``exact = NULL``): both samples
#: under 50, and no ties.
EXACT_BELOW = 50


def _exact(a: np.ndarray, b: np.ndarray) -> bool:
    values = np.concatenate([a, b])
    return len(a) < EXACT_BELOW and len(b) < EXACT_BELOW and np.unique(values).size == len(values)
