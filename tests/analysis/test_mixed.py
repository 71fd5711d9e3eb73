"""The ordinal mixed model (``analyze --mixed-model``): its answer probabilities against a
brute-force simulation of the latent scale, parameter recovery on ratings simulated from the
model with known effects (and a null), and the command on a paper-sized study (18
participants, 16 pieces, two conditions) and on a several-system study of balanced subsets."""

from __future__ import annotations

import json
import sys

import numpy as np
import pandas as pd
import pytest

from m2p_eval.analysis.mixed import (
    MixedSettings,
    answer_probabilities,
    fit_mixed_model,
    identifies_clip_term,
)
from m2p_eval.cli import main

pytestmark = pytest.mark.slow  # JAX compiles the sampler: make test-quick leaves these out

THRESHOLDS = np.array([-1.5, -0.5, 0.5, 1.5])


def simulate(
    seed: int,
    effects: dict[str, float],
    participants: int = 12,
    pieces: int = 8,
    sd_participant: float = 0.8,
    sd_piece: float = 0.5,
    sd_clip: float = 0.3,
    every: bool = True,
) -> pd.DataFrame:
    """Ratings from the model itself: each participant rates every piece in every condition
    (``every``), or each piece in one condition, rotating (balanced subsets)."""
    rng = np.random.default_rng(seed)
    person = rng.normal(0, sd_participant, participants)
    piece = rng.normal(0, sd_piece, pieces)
    names = list(effects)
    clip = rng.normal(0, sd_clip, (pieces, len(names)))
    rows = []
    for p in range(participants):
        for q in range(pieces):
            shown = range(len(names)) if every else [(p + q) % len(names)]
            for c in shown:
                eta = effects[names[c]] + person[p] + piece[q] + clip[q, c]
                latent = eta + rng.logistic()
                rating = 1 + int(np.sum(latent > THRESHOLDS))
                rows.append((f"rater{p:02d}", f"piece{q + 1}", names[c], rating))
    return pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])


def test_answer_probabilities_match_a_simulated_latent_scale():
    rng = np.random.default_rng(0)
    for eta in (-1.2, 0.0, 0.7, 2.5):
        latent = eta + rng.logistic(size=400_000)
        counts = np.bincount(np.sum(latent[:, None] > THRESHOLDS, axis=1), minlength=5)
        expected = answer_probabilities(np.array(eta), THRESHOLDS)
        assert expected.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(counts / len(latent), expected, atol=0.003)


def test_the_clip_term_is_fitted_only_where_the_design_identifies_it():
    assert identifies_clip_term(simulate(0, {"human": 0, "generated": 0}))
    # each rating its own clip: the clip's effect is the rating's noise
    once = simulate(0, {"human": 0, "generated": 0}, participants=2, every=False)
    assert not identifies_clip_term(once)


def test_known_effects_and_a_null_are_recovered_at_the_expected_rate():
    """16 simulated studies of 12 participants x 8 pieces x 2 conditions (192 ratings): 8 with
    a true effect of +1.0 log odds, 8 with none. The 95% intervals must cover the truth at
    about their rate (at least 14 of 16: 13 or fewer has probability 4.3% for honest 95%
    intervals), find the effect in at least 6 of 8, and a false one in at most 1 of 8; the same
    ratings in another order and the same seed give the same fit to the last digit."""
    settings = MixedSettings(chains=1, warmup=400, draws=400)  # one chain: the same posterior
    covered = detected = false = 0
    estimates, spreads, realised = [], [], []
    for k in range(16):
        truth = 1.0 if k % 2 else 0.0
        frame = simulate(100 + k, {"human": 0.0, "generated": truth})
        fit = fit_mixed_model(frame, ["human", "generated"], settings)
        row = fit.effects().iloc[0]
        assert row["parameter"] == "generated vs human"
        covered += row["ci_low"] <= truth <= row["ci_high"]
        if truth:
            detected += row["ci_low"] > 0
            estimates.append(row["estimate"])
        else:
            false += row["ci_low"] > 0 or row["ci_high"] < 0
        spreads.append(fit.parameters.set_index("parameter").loc["sd participant", "estimate"])
        if k == 0:  # the model's answer shares for these ratings are those observed
            _assert_fitted_shares_match(fit, frame)
            shuffled = frame.sample(frac=1.0, random_state=1)  # the same ratings, another order
            again = fit_mixed_model(shuffled, ["human", "generated"], settings)
            pd.testing.assert_frame_equal(fit.parameters, again.parameters, check_exact=True)
        realised.append(np.random.default_rng(100 + k).normal(0, 0.8, 12).std(ddof=1))
        assert fit.diagnostics["divergences"] <= 5 and fit.diagnostics["max_r_hat"] < 1.05
    assert covered >= 14, covered
    assert detected >= 6 and false <= 1, (detected, false)
    assert abs(np.mean(estimates) - 1.0) < 0.25, estimates  # the estimates centre on the truth
    # the participants' spread (12 of them, 16 ratings each: known only roughly) follows the
    # spread of the participant effects each study drew, and centres on the truth
    assert np.corrcoef(spreads, realised)[0, 1] > 0.5 and abs(np.mean(spreads) - 0.8) < 0.2


def _assert_fitted_shares_match(fit, frame, tolerance: float = 0.06) -> None:
    observed = (
        frame.groupby("condition")["rating"]
        .value_counts(normalize=True)
        .unstack(fill_value=0)
        .reindex(index=fit.conditions, columns=range(1, 6), fill_value=0)
    )
    np.testing.assert_allclose(fit.fitted_shares.sum(axis=1), 1.0, atol=1e-9)
    assert np.abs(fit.fitted_shares.to_numpy() - observed.to_numpy()).max() < tolerance


def test_analyze_fits_the_mixed_model_of_a_paper_sized_study(tmp_path, capsys):
    frame = simulate(7, {"human": 0.0, "generated": -0.9}, participants=18, pieces=16)
    results = tmp_path / "results.csv"
    frame.to_csv(results, index=False)
    argv = ["analyze", str(results), "--mixed-model", "--mixed-draws", "100"]
    assert main([*argv, "-o", str(tmp_path / "a")]) == 0
    assert "fitting the ordinal mixed model" in capsys.readouterr().out
    table = pd.read_csv(tmp_path / "a" / "mixed_model.csv", comment="#").set_index("parameter")
    effect = table.loc["generated vs human"]
    assert effect["ci_low"] <= -0.9 <= effect["ci_high"] and effect["ci_high"] < 0
    assert effect["prob_positive"] < 0.01
    assert list(table.index[table["kind"] == "spread"]) == [
        "sd participant",
        "sd piece",
        "sd clip",
    ]
    answers = pd.read_csv(tmp_path / "a" / "mixed_answers.csv", comment="#", dtype={"answer": str})
    shares = answers[answers["answer"] != "mean"].groupby("condition")["estimate"].sum()
    np.testing.assert_allclose(shares, 1.0, atol=1e-6)
    expected = answers[answers["answer"] == "mean"].set_index("condition")["estimate"]
    assert expected["generated"] < expected["human"]  # a lower expected answer, as simulated
    report = (tmp_path / "a" / "report.md").read_text()
    assert "## All pieces together: ordinal mixed model" in report
    assert "cumulative logit) mixed model of all ratings together" in report  # for a paper
    formula = "rating ~ condition + (1 | participant) + (1 | piece) + (1 | piece:condition)"
    assert formula in report and "max R-hat" in report
    assert (table["formula"] == formula).all()  # mixed_model.csv names the model fitted
    # a spread's estimate is its posterior median, the mean beside; an effect's the mean
    spreads = table[table["kind"] == "spread"]
    assert (spreads["estimate"] == spreads["median"]).all()
    assert (spreads["mean"] > spreads["median"]).all()  # right-skewed, as a spread's posterior
    assert effect["estimate"] == effect["mean"]
    assert "is the prior's floor, not evidence of a spread, unless its interval" in report
    data = json.loads((tmp_path / "a" / "results.json").read_text())
    assert data["mixed_model"]["diagnostics"]["ratings"] == len(frame)
    assert (tmp_path / "a" / "mixed_answers.png").read_bytes()[:4] == b"\x89PNG"


def test_analyze_fits_it_to_several_systems_rated_in_balanced_subsets(tmp_path):
    """Three conditions, each piece rated in one condition by each participant (unpaired), each
    clip rated once: no clip term; the command's numbers are the function's with the same
    seed, and the fitted answer shares match the observed."""
    effects = {"human": 0.0, "beats": -0.4, "no-beats": -1.6}
    frame = simulate(3, effects, participants=3, pieces=48, every=False)
    assert not identifies_clip_term(frame)
    order = ["human", "beats", "no-beats"]
    fit = fit_mixed_model(frame, order, MixedSettings(warmup=300, draws=300))
    assert not fit.clip_term and "sd clip" not in set(fit.parameters["parameter"])
    _assert_fitted_shares_match(fit, frame, tolerance=0.08)
    results = tmp_path / "results.csv"
    frame.to_csv(results, index=False)
    out = tmp_path / "out"
    argv = ["analyze", str(results), "--mixed-model", "--mixed-draws", "300"]
    assert main([*argv, "-o", str(out)]) == 0
    table = pd.read_csv(out / "mixed_model.csv", comment="#").set_index("parameter")
    assert list(table.index[table["kind"] == "effect"]) == ["beats vs human", "no-beats vs human"]
    np.testing.assert_allclose(table["estimate"], fit.parameters["estimate"], rtol=1e-5)
    assert table.loc["no-beats vs human", "ci_high"] < 0
    assert table.loc["no-beats vs human", "estimate"] < table.loc["beats vs human", "estimate"]
    report = (out / "report.md").read_text()
    assert "ordinal mixed model" in report and "Kruskal-Wallis" in report


def test_the_clip_term_is_left_out_or_forced_as_asked(capsys):
    """--clip-term off fits no clip spread where auto would; the help names the formula with
    its clip term and the option."""
    frame = simulate(3, {"human": 0.0, "generated": -0.5}, participants=8, pieces=4)
    assert identifies_clip_term(frame)
    fit = fit_mixed_model(
        frame,
        ["human", "generated"],
        MixedSettings(chains=1, warmup=150, draws=150, clip_term="off"),
    )
    assert not fit.clip_term and "sd clip" not in set(fit.parameters["parameter"])
    assert fit.formula == "rating ~ condition + (1 | participant) + (1 | piece)"
    with pytest.raises(SystemExit):
        main(["analyze", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "(1 | piece:condition)" in help_text and "--clip-term {auto,on,off}" in help_text


def test_refusals_name_the_option(tmp_path, capsys, monkeypatch):
    results = tmp_path / "results.csv"
    simulate(1, {"human": 0.0, "generated": 0.0}, participants=3, pieces=2).to_csv(
        results, index=False
    )
    assert main(["analyze", str(results), "--mixed-model", "--mixed-draws", "20"]) == 2
    said = capsys.readouterr().err
    assert "--mixed-draws 20: expected at least 100." in said and "Traceback" not in said
    sides = tmp_path / "sides.csv"
    pd.DataFrame(
        {
            "participant_id": ["a", "a"],
            "piece": ["p1", "p2"],
            "condition": ["human", "generated"],
            "left_condition": ["human", "generated"],
            "right_condition": ["generated", "human"],
            "rating": [1, 5],
        }
    ).to_csv(sides, index=False)
    out = tmp_path / "out"
    assert main(["analyze", str(sides), "-o", str(out), "--mixed-model"]) == 2
    assert (
        "--mixed-model and --study are for ratings of one clip at a time" in capsys.readouterr().err
    )
    assert not out.exists()
    monkeypatch.setitem(sys.modules, "numpyro", None)  # as if the extra were not installed
    assert main(["analyze", str(results), "-o", str(out), "--mixed-model"]) == 2
    assert "pip install 'm2p-eval[mixed]'" in capsys.readouterr().err and not out.exists()


def test_the_sampler_keeps_its_bar_where_numpyro_would_drop_it(monkeypatch):
    """NumPyro turns its progress bar off under CI or pytest-xdist, and without the bar it
    compiles the sampler again at every run: the fit keeps the bar its settings ask for."""
    from m2p_eval.analysis.mixed import _sampler

    monkeypatch.setenv("CI", "true")
    monkeypatch.setenv("PYTEST_XDIST_WORKER", "gw0")
    assert _sampler((3, 4, 5, 2), MixedSettings(chains=1, warmup=100, draws=100)).progress_bar
