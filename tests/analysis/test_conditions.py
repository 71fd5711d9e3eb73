"""``analyze`` on three or more conditions (recorded motion and several systems): Friedman per
piece and pairwise signed-rank tests with Holm's correction, against SciPy and a by-hand Holm."""

from __future__ import annotations

import json
from itertools import combinations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import friedmanchisquare, wilcoxon

from m2p_eval.cli import main

CONDITIONS = ("human", "model-beats", "model-no-beats")


def _results(path, seed: int = 3) -> pd.DataFrame:
    """12 participants x 4 pieces x 3 conditions; the recorded motion rated highest, the model
    without beats lowest; some ratings missing (incomplete blocks)."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(12):
        for piece in range(4):
            for shift, condition in zip((1.2, 0.4, -0.6), CONDITIONS, strict=True):
                if rng.random() < 0.08:
                    continue  # not rated (a broken video, a subset)
                rating = int(np.clip(round(3 + shift + rng.normal(0, 1)), 1, 5))
                rows.append((f"p{p:02d}", f"piece{piece + 1}", condition, rating))
    frame = pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])
    path.write_text("# made_by: tests.analysis.test_conditions\n" + frame.to_csv(index=False))
    return frame


def _holm(p: list[float]) -> list[float]:
    """Holm's step-down by its definition: the i-th smallest p times (m - i + 1), never less than
    the one before, capped at 1."""
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    adjusted, running = [0.0] * m, 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def test_three_conditions_friedman_and_holm_agree_with_scipy(tmp_path):
    results = tmp_path / "results.csv"
    frame = _results(results)
    out = tmp_path / "analysis"
    assert main(["analyze", str(results), "-o", str(out)]) == 0
    friedman = pd.read_csv(out / "friedman.csv", comment="#")
    pairs = pd.read_csv(out / "pairwise.csv", comment="#")
    ratings = {(r.piece, r.participant_id, r.condition): r.rating for r in frame.itertuples()}
    for row in friedman.itertuples():
        people = sorted({who for (piece, who, _c) in ratings if piece == row.piece})
        blocks = [
            [ratings[(row.piece, who, c)] for c in CONDITIONS]
            for who in people
            if all((row.piece, who, c) in ratings for c in CONDITIONS)
        ]
        chi2, p = friedmanchisquare(*np.array(blocks, float).T)
        assert row.n_blocks == len(blocks) and row.conditions == 3
        assert row.chi2 == pytest.approx(chi2, rel=1e-8) and row.p_value == pytest.approx(
            p, rel=1e-8
        )
        assert row.kendall_w == pytest.approx(chi2 / (len(blocks) * 2))
        assert row.significant == (row.p_adjusted < 0.05) and row.p_adjusted == row.p_value
    assert friedman["significant"].any()  # the built-in differences are found somewhere
    assert len(pairs) == 4 * 3
    for piece, group in pairs.groupby("piece"):
        assert list(zip(group["first"], group["second"], strict=True)) == list(
            combinations(CONDITIONS, 2)
        )
        for row in group.itertuples():
            both = [
                (ratings[(piece, who, row.first)], ratings[(piece, who, row.second)])
                for (pc, who, c) in ratings
                if pc == piece and c == row.first and (piece, who, row.second) in ratings
            ]
            d = np.array([a - b for a, b in both], float)
            assert row.n_pairs == len(d) and row.mean_difference == pytest.approx(d.mean())
            # exact as R (no zeros, no ties, n < 50), else the tie-corrected normal approximation
            method = "exact" if row.method == "exact" else "asymptotic"
            assert method == "exact" or (d == 0).any() or len(set(np.abs(d))) < len(d)
            reference = wilcoxon(d, zero_method="wilcox", correction=False, method=method)
            assert row.p_value == pytest.approx(reference.pvalue, rel=1e-8)
        assert group["p_holm"].tolist() == pytest.approx(_holm(group["p_value"].tolist()))
    first = pairs[(pairs["first"] == "human") & (pairs["second"] == "model-no-beats")]
    assert (first["mean_difference"] > 0).all()  # recorded motion looked more human
    report = (out / "report.md").read_text()
    for condition in CONDITIONS:
        assert condition in report
    data = json.loads((out / "results.json").read_text())
    assert data["conditions"] == list(CONDITIONS)
    assert (out / "figure.png").stat().st_size > 10_000 and (out / "figure.pdf").exists()


def test_a_correction_over_pieces_applies_to_friedman(tmp_path):
    results = tmp_path / "results.csv"
    _results(results, seed=5)
    out = tmp_path / "analysis"
    assert main(["analyze", str(results), "-o", str(out), "--correction", "holm"]) == 0
    friedman = pd.read_csv(out / "friedman.csv", comment="#")
    assert friedman["p_adjusted"].tolist() == pytest.approx(_holm(friedman["p_value"].tolist()))


def _unpaired(path, conditions=CONDITIONS, people: int = 36, seed: int = 5) -> pd.DataFrame:
    """Balanced subsets as the survey gives them: each participant rates each of 4 pieces once,
    in the condition of a Latin-square rotation; the recorded motion looks most human."""
    rng = np.random.default_rng(seed)
    shifts = dict(zip(conditions, (1.2, 0.2, -0.8), strict=False))
    rows = []
    for p in range(people):
        for piece in range(4):
            condition = conditions[(piece + p) % len(conditions)]
            rating = int(np.clip(round(3 + shifts[condition] + rng.normal(0, 1)), 1, 5))
            rows.append((f"p{p:02d}", f"piece{piece + 1}", condition, rating))
    frame = pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])
    path.write_text("# made_by: tests.analysis.test_conditions\n" + frame.to_csv(index=False))
    return frame


def test_unpaired_ratings_get_kruskal_wallis_and_rank_sum_tests_as_scipy_computes_them(tmp_path):
    from scipy.stats import kruskal, mannwhitneyu

    results = tmp_path / "results.csv"
    frame = _unpaired(results)
    out = tmp_path / "analysis"
    assert main(["analyze", str(results), "-o", str(out)]) == 0
    assert not (out / "friedman.csv").exists()
    omnibus = pd.read_csv(out / "kruskal.csv", comment="#")
    pairs = pd.read_csv(out / "pairwise.csv", comment="#")
    votes = pd.read_csv(out / "votes.csv", comment="#")
    assert votes.set_index("piece")[list(CONDITIONS)].eq(12).all().all()  # 36 people / 3

    def group(piece, condition):
        return frame.loc[(frame.piece == piece) & (frame.condition == condition), "rating"]

    for row in omnibus.itertuples():
        groups = [group(row.piece, c).to_numpy() for c in CONDITIONS]
        h, p = kruskal(*groups)
        assert row.h == pytest.approx(h, rel=1e-8) and row.p_value == pytest.approx(p, rel=1e-8)
        assert row.epsilon_squared == pytest.approx(h / (36 - 1), rel=1e-8)
        assert row.n_ratings == 36
        piece = pairs[pairs["piece"] == row.piece]
        expected = []
        for first, second in combinations(CONDITIONS, 2):
            a, b = (group(row.piece, c) for c in (first, second))
            # as R's wilcox.test(a, b, correct = FALSE): --continuity is off by default
            test = mannwhitneyu(
                a, b, alternative="two-sided", method="asymptotic", use_continuity=False
            )
            got = piece[(piece["first"] == first) & (piece["second"] == second)].iloc[0]
            assert got["statistic"] == test.statistic and got["p_value"] == pytest.approx(
                test.pvalue
            )
            assert got["rank_biserial"] == pytest.approx(2 * test.statistic / (12 * 12) - 1)
            assert got["method"] == "asymptotic"
            expected.append(test.pvalue)
        assert piece["p_holm"].tolist() == pytest.approx(_holm(expected))
    report = json.loads((out / "results.json").read_text())
    assert report["design"] == "unpaired" and "kruskal" in report
    text = (out / "report.md").read_text()
    assert "Kruskal-Wallis" in text and "rank-sum" in text and "votes per piece" in text
    # the recorded motion was built to look most human: found with 12 ratings a cell
    assert omnibus["significant"].sum() >= 3


def test_exact_rank_sum_agrees_with_a_full_enumeration():
    """Small groups without ties: the p-value is the share of all ways to split the pooled
    ratings that give a U at least as far from its mean, enumerated here."""
    from m2p_eval.analysis.conditions import compare_unpaired
    from m2p_eval.analysis.settings import AnalysisSettings

    a, b = [1.0, 2.5, 3.5, 6.0], [4.0, 5.0, 7.0, 8.0, 9.0]  # ratings need not be whole here
    frame = pd.DataFrame(
        {
            "participant_id": [f"p{i}" for i in range(9)],
            "piece": "x",
            "condition": ["human"] * 4 + ["generated"] * 5,
            "rating": a + b,
        }
    )
    _, pairs = compare_unpaired(frame, AnalysisSettings())
    row = pairs.iloc[0]
    pooled = a + b

    def u_of(group):
        return sum((x > y) + 0.5 * (x == y) for x in group for y in pooled if y not in group)

    observed = u_of(a)
    mean = len(a) * len(b) / 2
    splits = list(combinations(pooled, len(a)))
    extreme = sum(abs(u_of(s) - mean) >= abs(observed - mean) - 1e-12 for s in splits)
    assert row["method"] == "exact" and row["statistic"] == observed == 2
    assert row["p_value"] == pytest.approx(extreme / len(splits), rel=1e-12)
