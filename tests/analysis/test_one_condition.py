"""A study of generated clips alone (one condition): per piece the mean opinion score with its
Student-t interval (SciPy's), a signed-rank test against the midpoint (SciPy's Wilcoxon),
Holm over the pieces (brute force); per clip the scores; the command's report; the mixed
model's intercept form recovers a known probability; every refusal says what the file holds
and what to run instead."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from m2p_eval.analysis import AnalysisSettings, analyze
from m2p_eval.analysis.one_condition import against_midpoint
from m2p_eval.cli import main

#: Latent-scale centres of the simulated pieces (log odds; 0: the thresholds' middle).
CENTRES = (2.2, 0.9, 0.0, -0.2, -2.2)
THRESHOLDS = np.array([-1.5, -0.5, 0.5, 1.5])


def simulate(seed: int, participants: int = 10, centres=CENTRES, sd_participant=0.0):
    """Ratings of one generated clip a piece, from the ordinal model."""
    rng = np.random.default_rng(seed)
    person = rng.normal(0, sd_participant, participants)
    rows = []
    for p in range(participants):
        for k, centre in enumerate(centres):
            latent = centre + person[p] + rng.logistic()
            rating = 1 + int(np.sum(latent > THRESHOLDS))
            rows.append((f"p{p:02d}", f"clip{k:03d}", f"piece{k + 1}", "generated", rating))
    columns = ["participant_id", "stimulus_id", "piece", "condition", "rating"]
    return pd.DataFrame(rows, columns=columns)


def _holm(p: np.ndarray) -> np.ndarray:
    order = np.argsort(p)
    adjusted = np.empty_like(p)
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, (len(p) - rank) * p[index])
        adjusted[index] = min(1.0, running)
    return adjusted


def test_which_way_a_piece_looked_is_the_tests_direction_not_the_median():
    """30 answers of 4 and 29 of 1: the median is 4, but the ranks below the midpoint outweigh
    those above (R- > R+), and the test is significant that way: the piece looked generated."""
    ratings = [4] * 30 + [1] * 29
    frame = pd.DataFrame({"participant_id": [f"p{k}" for k in range(59)], "piece": "piece1",
                          "condition": "generated", "rating": ratings})  # fmt: skip
    row = against_midpoint(frame, AnalysisSettings()).iloc[0]
    assert np.median(ratings) == 4 and row.rank_biserial < 0 and row.significant
    assert row.looked == "generated"


def test_each_piece_against_the_midpoint_matches_scipy():
    frame = simulate(4)
    table = against_midpoint(frame, AnalysisSettings())
    assert list(table["piece"]) == [f"piece{k + 1}" for k in range(len(CENTRES))]
    for row in table.itertuples():
        ratings = frame.loc[frame["piece"] == row.piece, "rating"].to_numpy(float)
        low, high = stats.t.interval(0.95, len(ratings) - 1, ratings.mean(), stats.sem(ratings))
        assert (row.votes, row.mos) == (len(ratings), pytest.approx(ratings.mean()))
        assert (row.mos_low, row.mos_high) == (pytest.approx(low), pytest.approx(high))
        differences = ratings - 3
        kept = differences[differences != 0]
        reference = stats.wilcoxon(
            kept, correction=False, method="approx" if row.method != "exact" else "exact"
        )
        assert row.p_value == pytest.approx(reference.pvalue, rel=1e-10)
        assert row.n_midpoint == int((differences == 0).sum())
        ranks = stats.rankdata(np.abs(kept))
        assert row.statistic == pytest.approx(ranks[kept > 0].sum())  # R's V
        plus, minus = ranks[kept > 0].sum(), ranks[kept < 0].sum()
        assert row.looked == (
            "human" if plus > minus else "generated" if plus < minus else "neither"
        )
    np.testing.assert_allclose(table["p_adjusted"], _holm(table["p_value"].to_numpy()))
    assert table["significant"].tolist() == (table["p_adjusted"] < 0.05).tolist()
    # asked for another correction, it is used; "none" (the paper's default) still corrects
    bonferroni = against_midpoint(frame, AnalysisSettings(correction="bonferroni"))
    np.testing.assert_allclose(
        bonferroni["p_adjusted"], np.minimum(1, table["p_value"] * len(table))
    )


@pytest.mark.slow  # two analyses with figures and reports
def test_the_command_analyses_a_study_of_generated_clips_alone(tmp_path, capsys):
    frame = simulate(4, participants=12)
    path = tmp_path / "results.csv"
    frame.to_csv(path, index=False)
    out = tmp_path / "out"
    assert main(["analyze", str(path), "-o", str(out)]) == 0
    said = capsys.readouterr().out
    assert "the ratings differ from the midpoint (3, can't tell) for" in said
    table = pd.read_csv(out / "per_piece.csv", comment="#")
    clips = pd.read_csv(out / "per_clip.csv", comment="#")
    assert len(table) == len(clips) == len(CENTRES)
    assert clips.set_index("stimulus_id").loc["clip000", "votes"] == 12
    # the clearly human-looking piece and the clearly generated-looking one, as simulated
    assert table.loc[0, "looked"] == "human" and table.loc[0, "significant"]
    assert table.loc[4, "looked"] == "generated" and table.loc[4, "significant"]
    report = (out / "report.md").read_text()
    assert "one-sample Wilcoxon signed-rank test" in report and "Per clip" in report
    assert "corrected over the pieces (holm)" in report
    data = json.loads((out / "results.json").read_text())
    assert data["design"] == "one condition" and len(data["per_piece"]) == len(CENTRES)
    assert (out / "figure.png").read_bytes()[:4] == b"\x89PNG"
    library = analyze(path)
    assert library.design == "one condition"
    pd.testing.assert_frame_equal(library.tables["per_piece.csv"], table, check_dtype=False)


@pytest.mark.slow  # JAX compiles the sampler
def test_the_mixed_models_intercept_form_recovers_a_known_probability(tmp_path):
    """Ratings simulated at the thresholds' middle but for each piece's and participant's own
    effects: a typical participant answers above the midpoint with probability
    1 - logistic(0.5) = 0.378 for a typical piece; the interval covers it."""
    rng = np.random.default_rng(8)
    centres = rng.normal(0, 0.5, 12)
    frame = simulate(9, participants=14, centres=centres, sd_participant=0.7)
    path = tmp_path / "results.csv"
    frame.to_csv(path, index=False)
    out = tmp_path / "out"
    assert (
        main(["analyze", str(path), "--mixed-model", "--mixed-draws", "200", "-o", str(out)]) == 0
    )
    data = json.loads((out / "results.json").read_text())["mixed_model"]
    above = data["above_midpoint"][0]
    truth = 1 - 1 / (1 + np.exp(-0.5))
    assert above["ci_low"] < truth < above["ci_high"] and above["ci_high"] - above["ci_low"] < 0.4
    assert data["diagnostics"]["max_r_hat"] < 1.05
    parameters = pd.read_csv(out / "mixed_model.csv", comment="#").set_index("parameter")
    assert "effect" not in set(parameters["kind"])
    assert (
        "typical participant's probability of answering above the midpoint"
        in (out / "report.md").read_text()
    )


def test_refusals_say_what_the_file_holds_and_what_to_run(tmp_path, capsys):
    path = tmp_path / "results.csv"
    simulate(4, participants=6).to_csv(path, index=False)
    out = tmp_path / "out"
    holds = "holds 30 ratings of 1 condition (generated) of 5 pieces by 6 participants"
    for option, instead in (
        (["--power"], "analyse it without --power for the midpoint test."),
        (["--equivalence-margin", "0.5"], "without --equivalence-margin for the midpoint test."),
    ):
        assert main(["analyze", str(path), "-o", str(out), *option]) == 2
        said = capsys.readouterr().err
        assert holds in said and "for the paper's design" in said and instead in said, said
        assert not out.exists()
    sides = tmp_path / "sides.csv"
    pd.DataFrame(
        {
            "participant_id": ["a", "a"],
            "piece": ["p1", "p2"],
            "left_condition": ["beats", "flat"],
            "right_condition": ["flat", "beats"],
            "rating": [1, 5],
        }
    ).to_csv(sides, index=False)
    assert main(["analyze", str(sides), "-o", str(out), "--study", "x.toml"]) == 2
    said = capsys.readouterr().err
    assert "holds 2 side-by-side answers (preference) of 2 conditions (beats, flat)" in said
    assert "analyse it without them" in said


def test_two_systems_without_recorded_motion_are_compared_with_each_other(tmp_path, capsys):
    frame = simulate(4, participants=8)
    other = frame.assign(
        condition="lively", rating=np.clip(frame["rating"] + 1, 1, 5), stimulus_id="x"
    )
    path = tmp_path / "results.csv"
    pd.concat([frame.assign(condition="paper"), other]).to_csv(path, index=False)
    result = analyze(path, progress=print)
    assert result.design == "conditions"
    assert "--condition-map lively=human" in capsys.readouterr().out
    pairs = result.tables["pairwise.csv"]
    assert set(zip(pairs["first"], pairs["second"], strict=True)) == {("lively", "paper")}
    assert (pairs["n_pairs"] == 8).all()
