"""The R calls each report prints, run through SciPy with R's rules, give the report's numbers.

The report's "In R (...)" sentence is read back from report.md and each call in it translated
here (R 4.2's documented behaviour: ``wilcox.test`` drops zero differences and is exact below 50
without ties or zeros; ``binom.test``'s two-sided p; ``p.adjust``'s methods from their
definitions), then run on each piece's ratings, counted here, and compared with the written
tables.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from m2p_eval.analysis import AnalysisSettings, analyze, write

STEP = re.compile(
    r"^(?P<call>.+\)) (?P<scope>per piece|over the pieces|per pair of conditions|"
    r"over the pairs of a piece|over the pairs|per condition|over the conditions)$"
)


def _report_calls(folder) -> dict[str, str]:
    """scope -> call, from report.md's "In R (...): ..." sentence (a scope named twice, the
    first: the pieces' correction comes before the pairs' in the several-condition text)."""
    text = (folder / "report.md").read_text()
    sentence = re.search(r"In R \([^)]*\): (.*?)\.(?=\s|$)", text).group(1)
    calls: dict[str, str] = {}
    for step in sentence.split("; "):
        found = STEP.match(step)
        assert found, step
        calls.setdefault(found["scope"], found["call"])
    return calls


def _parse(call: str) -> tuple[str, list[str], dict[str, str]]:
    """``f(a, b, k = v)`` -> ("f", ["a", "b"], {"k": "v"}) (no nested calls in ours)."""
    name, inside = re.fullmatch(r"([\w.]+)\((.*)\)", call).groups()
    positional, named = [], {}
    for argument in inside.split(", "):
        key, sep, value = argument.partition(" = ")
        if sep:
            named[key] = value.strip('"')
        else:
            positional.append(argument)
    return name, positional, named


def wilcox_test(x: np.ndarray, y: np.ndarray | None, named: dict[str, str]) -> float:
    """R's ``wilcox.test`` p-value, by its documented rules, through SciPy."""
    correct = named.get("correct", "TRUE") == "TRUE"
    alternative = {"two.sided": "two-sided"}.get(named.get("alternative", "two.sided"))
    alternative = alternative or named["alternative"]
    if y is not None and named.get("paired") != "TRUE":  # two samples: the rank-sum test
        values = np.concatenate([x, y])
        exact = len(x) < 50 and len(y) < 50 and np.unique(values).size == values.size
        method = "exact" if exact else "asymptotic"
        return stats.mannwhitneyu(
            x, y, alternative=alternative, method=method, use_continuity=correct
        ).pvalue
    d = (x - y) if y is not None else x - float(named.get("mu", 0))
    nonzero = d[d != 0]
    exact = nonzero.size < 50 and nonzero.size == d.size
    exact = exact and np.unique(np.abs(nonzero)).size == nonzero.size
    if nonzero.size == 0:
        return 1.0
    if exact:
        return stats.wilcoxon(nonzero, method="exact", alternative=alternative).pvalue
    return stats.wilcoxon(
        d, zero_method="wilcox", correction=correct, method="approx", alternative=alternative
    ).pvalue


def p_adjust(p: np.ndarray, method: str) -> np.ndarray:
    """R's ``p.adjust`` from its definitions (Holm 1979; Benjamini and Hochberg 1995)."""
    m = p.size
    if method == "none":
        return p
    if method == "bonferroni":
        return np.minimum(1, m * p)
    if method == "BH":
        return stats.false_discovery_control(p, method="bh")
    assert method == "holm"
    order = np.argsort(p)
    adjusted = np.empty(m)
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[index]))
        adjusted[index] = running
    return adjusted


def _ratings(conditions, people=14, pieces=3, subsets=False, seed=3) -> pd.DataFrame:
    """Ratings with real differences (the first condition higher), every participant rating
    every condition of a piece, or (``subsets``) one condition a piece."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(people):
        for k in range(pieces):
            shown = [conditions[(p + k) % len(conditions)]] if subsets else conditions
            for c in shown:
                shift = 0.8 if c == conditions[0] else 0.0
                rating = int(np.clip(round(3 + shift + rng.normal(0, 1.1)), 1, 5))
                rows.append((f"p{p:02d}", f"piece{k + 1}", c, rating))
    return pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])


def _wide(frame: pd.DataFrame, piece: str) -> pd.DataFrame:
    return frame[frame.piece == piece].pivot(
        index="participant_id", columns="condition", values="rating"
    )


SETTINGS = [
    AnalysisSettings(correction="holm"),
    AnalysisSettings(correction="fdr_bh", continuity=True),
    AnalysisSettings(correction="bonferroni"),
]


@pytest.mark.parametrize("settings", SETTINGS, ids=["holm", "bh-continuity", "bonferroni"])
def test_the_paired_reports_r_calls_give_its_numbers(settings, tmp_path):
    frame = _ratings(["human", "generated"])
    write(analyze(frame, settings), tmp_path)
    calls = _report_calls(tmp_path)
    table = pd.read_csv(tmp_path / "per_piece.csv", comment="#")
    name, positional, named = _parse(calls["per piece"])
    assert (name, positional) == ("wilcox.test", ["human", "generated"])
    assert named == {"paired": "TRUE", "correct": "TRUE" if settings.continuity else "FALSE"}
    for row in table.itertuples():
        pairs = _wide(frame, row.piece).dropna()
        p = wilcox_test(pairs["human"].to_numpy(float), pairs["generated"].to_numpy(float), named)
        assert row.p_value == pytest.approx(p, rel=1e-9, abs=1e-12), row.piece
    _, _, correction = _parse(calls["over the pieces"])
    adjusted = p_adjust(table["p_value"].to_numpy(), correction["method"])
    np.testing.assert_allclose(table["p_adjusted"], adjusted, rtol=1e-9)


@pytest.mark.parametrize("settings", SETTINGS[:2], ids=["holm", "bh-continuity"])
def test_the_several_condition_reports_r_calls_give_its_numbers(settings, tmp_path):
    frame = _ratings(["human", "beats", "nobeats"])
    write(analyze(frame, settings), tmp_path)
    calls = _report_calls(tmp_path)
    assert calls["per piece"] == "friedman.test(rating ~ condition | participant_id, data = piece)"
    friedman = pd.read_csv(tmp_path / "friedman.csv", comment="#")
    for row in friedman.itertuples():
        blocks = _wide(frame, row.piece).dropna()
        chi2, p = stats.friedmanchisquare(*(blocks[c] for c in blocks.columns))
        assert (row.chi2, row.p_value) == pytest.approx((chi2, p), rel=1e-9, abs=1e-12)
    _, _, correction = _parse(calls["over the pieces"])
    np.testing.assert_allclose(
        friedman["p_adjusted"], p_adjust(friedman["p_value"].to_numpy(), correction["method"])
    )
    pairs = pd.read_csv(tmp_path / "pairwise.csv", comment="#")
    _, _, named = _parse(calls["per pair of conditions"])
    for row in pairs.itertuples():
        both = _wide(frame, row.piece)[[row.first, row.second]].dropna()
        p = wilcox_test(both[row.first].to_numpy(float), both[row.second].to_numpy(float), named)
        assert row.p_value == pytest.approx(p, rel=1e-9, abs=1e-12), (
            row.piece,
            row.first,
            row.second,
        )
    for _, piece in pairs.groupby("piece"):
        np.testing.assert_allclose(piece["p_holm"], p_adjust(piece["p_value"].to_numpy(), "holm"))


@pytest.mark.parametrize("settings", SETTINGS[:2], ids=["holm", "bh-continuity"])
def test_the_between_participants_reports_r_calls_give_its_numbers(settings, tmp_path):
    """Balanced subsets (each participant one condition a piece): Kruskal-Wallis and the
    rank-sum test, --continuity applied to it as to every rank test."""
    frame = _ratings(["human", "beats", "nobeats"], people=30, subsets=True)
    write(analyze(frame, settings), tmp_path)
    calls = _report_calls(tmp_path)
    assert calls["per piece"] == "kruskal.test(rating ~ condition, data = piece)"
    kruskal = pd.read_csv(tmp_path / "kruskal.csv", comment="#")
    for row in kruskal.itertuples():
        piece = frame[frame.piece == row.piece]
        groups = [g["rating"].to_numpy(float) for _, g in piece.groupby("condition")]
        h, p = stats.kruskal(*groups)
        assert (row.h, row.p_value) == pytest.approx((h, p), rel=1e-9, abs=1e-12)
    pairs = pd.read_csv(tmp_path / "pairwise.csv", comment="#")
    name, _, named = _parse(calls["per pair of conditions"])
    assert name == "wilcox.test" and "paired" not in named
    assert named["correct"] == ("TRUE" if settings.continuity else "FALSE")
    for row in pairs.itertuples():
        piece = frame[frame.piece == row.piece]
        x = piece.loc[piece.condition == row.first, "rating"].to_numpy(float)
        y = piece.loc[piece.condition == row.second, "rating"].to_numpy(float)
        assert row.p_value == pytest.approx(wilcox_test(x, y, named), rel=1e-9, abs=1e-12)


def test_the_one_condition_reports_r_calls_give_its_numbers(tmp_path):
    frame = _ratings(["generated"], people=16, pieces=4)
    settings = AnalysisSettings(correction="holm")
    write(analyze(frame, settings), tmp_path)
    calls = _report_calls(tmp_path)
    name, positional, named = _parse(calls["per piece"])
    assert (name, positional, named) == (
        "wilcox.test",
        ["ratings"],
        {"mu": "3", "correct": "FALSE"},
    )
    table = pd.read_csv(tmp_path / "per_piece.csv", comment="#")
    for row in table.itertuples():
        ratings = frame.loc[frame.piece == row.piece, "rating"].to_numpy(float)
        assert row.p_value == pytest.approx(wilcox_test(ratings, None, named), rel=1e-9, abs=1e-12)
    _, _, correction = _parse(calls["over the pieces"])
    np.testing.assert_allclose(
        table["p_adjusted"], p_adjust(table["p_value"].to_numpy(), correction["method"])
    )


def test_a_zero_method_r_has_not_is_said_so(tmp_path):
    frame = _ratings(["human", "generated"])
    write(analyze(frame, AnalysisSettings(zero_method="pratt")), tmp_path)
    text = (tmp_path / "report.md").read_text()
    assert "with zero differences kept by pratt's rule, which wilcox.test does not have" in text


def binom_test(wins: int, losses: int) -> float:
    """R's ``binom.test(wins, wins + losses, p = 0.5)`` two-sided p-value, through SciPy."""
    return stats.binomtest(wins, wins + losses, 0.5).pvalue if wins + losses else 1.0


def test_the_preference_reports_r_calls_give_its_numbers(tmp_path):
    """Wins and losses counted here from the answers (1-2: the left side preferred, 4-5: the
    right), then the report's binom.test and p.adjust."""
    from tests.analysis.test_comparisons import _preference_study

    frame = _preference_study().assign(piece=lambda f: [f"piece{i % 4}" for i in range(len(f))])
    write(analyze(frame, AnalysisSettings()), tmp_path)
    calls = _report_calls(tmp_path)
    assert calls["per pair of conditions"] == "binom.test(wins, wins + losses, p = 0.5)"
    pairs = pd.read_csv(tmp_path / "preference.csv", comment="#")
    for row in pairs.itertuples():
        wins = _wins(frame, row.first, row.second)
        losses = _wins(frame, row.second, row.first)
        assert row.p_value == pytest.approx(binom_test(wins, losses), rel=1e-9, abs=1e-12)
    _, _, correction = _parse(calls["over the pairs"])
    np.testing.assert_allclose(
        pairs["p_holm"], p_adjust(pairs["p_value"].to_numpy(), correction["method"]), rtol=1e-9
    )


def _wins(frame: pd.DataFrame, a: str, b: str) -> int:
    """The answers preferring ``a`` to ``b``: ``a`` on the left and 1 or 2, or on the right and
    4 or 5."""
    left = (frame.left_condition == a) & (frame.right_condition == b) & (frame.rating <= 2)
    right = (frame.right_condition == a) & (frame.left_condition == b) & (frame.rating >= 4)
    return int(left.sum() + right.sum())


def test_the_appropriateness_reports_r_calls_give_its_numbers(tmp_path):
    """The matched motion's wins (answers towards its side) against its losses, per
    condition; corrected over the conditions as the report's p.adjust says."""
    rng = np.random.default_rng(4)
    rows = []
    for p in range(20):
        for piece in range(6):
            for condition, fits in (("beats", 0.75), ("nobeats", 0.5), ("paper", 0.6)):
                side = "left" if (p + piece) % 2 else "right"
                toward = int(rng.choice([1, 2])) * (1 if rng.random() < fits else -1)
                toward = 0 if rng.random() < 0.1 else toward
                rating = 3 - toward if side == "left" else 3 + toward
                rows.append(
                    (f"p{p:02d}", f"piece{piece}", condition, condition, condition, side, rating)
                )
    columns = ["participant_id", "piece", "condition", "left_condition", "right_condition"]
    frame = pd.DataFrame(rows, columns=[*columns, "matched_side", "rating"])
    write(analyze(frame, AnalysisSettings(correction="holm")), tmp_path)
    calls = _report_calls(tmp_path)
    assert calls["per condition"] == "binom.test(wins, wins + losses, p = 0.5)"
    table = pd.read_csv(tmp_path / "appropriateness.csv", comment="#")
    for row in table.itertuples():
        rated = frame[frame.condition == row.condition]
        toward = np.where(rated.matched_side == "left", 3 - rated.rating, rated.rating - 3)
        wins, losses = int((toward > 0).sum()), int((toward < 0).sum())
        assert row.p_value == pytest.approx(binom_test(wins, losses), rel=1e-9, abs=1e-12)
    _, _, correction = _parse(calls["over the conditions"])
    np.testing.assert_allclose(
        table["p_adjusted"], p_adjust(table["p_value"].to_numpy(), correction["method"]), rtol=1e-9
    )


@pytest.mark.parametrize("subsets", [False, True], ids=["paired", "between-participants"])
def test_two_systems_reports_r_calls_give_its_numbers(subsets, tmp_path):
    """Two generated systems (no recorded motion): one test a piece, paired or between
    participants, corrected over the pieces as the report's p.adjust says."""
    frame = _ratings(["beats", "nobeats"], people=30 if subsets else 14, subsets=subsets)
    write(analyze(frame, AnalysisSettings(correction="holm")), tmp_path)
    calls = _report_calls(tmp_path)
    name, positional, named = _parse(calls["per piece"])
    assert (name, positional) == ("wilcox.test", ["first", "second"])
    assert ("paired" in named) is not subsets
    pairs = pd.read_csv(tmp_path / "pairwise.csv", comment="#")
    for row in pairs.itertuples():
        piece = frame[frame.piece == row.piece]
        if subsets:
            x = piece.loc[piece.condition == row.first, "rating"].to_numpy(float)
            y = piece.loc[piece.condition == row.second, "rating"].to_numpy(float)
        else:
            both = _wide(frame, row.piece)[[row.first, row.second]].dropna()
            x, y = both[row.first].to_numpy(float), both[row.second].to_numpy(float)
        assert row.p_value == pytest.approx(wilcox_test(x, y, named), rel=1e-9, abs=1e-12)
    _, _, correction = _parse(calls["over the pieces"])
    np.testing.assert_allclose(
        pairs["p_adjusted"], p_adjust(pairs["p_value"].to_numpy(), correction["method"]), rtol=1e-9
    )
