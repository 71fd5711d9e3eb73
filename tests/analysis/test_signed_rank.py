"""The signed-rank test against independent references: an exact enumeration of all sign
patterns (written here, not SciPy), R's published results, and SciPy's implementation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.stats import rankdata, wilcoxon

from m2p_eval.analysis.human_vs_generated import signed_rank_p_rows
from m2p_eval.analysis.signed_rank import exact_null_counts, signed_rank


def enumerate_sign_patterns(d):
    """R+ for every one of the 2^n sign patterns of the ranks (Pratt's ranked zeros carry no
    sign), with the observed R+: the null distribution by brute force."""
    d = np.asarray(d, float)
    ranks = rankdata(np.abs(d))
    signed = [r for r, x in zip(ranks, d, strict=True) if x != 0]
    observed = sum(r for r, x in zip(ranks, d, strict=True) if x > 0)
    sums = [
        sum(r for r, s in zip(signed, signs, strict=True) if s)
        for signs in itertools.product((False, True), repeat=len(signed))
    ]
    return np.array(sums), observed


@pytest.mark.parametrize("n", range(1, 13))
def test_exact_null_distribution_equals_the_enumeration(n):
    sums, _ = enumerate_sign_patterns(np.arange(1, n + 1))
    assert np.array_equal(
        exact_null_counts(n), np.bincount(sums.astype(int), minlength=n * (n + 1) // 2 + 1)
    )


def test_exact_p_values_equal_the_enumeration_for_tie_free_samples():
    rng = np.random.default_rng(3)
    for _ in range(60):
        n = int(rng.integers(1, 13))
        d = rng.permutation(np.arange(1, n + 1)) * rng.choice([-1, 1], n) + rng.uniform(
            -0.3, 0.3, n
        )
        sums, observed = enumerate_sign_patterns(d)
        expected = min(
            1.0, 2 * min(np.mean(sums <= observed + 1e-9), np.mean(sums >= observed - 1e-9))
        )
        result = signed_rank(d)
        assert result.method == "exact" and result.r_plus == pytest.approx(observed)
        assert result.p_value == pytest.approx(expected, abs=1e-12)
        greater = signed_rank(d, alternative="greater").p_value
        assert greater == pytest.approx(np.mean(sums >= observed - 1e-9), abs=1e-12)


@pytest.mark.parametrize("zero_method", ["wilcox", "pratt"])
def test_normal_approximation_uses_the_null_moments_of_the_enumeration(zero_method):
    rng = np.random.default_rng(4)
    for _ in range(40):
        d = rng.integers(-3, 4, size=int(rng.integers(4, 13)))
        if not d.any():
            continue
        kept = d[d != 0] if zero_method == "wilcox" else d
        sums, observed = enumerate_sign_patterns(kept)
        z = (observed - sums.mean()) / sums.std()
        result = signed_rank(d, zero_method=zero_method, method="approx")
        assert result.z == pytest.approx(z, abs=1e-9)


def test_published_r_results():
    # R's own example (?wilcox.test; Hollander & Wolfe 1973, p. 29, depression scale):
    # wilcox.test(x, y, paired = TRUE, alternative = "greater") gives V = 40, p-value = 0.01953.
    x = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30]
    y = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29]
    d = np.subtract(x, y)
    assert signed_rank(d, alternative="greater").r_plus == 40
    assert round(signed_rank(d, alternative="greater").p_value, 5) == 0.01953
    assert signed_rank(d).p_value == pytest.approx(2 * 10 / 512)  # P(V >= 40) = 10/512, doubled
    # Ties and a zero (stats.stackexchange.com/q/229760): wilcox.test(before, after,
    # paired = T, correct = F) gives V = 18, p-value = 0.5936 (with R's warnings about both).
    after = [125, 115, 130, 140, 140, 115, 140, 125, 140, 135]
    before = [110, 122, 125, 120, 140, 124, 123, 137, 135, 145]
    d = np.subtract(before, after)
    result = signed_rank(d)
    assert (result.r_plus, result.n_zero, result.method) == (18, 1, "normal approximation")
    assert round(result.p_value, 4) == 0.5936
    # The same with R's default correct = TRUE, worked by hand: n = 9 non-zero, mean 22.5,
    # variance 9*10*19/24 - (2^3 - 2)/48 = 71.125 (one pair of tied |d| = 5),
    # z = (18 - 22.5 + 0.5) / sqrt(71.125) = -0.47430, p = 2 * pnorm(-0.47430) = 0.6353.
    assert round(signed_rank(d, continuity=True).p_value, 4) == 0.6353


def test_agrees_with_scipy_on_the_normal_approximation():
    rng = np.random.default_rng(5)
    for zero_method in ("wilcox", "pratt", "zsplit"):
        for continuity in (False, True):
            for _ in range(100):
                d = rng.integers(-4, 5, size=int(rng.integers(3, 40)))
                if not d.any() or (zero_method != "wilcox" and (d == 0).all()):
                    continue
                ours = signed_rank(d, zero_method, continuity, method="approx").p_value
                theirs = wilcoxon(
                    d, zero_method=zero_method, correction=continuity, method="approx"
                ).pvalue
                assert ours == pytest.approx(theirs, abs=1e-12), (zero_method, continuity, d)


def test_all_zero_differences_give_p_one():
    result = signed_rank([0, 0, 0])
    assert (
        result.p_value == 1.0
        and result.method == "all differences zero"
        and result.rank_biserial == 0
    )
    assert not math.isnan(signed_rank([0, 0, 1]).p_value)


def test_rows_of_a_power_simulation_match_the_one_at_a_time_test():
    rng = np.random.default_rng(6)
    rows = np.vstack(
        [
            rng.integers(-3, 4, size=(200, 9)),
            rng.permutation(np.arange(1, 10))[None] * rng.choice([-1, 1], (20, 9)),
        ]
    )
    for zero_method in ("wilcox", "pratt", "zsplit"):
        for continuity in (False, True):
            batch = signed_rank_p_rows(rows, zero_method, continuity)
            single = [signed_rank(r, zero_method, continuity).p_value for r in rows]
            assert np.allclose(batch, single, atol=1e-12), (zero_method, continuity)
