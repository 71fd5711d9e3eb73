"""Side-by-side designs' statistics against independent computations: Bradley-Terry strengths
against a direct maximisation of the likelihood, sign tests against the binomial sum, MAS by
hand, and the participant bootstrap's intervals covering what they should."""

from __future__ import annotations

from math import comb

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import minimize

from m2p_eval.analysis.comparisons import (
    appropriateness_scores,
    mas_table,
    outcomes,
    pair_table,
    strengths,
)

ORDER = ["human", "beats", "nobeats"]


def _answers(rows: list[tuple[str, str, str, int]]) -> pd.DataFrame:
    return pd.DataFrame(
        rows, columns=["participant_id", "left_condition", "right_condition", "rating"]
    )


def _preference_study(seed: int = 1, people: int = 24) -> pd.DataFrame:
    """Every participant compares every pair of conditions twice (both sides), answers drawn
    from a Bradley-Terry model with strengths 1.0, 0.2, -1.2 and a share of ties."""
    truth = dict(zip(ORDER, (1.0, 0.2, -1.2), strict=True))
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(people):
        for a, b in [("human", "beats"), ("human", "nobeats"), ("beats", "nobeats")]:
            for left, right in ((a, b), (b, a)):
                chance_left = 1 / (1 + np.exp(truth[right] - truth[left]))
                if rng.random() < 0.15:
                    rating = 3
                elif rng.random() < chance_left:
                    rating = int(rng.choice([1, 2]))
                else:
                    rating = int(rng.choice([4, 5]))
                rows.append((f"p{p:02d}", left, right, rating))
    return _answers(rows)


def _brute_force_strengths(frame: pd.DataFrame) -> np.ndarray:
    """Maximise sum w_ij log sigma(s_i - s_j) directly (BFGS), a tie half a win each way."""
    index = {c: i for i, c in enumerate(ORDER)}
    wins = np.zeros((3, 3))
    for row in outcomes(frame).itertuples():
        w, lose = index[row.winner], index[row.loser]
        if row.tie:
            wins[w, lose] += 0.5
            wins[lose, w] += 0.5
        else:
            wins[w, lose] += 1

    def negative_log_likelihood(free):
        s = np.concatenate([[0.0], free])
        diff = s[:, None] - s[None, :]
        return float(np.sum(wins * np.logaddexp(0.0, -diff)))

    fit = minimize(negative_log_likelihood, np.zeros(2), method="BFGS", options={"gtol": 1e-10})
    s = np.concatenate([[0.0], fit.x])
    return s - s.mean()


def _choix_strengths(frame: pd.DataFrame, alpha: float) -> np.ndarray:
    """choix's penalised maximum-likelihood fit: a tie as one win each way, a decided answer as
    two wins (the same likelihood as half a win each, doubled; so its alpha is twice PRIOR)."""
    import choix

    index = {c: i for i, c in enumerate(ORDER)}
    data = []
    for row in outcomes(frame).itertuples():
        w, lose = index[row.winner], index[row.loser]
        data += [(w, lose), (lose, w)] if row.tie else [(w, lose), (w, lose)]
    params = choix.opt_pairwise(len(ORDER), data, alpha=alpha, tol=1e-10)
    return params - params.mean()


@pytest.mark.slow  # two bootstraps of 2,000 fits
def test_bradley_terry_strengths_are_the_maximum_likelihood_fit():
    from m2p_eval.analysis.comparisons import PRIOR

    frame = _preference_study()
    table = strengths(frame, ORDER, seed=0)
    assert table["condition"].tolist() == ORDER
    assert table["strength"].to_numpy() == pytest.approx(
        _choix_strengths(frame, 2 * PRIOR), abs=1e-5
    )
    # the prior barely moves it from the plain maximum-likelihood fit
    assert table["strength"].to_numpy() == pytest.approx(_brute_force_strengths(frame), abs=0.01)
    assert table["strength"].sum() == pytest.approx(0.0, abs=1e-9)
    # the intervals hold the estimate and keep the conditions apart, as the model was built
    assert (table["strength_low"] < table["strength"]).all()
    assert (table["strength"] < table["strength_high"]).all()
    assert table["strength_low"][0] > table["strength_high"][2]
    assert table["answers"].tolist() == [24 * 4] * 3
    again = strengths(frame, ORDER, seed=0)
    pd.testing.assert_frame_equal(table, again)  # seeded: the same intervals


def test_pair_shares_and_sign_tests_by_hand():
    rows = [("p1", "human", "beats", r) for r in (1, 1, 2, 3, 4)]  # human: 3 wins, 1 tie, 1 loss
    rows += [("p2", "beats", "human", r) for r in (5, 5, 3)]  # human on the right: 2 wins, 1 tie
    rows += [("p3", "beats", "nobeats", r) for r in (2, 2)]
    table = pair_table(_answers(rows), ORDER, alpha=0.05)
    first = table.iloc[0]
    assert (first["first"], first["second"], first["n"]) == ("human", "beats", 8)
    assert (first["first_wins"], first["ties"], first["second_wins"]) == (5, 2, 1)
    assert first["first_share"] == pytest.approx((5 + 1) / 8)
    # two-sided sign test of 5 wins against 1 loss: P(X <= 1 or X >= 5), X ~ Bin(6, 1/2)
    by_hand = sum(comb(6, k) for k in (0, 1, 5, 6)) / 2**6
    assert first["p_value"] == pytest.approx(by_hand)
    second = table.iloc[1]
    assert (second["first"], second["second"], second["first_wins"]) == ("beats", "nobeats", 2)
    assert second["p_value"] == pytest.approx(0.5)  # 2 of 2: 2 * 1/4
    assert table["p_holm"].tolist() == pytest.approx(
        [min(1, 2 * min(by_hand, 0.5)), max(min(1, 2 * min(by_hand, 0.5)), 0.5)]
    )


def test_mean_appropriateness_score_by_hand():
    rows = [
        # matched left: rating 1 = clearly matched (+2), 2 = +1, 3 = 0, 5 = -2
        ("p1", "beats", 1, "left"),
        ("p1", "beats", 2, "left"),
        ("p2", "beats", 3, "left"),
        ("p2", "beats", 5, "left"),
        # matched right: rating 5 = +2, 4 = +1
        ("p3", "beats", 5, "right"),
        ("p3", "beats", 4, "right"),
        ("p1", "nobeats", 2, "right"),  # -1
        ("p2", "nobeats", 4, "right"),  # +1
    ]
    frame = pd.DataFrame(rows, columns=["participant_id", "condition", "rating", "matched_side"])
    assert appropriateness_scores(frame).tolist() == [2, 1, 0, -2, 2, 1, -1, 1]
    table = mas_table(frame, ["beats", "nobeats"], 0.05, "none", seed=0).set_index("condition")
    assert table.loc["beats", "mas"] == pytest.approx((2 + 1 + 0 - 2 + 2 + 1) / 6)
    assert table.loc["nobeats", "mas"] == pytest.approx(0.0)
    beats = table.loc["beats"]
    assert (beats["matched_wins"], beats["ties"], beats["mismatched_wins"]) == (4, 1, 1)
    assert beats["matched_share"] == pytest.approx(4.5 / 6)
    assert beats["p_value"] == pytest.approx(sum(comb(5, k) for k in (0, 1, 4, 5)) / 2**5)
    # the bootstrap resamples participants: p1 (+3 over 2), p2 (-2 over 2), p3 (+3 over 2)
    assert -1.0 <= beats["mas_low"] <= beats["mas"] <= beats["mas_high"] <= 1.5


def _write(path, frame: pd.DataFrame) -> None:
    path.write_text("# made_by: tests.analysis.test_comparisons\n" + frame.to_csv(index=False))


@pytest.mark.slow  # an analysis with its bootstrap and figures
def test_analyze_a_preference_study_end_to_end(tmp_path, capsys):
    from m2p_eval.cli import main

    frame = _preference_study().assign(piece=lambda f: [f"piece{i % 4}" for i in range(len(f))])
    results = tmp_path / "results.csv"
    _write(results, frame)
    out = tmp_path / "analysis"
    assert main(["analyze", str(results), "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert "Bradley-Terry ranks them human > beats > nobeats" in said
    fitted = pd.read_csv(out / "strengths.csv", comment="#")
    assert fitted["strength"].to_numpy() == pytest.approx(_brute_force_strengths(frame), abs=0.01)
    pairs = pd.read_csv(out / "preference.csv", comment="#")
    assert pairs.set_index(["first", "second"]).loc[("human", "nobeats"), "significant"]
    assert (out / "figure.png").stat().st_size > 10_000 and (out / "figure.pdf").exists()
    votes = pd.read_csv(out / "votes.csv", comment="#")
    assert votes.drop(columns="piece").to_numpy().sum() == len(frame)
    text = (out / "report.md").read_text()
    assert "Bradley-Terry strengths" in text and "sign test" in text


def test_analyze_an_appropriateness_study_end_to_end(tmp_path, capsys):
    """A system whose motion follows the music and one that ignores it: MAS recovers which."""
    from m2p_eval.cli import main

    rng = np.random.default_rng(4)
    rows = []
    for p in range(20):
        for piece in range(6):
            for condition, fits in (("beats", 0.75), ("nobeats", 0.5)):
                side = "left" if (p + piece) % 2 else "right"
                pick_matched = rng.random() < fits
                toward_matched = (
                    int(rng.choice([1, 2])) if pick_matched else -int(rng.choice([1, 2]))
                )
                rating = 3 - toward_matched if side == "left" else 3 + toward_matched
                rows.append(
                    (f"p{p:02d}", f"piece{piece}", condition, condition, condition, side, rating)
                )
    columns = ["participant_id", "piece", "condition", "left_condition", "right_condition"]
    frame = pd.DataFrame(rows, columns=[*columns, "matched_side", "rating"])
    results = tmp_path / "results.csv"
    _write(results, frame)
    out = tmp_path / "analysis"
    assert main(["analyze", str(results), "-o", str(out)]) == 0
    table = pd.read_csv(out / "appropriateness.csv", comment="#").set_index("condition")
    scores = appropriateness_scores(frame)
    for condition in ("beats", "nobeats"):
        assert table.loc[condition, "mas"] == pytest.approx(
            scores[frame.condition == condition].mean()
        )
    assert table.loc["beats", "significant"] and table.loc["beats", "mas_low"] > 0
    assert not table.loc["nobeats", "significant"]
    assert abs(table.loc["nobeats", "mas"]) < 0.4 < table.loc["beats", "mas"]  # built: 0 and 0.75
    assert (
        "the matched motion was preferred for 1 of 2 conditions (beats)" in capsys.readouterr().out
    )
    votes = pd.read_csv(out / "votes.csv", comment="#")
    assert votes.columns.tolist() == ["piece", "beats", "nobeats"]  # a condition, not "a vs a"
    assert votes[["beats", "nobeats"]].eq(20).all().all()
    bad = frame.assign(matched_side=["middle"] + ["left"] * (len(frame) - 1))
    _write(results, bad)
    assert main(["analyze", str(results), "-o", str(tmp_path / "bad")]) == 2
    error = capsys.readouterr().err
    assert "matched_side must be left or right; line(s) 3" in error and "Traceback" not in error
    assert not (tmp_path / "bad").exists()


@pytest.mark.slow  # a bootstrap of 2,000 fits
def test_a_condition_that_never_loses_still_gets_a_finite_strength():
    """Complete separation (the recorded motion preferred every time): no maximum-likelihood
    estimate exists; the prior gives choix's finite answer, in the right order."""
    from m2p_eval.analysis.comparisons import PRIOR

    rows = [(f"p{p}", "human", other, 1) for p in range(6) for other in ("beats", "nobeats")]
    rows += [(f"p{p}", "beats", "nobeats", 2 if p % 3 else 4) for p in range(6)]
    frame = _answers(rows)
    table = strengths(frame, ORDER, seed=1)
    assert np.isfinite(table[["strength", "strength_low", "strength_high"]].to_numpy()).all()
    assert table["strength"].to_numpy() == pytest.approx(
        _choix_strengths(frame, 2 * PRIOR), abs=1e-4
    )
    assert table["strength"][0] > table["strength"][1] > table["strength"][2]


@pytest.mark.slow  # a bootstrap of 2,000 fits
def test_the_report_says_when_a_strength_is_set_by_the_prior(tmp_path):
    from m2p_eval.cli import main

    rows = [(f"p{p}", "human", other, 1) for p in range(6) for other in ("beats", "nobeats")]
    rows += [(f"p{p}", "beats", "nobeats", 2 if p % 3 else 4) for p in range(6)]
    frame = _answers(rows).assign(piece="piece1")
    results = tmp_path / "results.csv"
    _write(results, frame)
    assert main(["analyze", str(results), "-o", str(tmp_path / "out")]) == 0
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Note: human never lost a comparison; no maximum-likelihood strength exists" in report


@pytest.mark.slow  # five analyses with their bootstraps
def test_a_pair_answered_twice_is_refused_or_kept_as_asked(tmp_path, capsys):
    """A pair answered twice is refused, naming the lines; --keep first analyses the file as
    if the second answer were not there, --keep last as if the first were not."""
    from m2p_eval.cli import main

    frame = _preference_study(seed=2, people=4).assign(piece="piece1")
    other = frame.iloc[[0]].assign(rating=5 if frame.rating.iloc[0] < 3 else 1)
    twice = pd.concat([frame, other], ignore_index=True)
    _write(tmp_path / "twice.csv", twice)
    assert main(["analyze", str(tmp_path / "twice.csv"), "-o", str(tmp_path / "refused")]) == 2
    said = capsys.readouterr().err
    last = len(twice) + 2  # the file's line: a provenance line and the header come first
    assert f"a participant answered one pair more than once (lines 3, {last})" in said
    assert "--keep first or --keep last" in said and not (tmp_path / "refused").exists()
    alone = {"first": frame, "last": pd.concat([frame.iloc[1:], other], ignore_index=True)}
    for keep, expected in alone.items():
        _write(tmp_path / f"{keep}.csv", expected)
        for source, out in ((f"{keep}.csv", f"{keep}-alone"), ("twice.csv", f"{keep}-kept")):
            argv = ["analyze", str(tmp_path / source), "-o", str(tmp_path / out)]
            assert main([*argv, "--keep", keep]) == 0
        tables = [
            pd.read_csv(tmp_path / out / "preference.csv", comment="#")
            for out in (f"{keep}-alone", f"{keep}-kept")
        ]
        pd.testing.assert_frame_equal(*tables)


@pytest.mark.slow  # a bootstrap of 2,000 fits
def test_strength_differences_have_intervals_and_colour_the_matrix():
    """Each pair's difference is the difference of the strengths; its interval and share above
    0 come from the same resamples as the strengths' (recomputed here by hand from the seed);
    the clear gaps of the simulated truth (1.0, 0.2, -1.2) exclude 0, and the matrix's colours
    are the table's verdicts."""
    from itertools import combinations

    from m2p_eval.analysis.comparisons import (
        BOOTSTRAP,
        _connected,
        bradley_terry,
        fit_strengths,
        outcomes,
        win_matrix,
    )
    from m2p_eval.analysis.figures import matrix_verdicts

    frame = _preference_study(seed=5, people=30)
    fitted, differences = fit_strengths(frame, ORDER, seed=2)
    strength = fitted.set_index("condition")["strength"]
    assert [(r.first, r.second) for r in differences.itertuples()] == list(combinations(ORDER, 2))
    for row in differences.itertuples():
        assert row.difference == pytest.approx(strength[row.first] - strength[row.second])
    # the bootstrap by hand: participants resampled with the seed, unlinked resamples dropped
    done = outcomes(frame)
    people = [win_matrix(g, ORDER) for _, g in done.groupby("participant_id", sort=True)]
    rng = np.random.default_rng(2)
    draws = []
    for _ in range(BOOTSTRAP):
        wins = sum(people[k] for k in rng.integers(0, len(people), len(people)))
        if _connected(wins + wins.T > 0):
            draws.append(bradley_terry(wins))
    draws = np.array(draws)
    for row, (i, j) in zip(differences.itertuples(), combinations(range(3), 2), strict=True):
        gap = draws[:, i] - draws[:, j]
        low, high = np.percentile(gap, [2.5, 97.5])
        assert (row.difference_low, row.difference_high) == pytest.approx((low, high))
        assert row.prob_above_zero == pytest.approx((gap > 0).mean())
    assert differences["significant"].all() and (differences["prob_above_zero"] > 0.99).all()
    verdicts = matrix_verdicts(differences, ORDER)
    assert verdicts.tolist() == [[0, 1, 1], [-1, 0, 1], [-1, -1, 0]]
    near = differences.assign(significant=[False, True, True], difference=[0.1, -0.5, 0.4])
    assert matrix_verdicts(near, ORDER).tolist() == [[0, 0, -1], [0, 0, 1], [1, -1, 0]]
