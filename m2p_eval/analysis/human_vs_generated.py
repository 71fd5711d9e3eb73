"""The paper's two-condition paired statistics: per-piece signed-rank tests of human against
generated ratings, equivalence, the overall effect and power by simulation.

Differences are ``human - generated`` ratings of one participant for one piece (1 = clearly
generated ... 5 = clearly human), so a positive difference means the recorded motion was rated
more human-like.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.stats import rankdata

from m2p_eval.analysis.corrections import adjust
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.analysis.signed_rank import EXACT_LIMIT, exact_null_counts, signed_rank
from m2p_eval.study.screening import natural_key

#: per_piece's note on a piece that could not be tested.
NOTES = {
    "all differences zero": "every participant gave both clips the same rating: p = 1",
    "no pairs": "no participant rated both clips",
}
POWER_GRID = (6, 8, 10, 12, 15, 18, 20, 25, 30, 40, 50, 60, 80, 100, 150, 200)


def paired(frame: pd.DataFrame) -> tuple[dict[str, pd.DataFrame], dict[str, int]]:
    """Per piece, each participant's human and generated rating side by side; and, per piece,
    how many participants rated only one of the two (left out of that piece)."""
    wide = frame.pivot_table(
        index=["piece", "participant_id"], columns="condition", values="rating", aggfunc="first"
    )
    for condition in ("human", "generated"):
        if condition not in wide.columns:
            wide[condition] = np.nan
    pieces: dict[str, pd.DataFrame] = {}
    unpaired: dict[str, int] = {}
    for piece in sorted(frame["piece"].unique(), key=natural_key):
        rows = wide.loc[piece]
        both = rows.dropna(subset=["human", "generated"])
        pieces[piece] = both[["human", "generated"]].astype(int).reset_index()
        unpaired[piece] = int(len(rows) - len(both))
    return pieces, unpaired


def tost(differences: np.ndarray, margin: float, zero_method: str, continuity: bool) -> float:
    """Paired equivalence (two one-sided signed-rank tests): the p-value for "the differences are
    centred within (-margin, +margin)"; the larger of the two one-sided p-values."""
    d = np.asarray(differences, dtype=float)
    if d.size == 0:
        return 1.0
    lower = signed_rank(d + margin, zero_method, continuity, alternative="greater").p_value
    upper = signed_rank(d - margin, zero_method, continuity, alternative="less").p_value
    return float(max(lower, upper))


def describe(values: np.ndarray) -> tuple[float, float, float]:
    """Mean, sample standard deviation (n - 1), median; nan where undefined."""
    if values.size == 0:
        return math.nan, math.nan, math.nan
    sd = float(np.std(values, ddof=1)) if values.size > 1 else math.nan
    return float(np.mean(values)), sd, float(np.median(values))


def mean_opinion(values: np.ndarray, level: float = 0.95) -> tuple[float, float, float, int]:
    """The mean opinion score of ratings, its Student-t interval (``level``) and the number of
    votes (ITU-T P.800.2); the interval is nan with fewer than two votes."""
    from scipy.stats import t

    n = int(values.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(np.mean(values))
    if n < 2:
        return mean, math.nan, math.nan, n
    half = float(t.ppf(0.5 + level / 2, n - 1) * np.std(values, ddof=1) / math.sqrt(n))
    return mean, mean - half, mean + half, n


def per_piece(frame: pd.DataFrame, settings: AnalysisSettings) -> pd.DataFrame:
    """One row per piece: descriptives, the signed-rank test, effect size, adjusted p, and each
    condition's mean opinion score over all its ratings with a 95% interval and its votes.

    Columns: ``piece, n_pairs, n_unpaired, n_zero`` (participants), ``mean_*, sd_*, median_*``
    (rating points, 1-5, for ``human`` and ``generated``), ``mean_difference`` (human -
    generated), ``statistic`` (R+, R's V), ``r_minus, z, p_value, p_adjusted, significant,
    method`` (exact or normal approximation), ``rank_biserial`` (-1 to 1), ``note``, then
    ``mos_*, mos_low_*, mos_high_*, votes_*`` (ITU-T P.800.2) and, with an equivalence margin,
    ``p_equivalence, equivalence``. The test is Wilcoxon's signed-rank test as R's
    ``wilcox.test`` computes it (:func:`m2p_eval.analysis.signed_rank.signed_rank`).

    >>> from m2p_eval.analysis import AnalysisSettings, example_ratings
    >>> table = per_piece(example_ratings(), AnalysisSettings())
    >>> table[["piece", "n_pairs", "statistic", "rank_biserial", "significant"]]
        piece  n_pairs  statistic  rank_biserial  significant
    0  piece1        6       21.0       1.000000         True
    1  piece2        6       12.0       0.142857        False
    """
    pieces, unpaired = paired(frame)
    votes = frame.groupby(["piece", "condition"])["rating"]
    rows = []
    for piece, pairs in pieces.items():
        human, generated = pairs["human"].to_numpy(), pairs["generated"].to_numpy()
        d = (human - generated).astype(float)
        mean_h, sd_h, median_h = describe(human)
        mean_g, sd_g, median_g = describe(generated)
        if d.size:
            result = signed_rank(d, settings.zero_method, settings.continuity)
            statistic, r_minus, z, p = result.r_plus, result.r_minus, result.z, result.p_value
            method, r = result.method, result.rank_biserial
            n_zero = result.n_zero
        else:
            statistic = r_minus = z = math.nan
            p, method, r, n_zero = 1.0, "no pairs", math.nan, 0
        note = NOTES.get(method, "")
        row = {
            "piece": piece,
            "n_pairs": int(d.size),
            "n_unpaired": unpaired[piece],
            "n_zero": n_zero,
            "mean_human": mean_h,
            "sd_human": sd_h,
            "mean_generated": mean_g,
            "sd_generated": sd_g,
            "median_human": median_h,
            "median_generated": median_g,
            "mean_difference": float(np.mean(d)) if d.size else math.nan,
            "statistic": statistic,
            "r_minus": r_minus,
            "z": z,
            "p_value": p,
            "method": method,
            "rank_biserial": r,
            "note": note,
        }
        row.update(_mos_columns(votes, piece))
        if settings.equivalence_margin is not None:
            row["p_equivalence"] = tost(
                d, settings.equivalence_margin, settings.zero_method, settings.continuity
            )
        rows.append(row)
    table = pd.DataFrame(rows)
    table.insert(
        table.columns.get_loc("method"),
        "p_adjusted",
        adjust(table["p_value"].to_numpy(), settings.correction),
    )
    table.insert(
        table.columns.get_loc("method"), "significant", table["p_adjusted"] < settings.alpha
    )
    if settings.equivalence_margin is not None:
        table["equivalence"] = [
            "equivalent" if pe < settings.alpha else ("different" if sig else "inconclusive")
            for pe, sig in zip(table["p_equivalence"], table["significant"], strict=True)
        ]
    return table


def _mos_columns(votes, piece: str) -> dict[str, float | int]:
    """Each condition's mean opinion score of ``piece``, its 95% interval and its votes."""
    columns: dict[str, float | int] = {}
    for condition in ("human", "generated"):
        ratings = (
            votes.get_group((piece, condition)).to_numpy(float)
            if (piece, condition) in votes.groups
            else np.array([])
        )
        mos, low, high, n = mean_opinion(ratings)
        columns |= {
            f"mos_{condition}": mos,
            f"mos_low_{condition}": low,
            f"mos_high_{condition}": high,
            f"votes_{condition}": n,
        }
    return columns


def overall(frame: pd.DataFrame, settings: AnalysisSettings) -> dict[str, object]:
    """Across pieces: each participant's mean difference (over the pieces they rated both
    clips of), tested against zero with the signed-rank test; and the answers per condition."""
    pieces, _ = paired(frame)
    pairs = pd.concat(pieces.values(), ignore_index=True)  # a participant's pairs over pieces
    means = (pairs["human"] - pairs["generated"]).groupby(pairs["participant_id"]).mean()
    result = (
        signed_rank(means.to_numpy(), settings.zero_method, settings.continuity)
        if len(means)
        else None
    )
    counts = (
        frame.groupby(["condition", "rating"])
        .size()
        .unstack(fill_value=0)
        .reindex(index=["human", "generated"], columns=[1, 2, 3, 4, 5], fill_value=0)
    )
    return {
        "participants": int(len(means)),
        "mean_difference": float(means.mean()) if len(means) else math.nan,
        "sd_difference": float(means.std(ddof=1)) if len(means) > 1 else math.nan,
        "statistic": result.r_plus if result else math.nan,
        "p_value": result.p_value if result else 1.0,
        "method": result.method if result else "no pairs",
        "rank_biserial": result.rank_biserial if result else math.nan,
        "answers": counts,
    }


def signed_rank_p_rows(
    differences: np.ndarray, zero_method: str = "wilcox", continuity: bool = False
) -> np.ndarray:
    """Two-sided p-values of the signed-rank test for each row of ``differences``, each row with
    its own method (exact or normal approximation) chosen as :func:`signed_rank` chooses it."""
    d = np.asarray(differences, dtype=float)
    n_zero = (d == 0).sum(axis=1)
    ranks = rankdata(np.abs(d), axis=1)
    if zero_method == "wilcox":
        ranks = ranks - n_zero[:, None]  # zeros are the smallest |d|: the rest shift down
        signed = np.where(d != 0, ranks, 0.0)
    elif zero_method == "pratt":
        signed = np.where(d != 0, ranks, 0.0)
    else:
        signed = ranks
    r_plus = np.where(d > 0, ranks, 0.0).sum(axis=1)
    if zero_method == "zsplit":
        r_plus += np.where(d == 0, ranks, 0.0).sum(axis=1) / 2
    mean = signed.sum(axis=1) / 2
    variance = (signed**2).sum(axis=1) / 4
    shift = r_plus - mean
    if continuity:
        shift = shift - np.sign(shift) * 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(variance > 0, shift / np.sqrt(variance), 0.0)
    from scipy.stats import norm

    p = np.minimum(1.0, 2 * norm.sf(np.abs(z)))
    p[n_zero == d.shape[1]] = 1.0
    sorted_abs = np.sort(np.abs(d), axis=1)
    ties = (np.diff(sorted_abs, axis=1) == 0).any(axis=1)
    exact_rows = np.flatnonzero((n_zero == 0) & ~ties & (d.shape[1] < EXACT_LIMIT))
    if exact_rows.size:
        counts = exact_null_counts(d.shape[1])
        cumulative = np.cumsum(counts) / 2.0 ** d.shape[1]
        v = np.rint(r_plus[exact_rows]).astype(int)
        lower = cumulative[v]
        upper = 1 - np.where(v > 0, cumulative[np.maximum(v - 1, 0)], 0.0)
        p[exact_rows] = np.minimum(1.0, 2 * np.minimum(lower, upper))
    return p


def power_curve(
    differences: np.ndarray,
    settings: AnalysisSettings,
    grid: tuple[int, ...] = POWER_GRID,
    rng: np.random.Generator | None = None,
) -> list[float]:
    """Power at each n of ``grid``: the share of studies of n participants, drawn with
    replacement from ``differences``, whose two-sided test has p < alpha."""
    rng = rng or np.random.default_rng(settings.seed)
    d = np.asarray(differences, dtype=float)
    if d.size == 0:
        return [math.nan] * len(grid)
    powers = []
    for n in grid:
        sample = rng.choice(d, size=(settings.simulations, n), replace=True)
        p = signed_rank_p_rows(sample, settings.zero_method, settings.continuity)
        powers.append(float(np.mean(p < settings.alpha)))
    return powers


def power_analysis(frame: pd.DataFrame, settings: AnalysisSettings) -> dict[str, object]:
    """Participants needed for 80% power: per piece, to detect its observed difference; and
    for a planned difference of ``power_difference`` rating points, from the observed spread
    (each piece's differences centred on zero, pooled, shifted by the planned difference).

    Power is simulated (``settings.simulations`` studies a size, resampling the differences
    with replacement, each by the two-sided signed-rank test, uncorrected, at
    ``settings.alpha``) for the participant counts of :data:`POWER_GRID`. Returns ``grid``,
    ``per_piece`` (a DataFrame: ``piece, observed_difference`` in rating points, ``n6 ... n200``
    the power 0-1 at each size, ``n_for_80``, empty when no size reaches it), ``planned_curve``
    and ``planned_n_for_80``.

    >>> from m2p_eval.analysis import AnalysisSettings, example_ratings
    >>> power = power_analysis(example_ratings(), AnalysisSettings(simulations=200))
    >>> power["per_piece"][["piece", "observed_difference", "n6", "n_for_80"]]
        piece  observed_difference     n6  n_for_80
    0  piece1             2.166667  1.000       6.0
    1  piece2             0.166667  0.075       NaN
    >>> power["planned_n_for_80"]
    40
    """
    rng = np.random.default_rng(settings.seed)
    pieces, _ = paired(frame)
    per_piece_rows = []
    centred = []
    for piece, pairs in pieces.items():
        d = (pairs["human"] - pairs["generated"]).to_numpy(float)
        curve = power_curve(d, settings, rng=rng)
        per_piece_rows.append(
            {
                "piece": piece,
                "observed_difference": float(np.mean(d)) if d.size else math.nan,
                **{f"n{n}": p for n, p in zip(POWER_GRID, curve, strict=True)},
                "n_for_80": _first_at(curve, 0.8),
            }
        )
        if d.size:
            centred.append(d - d.mean())
    pooled = np.concatenate(centred) if centred else np.zeros(0)
    planned = power_curve(pooled + settings.power_difference, settings, rng=rng)
    return {
        "grid": POWER_GRID,
        "per_piece": pd.DataFrame(per_piece_rows),
        "planned_curve": planned,
        "planned_n_for_80": _first_at(planned, 0.8),
    }


def _first_at(curve: list[float], level: float) -> int | None:
    for n, value in zip(POWER_GRID, curve, strict=True):
        if value >= level:
            return n
    return None
