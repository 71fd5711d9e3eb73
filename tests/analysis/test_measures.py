"""The measures' rank correlations with the ratings, on constructed clips: a measure that
orders the clips as their mean ratings do has tau 1, its reverse -1, against SciPy's own
Kendall tau; several conditions get a per-condition row; too few rated clips are refused."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from m2p_eval.analysis.measures import MEASURES, correlations, tau_b_rows
from m2p_eval.errors import InputError


def _clips(
    n_pieces: int = 6, conditions=("human", "generated")
) -> tuple[pd.DataFrame, pd.DataFrame]:
    rng = np.random.default_rng(0)
    measured, ratings = [], []
    for q in range(n_pieces):
        for c, condition in enumerate(conditions):
            quality = q + 10 * c  # each clip's own level, all different
            row = {"stimulus_id": f"{q}{c}", "piece": f"p{q}", "condition": condition}
            row |= {m: float(rng.normal()) for m in MEASURES}
            row["motion_energy"] = float(quality)  # orders the clips as the ratings do
            row["speed"] = float(-quality)  # the reverse
            measured.append(row)
            for p in range(4):
                ratings.append((f"r{p}", f"p{q}", condition, 1 + min(4, (quality + p) // 4)))
    frame = pd.DataFrame(ratings, columns=["participant_id", "piece", "condition", "rating"])
    return pd.DataFrame(measured), frame


def test_tau_is_scipys_with_a_bootstrap_interval():
    measured, frame = _clips()
    table, clips = correlations(measured, frame, seed=1)
    clip_rows = table[table.level == "clip"].set_index("measure")
    assert list(clip_rows.index) == list(MEASURES) and (clip_rows["n"] == 12).all()
    for measure in MEASURES:
        expected = stats.kendalltau(clips[measure], clips["mean_rating"])
        assert clip_rows.loc[measure, "tau"] == pytest.approx(expected.statistic)
        assert clip_rows.loc[measure, "p_value"] == pytest.approx(expected.pvalue)
    assert clip_rows.loc["motion_energy", "tau"] == pytest.approx(1.0)
    assert clip_rows.loc["speed", "tau"] == pytest.approx(-1.0)
    energy = clip_rows.loc["motion_energy"]
    assert energy["ci_low"] <= energy["tau"] + 1e-12 and energy["ci_low"] > 0.5
    again, _ = correlations(measured, frame, seed=1)
    pd.testing.assert_frame_equal(table, again)


def test_the_vectorised_tau_b_is_scipys_with_ties():
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 4, (300, 15)).astype(float), rng.integers(0, 3, (300, 15)).astype(float)
    expected = [stats.kendalltau(a, b).statistic for a, b in zip(x, y, strict=True)]
    np.testing.assert_allclose(tau_b_rows(x, y), expected, rtol=1e-12, atol=1e-12)


def test_several_conditions_get_a_row_per_measure_and_too_few_clips_are_refused():
    measured, frame = _clips(conditions=("human", "a", "b"))
    table, _ = correlations(measured, frame)
    by_condition = table[table.level == "condition"].set_index("measure")
    assert len(by_condition) == len(MEASURES) and (by_condition["n"] == 3).all()
    assert by_condition.loc["motion_energy", "tau"] == pytest.approx(1.0)
    with pytest.raises(InputError, match="the ratings hold 2 clips .* 2 of them the study's"):
        correlations(measured, frame[(frame.piece == "p0") & (frame.condition != "b")])
