"""The field's measures on constructed motion whose answers are known: accents on the notes and
half a period off them, frozen motion, identical sequences, scaled motion, wrists placed by
the pitch; the pairwise distances against a brute-force loop and the alignment against a
brute-force nearest distance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from m2p_eval.evaluation import field_measures as fm
from m2p_eval.evaluation import motion
from m2p_eval.pose.joints import JOINT_NAMES

FPS = 30.0
PERIOD_S = 0.5  # a note every half second, the first at 0.25 s


def roll_with_onsets(n_frames: int, onset_frames, pitch: int = 64, length: int = 5) -> np.ndarray:
    roll = np.zeros((128, n_frames), dtype=np.float32)
    for start in onset_frames:
        roll[pitch, start : start + length] = 1
    return roll


def turning_motion(n_frames: int, shift_s: float = 0.0) -> np.ndarray:
    """Every joint sways sin(pi t / PERIOD): it stops and turns at (k + 1/2) PERIOD + shift."""
    t = np.arange(n_frames) / FPS - shift_s
    poses = np.zeros((n_frames, 8, 2))
    poses[:, :, 0] = 0.3 * np.sin(np.pi * t / PERIOD_S)[:, None] + np.arange(8)[None, :]
    poses[:, :, 1] = 0.1 * np.arange(8)[None, :]
    return poses


def test_align_is_the_mean_gaussian_of_the_nearest_distance():
    rng = np.random.default_rng(0)
    times, targets = rng.uniform(0, 10, 40), rng.uniform(0, 10, 25)
    nearest = np.abs(times[:, None] - targets[None, :]).min(axis=1)
    expected = np.mean(np.exp(-(nearest**2) / (2 * fm.ALIGN_SIGMA_S**2)))
    assert fm.align(times, targets) == pytest.approx(expected, rel=1e-12)
    assert fm.align(times, times) == 1.0
    assert math.isnan(fm.align(np.zeros(0), targets)) and fm.align(times, np.zeros(0)) == 0.0


def test_note_onsets_are_the_frames_where_a_pitch_starts():
    roll = np.zeros((128, 40))
    roll[60, 3:10] = 1  # one note held: one onset
    roll[60, 12:14] = 1  # the same pitch again after a gap
    roll[72, 12:20] = 1  # a chord: still one onset time
    roll[40, 0:2] = 1  # sounding from the first frame
    np.testing.assert_allclose(fm.note_onsets(roll, FPS), np.array([0, 3, 12]) / FPS)


def test_accents_on_the_notes_align_and_half_a_period_off_do_not():
    n = 150
    onsets = [round((k + 0.5) * PERIOD_S * FPS) for k in range(10)]  # frames 8, 22, 38, ...
    roll = roll_with_onsets(n, onsets)
    on = fm.kinematic_accents(turning_motion(n), FPS)
    turns = (np.arange(10) + 0.5) * PERIOD_S
    assert len(on) == len(turns) - 1 or len(on) == len(turns)  # the last may fall at the edge
    assert np.abs(on - turns[: len(on)]).max() <= 0.5 / FPS + 1e-9  # within half a frame
    onset_times = fm.note_onsets(roll, FPS)
    matched = fm.alignment(turning_motion(n), FPS, onset_times, None)
    assert matched["accents_to_onsets"] > 0.95 and matched["onsets_to_accents"] > 0.9
    assert math.isnan(matched["accents_to_beats"])
    shifted = fm.alignment(turning_motion(n, shift_s=PERIOD_S / 2), FPS, onset_times, None)
    assert shifted["accents_to_onsets"] < 0.1 and shifted["onsets_to_accents"] < 0.1
    # beats: one every other note
    beats = onset_times[::2]
    both = fm.alignment(turning_motion(n), FPS, onset_times, beats)
    assert both["beats_to_accents"] > 0.9 and 0.4 < both["accents_to_beats"] < 0.6


def test_frozen_motion_has_no_accents_no_diversity_and_no_energy():
    still = np.repeat(turning_motion(1), 90, axis=0)
    assert fm.kinematic_accents(still, FPS).size == 0
    scores = fm.alignment(still, FPS, np.array([0.5, 1.0]), np.array([0.5]))
    assert math.isnan(scores["accents_to_onsets"]) and scores["onsets_to_accents"] == 0.0
    assert fm.diversity(still, FPS) == 0.0
    assert np.all(fm.energy_per_joint(still, FPS) == 0.0)


def test_diversity_is_the_mean_distance_between_windows():
    rng = np.random.default_rng(1)
    poses = np.cumsum(rng.normal(0, 0.05, (120, 8, 2)), axis=0)
    window, hop = round(fm.DIVERSITY_WINDOW_S * FPS), round(fm.DIVERSITY_HOP_S * FPS)
    windows = np.array([poses[s : s + window].ravel() for s in range(0, 120 - window + 1, hop)])
    pairs = [np.linalg.norm(a - b) for i, a in enumerate(windows) for b in windows[i + 1 :]]
    assert fm.diversity(poses, FPS) == pytest.approx(np.mean(pairs), rel=1e-9)
    assert fm.diversity(2 * poses, FPS) == pytest.approx(2 * fm.diversity(poses, FPS), rel=1e-9)
    assert math.isnan(fm.diversity(poses[:50], FPS))  # shorter than two windows


def test_sliding_windows_are_the_slices_flattened_frame_by_frame():
    motion = np.arange(20 * 8 * 2, dtype=float).reshape(20, 8, 2)
    windows = fm.sliding_windows(motion, 5, 3)
    expected = [motion[s : s + 5].ravel() for s in range(0, 16, 3)]
    np.testing.assert_array_equal(windows, np.array(expected))
    assert fm.sliding_windows(motion[:4], 5, 3).shape == (0, 80)


def test_energy_is_the_mean_squared_speed_of_the_smoothed_motion():
    poses = turning_motion(60)
    steps = np.diff(poses, axis=0) * FPS
    np.testing.assert_allclose(
        fm.energy_per_joint(poses, FPS, smoothing_frames=1), (steps**2).sum(-1).mean(0)
    )
    smooth = np.stack(
        [poses[k : k + 7].mean(axis=0) for k in range(len(poses) - 6)]
    )  # the 7-frame moving average by a loop
    smooth_steps = np.diff(smooth, axis=0) * FPS
    np.testing.assert_allclose(fm.energy_per_joint(poses, FPS), (smooth_steps**2).sum(-1).mean(0))
    # frame-to-frame jitter of 1 unit adds (2 * FPS**2 a coordinate) without the smoothing,
    # much less with it
    jitter = np.random.default_rng(0).normal(0.0, 1.0, poses.shape)
    raw_gain = fm.energy_per_joint(poses + jitter, FPS, 1) - fm.energy_per_joint(poses, FPS, 1)
    smooth_gain = fm.energy_per_joint(poses + jitter, FPS) - fm.energy_per_joint(poses, FPS)
    assert np.all(smooth_gain < 0.1 * raw_gain)
    np.testing.assert_allclose(
        fm.energy_per_joint(2 * poses, FPS), 4 * fm.energy_per_joint(poses, FPS)
    )


def test_wrists_placed_by_the_pitch_follow_the_keyboard():
    rng = np.random.default_rng(2)
    n = 200
    roll = np.zeros((128, n))
    high, low = rng.integers(62, 90, n), rng.integers(30, 58, n)
    roll[high, np.arange(n)] = 1
    roll[low, np.arange(n)] = 1
    roll[:, 150:] = 0  # silence: frames left out
    poses = rng.normal(0, 1, (n, 8, 2))
    right, left = JOINT_NAMES.index("r_wrist"), JOINT_NAMES.index("l_wrist")
    poses[:, right, 0] = 0.01 * high
    poses[:, left, 0] = -0.02 * low  # the left wrist seen the other way: -1
    follows = fm.wrist_keyboard(poses, roll)
    assert follows["r_wrist"] == pytest.approx(1.0) and follows["l_wrist"] == pytest.approx(-1.0)
    noise = fm.wrist_keyboard(rng.normal(0, 1, (n, 8, 2)), roll)
    assert abs(noise["r_wrist"]) < 0.25 and abs(noise["l_wrist"]) < 0.25
    still = np.zeros((n, 8, 2))
    assert all(math.isnan(v) for v in fm.wrist_keyboard(still, roll).values())


def test_onsets_from_the_notes_count_a_note_struck_again():
    """The roll merges a note struck again as it ends; the notes' own onsets do not."""
    n = 150
    roll = np.zeros((128, n))
    roll[64, 8:38] = 1  # struck at 0.25 s and again at 0.75 s: one run in the roll
    onsets = np.array([0.25, 0.75])
    assert len(fm.note_onsets(roll, FPS)) == 1
    poses = turning_motion(n)
    result = fm.field_measures(poses, poses, FPS, roll, onsets_s=onsets)
    accents = fm.kinematic_accents(poses, FPS)
    assert result["beat_align"]["recorded_onsets_to_accents"] == fm.align(onsets, accents)
    from_roll = fm.field_measures(poses, poses, FPS, roll)
    assert from_roll["beat_align"]["recorded_onsets_to_accents"] == fm.align(
        fm.note_onsets(roll, FPS), accents
    )


def test_evaluate_reports_them_and_identical_motion_scores_alike():
    n = 150
    roll = roll_with_onsets(n, [round((k + 0.5) * PERIOD_S * FPS) for k in range(10)])
    recorded = turning_motion(n)
    result = motion.evaluate(recorded, recorded.copy(), FPS, piano_roll=roll, beats_s=[0.25, 1.25])
    assert result["energy_ratio"]["all"] == 1.0 and result["diversity"]["ratio"] == 1.0
    scores = result["beat_align"]
    for key in fm.ALIGN_FIELDS:
        assert scores[f"recorded_{key}"] == scores[f"generated_{key}"]
    table = motion.to_table(result)
    assert "energy_ratio" in table.columns and table.loc["all", "energy_ratio"] == 1.0
    slower = motion.evaluate(recorded, 0.5 * recorded, FPS, piano_roll=roll)
    assert slower["energy_ratio"]["head"] == pytest.approx(0.25)
    assert "energy_ratio" not in motion.to_table(motion.evaluate(recorded, recorded, FPS)).columns
