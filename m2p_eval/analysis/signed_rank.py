"""The Wilcoxon signed-rank test on paired differences, one sample at a time, saying exactly
what it computed.

The statistic is R+ (``V`` in R's ``wilcox.test``): the sum of the ranks of the positive
differences, ranks of |d| averaged over ties. Zeros are handled by ``zero_method``:

- ``wilcox`` (the default, as R): zeros are dropped before ranking;
- ``pratt``: zeros are ranked with the rest, then left out of the sums;
- ``zsplit``: zeros are ranked and their ranks split half to each sum.

The p-value is exact (the null distribution of R+ counted over all 2^n sign patterns) when there
are fewer than 50 non-zero differences, no ties and no zeros, as R does; otherwise it is the
normal approximation with the null mean and variance of R+ given the ranks (for ``wilcox``,
R's tie-corrected formulas), and, with ``continuity=True``, R's continuity correction (0.5
towards the mean). A sample whose differences are all zero gets
p = 1 and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.stats import norm, rankdata

from m2p_eval.analysis.settings import ZERO_METHODS

EXACT_LIMIT = 50


@dataclass(frozen=True)
class SignedRankResult:
    n: int  # differences given
    n_zero: int
    r_plus: float  # sum of the ranks of positive differences (R's V)
    r_minus: float
    z: float  # nan for the exact method
    p_value: float
    method: str  # "exact", "normal approximation", or "all differences zero"
    ties: bool
    continuity: bool

    @property
    def rank_biserial(self) -> float:
        """Matched-pairs rank-biserial correlation, (R+ - R-) / (R+ + R-), in [-1, 1]."""
        total = self.r_plus + self.r_minus
        return 0.0 if total == 0 else (self.r_plus - self.r_minus) / total


@lru_cache(maxsize=EXACT_LIMIT + 1)
def exact_null_counts(n: int) -> np.ndarray:
    """counts[v] = number of the 2^n sign patterns of ranks 1..n whose positive ranks sum to v."""
    counts = np.zeros(n * (n + 1) // 2 + 1, dtype=np.float64)
    counts[0] = 1.0
    for rank in range(1, n + 1):
        counts[rank:] = counts[rank:] + counts[:-rank].copy()
    return counts


def _exact_p(v: float, n: int, alternative: str) -> float:
    counts = exact_null_counts(n)
    total = 2.0**n
    v_int = int(round(v))
    lower = counts[: v_int + 1].sum() / total  # P(V <= v)
    upper = counts[v_int:].sum() / total  # P(V >= v)
    if alternative == "greater":
        return float(upper)
    if alternative == "less":
        return float(lower)
    return float(min(1.0, 2.0 * min(lower, upper)))


def signed_rank(
    differences: np.ndarray | list[float],
    zero_method: str = "wilcox",
    continuity: bool = False,
    alternative: str = "two-sided",
    method: str = "auto",
) -> SignedRankResult:
    """Test whether the differences are symmetric about zero; see the module for the details."""
    if zero_method not in ZERO_METHODS:
        raise ValueError(f"zero_method must be one of {ZERO_METHODS}, not {zero_method!r}")
    if alternative not in ("two-sided", "greater", "less"):
        raise ValueError(f"alternative must be two-sided, greater or less, not {alternative!r}")
    d = np.asarray(differences, dtype=np.float64).ravel()
    if not np.all(np.isfinite(d)):
        raise ValueError("differences must be finite numbers")
    n_zero = int(np.count_nonzero(d == 0))
    if n_zero == d.size:
        return SignedRankResult(
            int(d.size), n_zero, 0.0, 0.0, math.nan, 1.0, "all differences zero", False, continuity
        )
    kept = d[d != 0] if zero_method == "wilcox" else d
    ranks = rankdata(np.abs(kept))
    r_plus = float(ranks[kept > 0].sum())
    r_minus = float(ranks[kept < 0].sum())
    if zero_method == "zsplit":
        r_plus += float(ranks[kept == 0].sum()) / 2
        r_minus += float(ranks[kept == 0].sum()) / 2
    values, tie_counts = np.unique(np.abs(kept), return_counts=True)
    ties = bool(np.any(tie_counts[values != 0] > 1))
    n_ranked = kept.size
    exact_possible = n_zero == 0 and not ties  # as R: no exact p-value with ties or zeros
    use_exact = exact_possible and (
        method == "exact" or (method == "auto" and n_ranked < EXACT_LIMIT)
    )
    if use_exact:
        p = _exact_p(r_plus, n_ranked, alternative)
        return SignedRankResult(
            int(d.size), n_zero, r_plus, r_minus, math.nan, p, "exact", ties, continuity
        )
    # Moments of R+ under the null (each difference's sign +/- with probability 1/2), given the
    # ranks: with zeros dropped this is R's tie-corrected n(n+1)/4 and
    # n(n+1)(2n+1)/24 - sum(t^3 - t)/48. Pratt's ranked zeros carry no sign; zsplit's count as
    # signed (as scipy.stats.wilcoxon computes it).
    signed = ranks if zero_method == "zsplit" else ranks[kept != 0]
    mean = float(signed.sum()) / 2
    variance = float(np.sum(signed**2)) / 4
    shift = r_plus - mean
    if continuity:
        if alternative == "two-sided":
            shift -= math.copysign(0.5, shift) if shift != 0 else 0.0
        elif alternative == "greater":
            shift -= 0.5
        else:
            shift += 0.5
    z = shift / math.sqrt(variance) if variance > 0 else 0.0
    if alternative == "two-sided":
        p = float(min(1.0, 2 * norm.sf(abs(z))))
    elif alternative == "greater":
        p = float(norm.sf(z))
    else:
        p = float(norm.cdf(z))
    return SignedRankResult(
        int(d.size), n_zero, r_plus, r_minus, z, p, "normal approximation", ties, continuity
    )
