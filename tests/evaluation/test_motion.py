"""Objective motion metrics (analysis.motion) and their figure (analysis.motion_plots).

Every expected value is worked out by hand in the comment beside it, on arrays small enough to
check on paper; sequences are built from integers or scaled by powers of two where the test
asserts exact equality.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from m2p_eval.errors import InputError
from m2p_eval.evaluation.motion import (
    TABLE_COLUMNS,
    derivative_ratios,
    evaluate,
    event_displacement,
    mae_per_joint,
    pck,
    phrase_boundaries,
    skeleton_size,
    summarize,
    to_table,
    validate,
)
from m2p_eval.evaluation.motion_plots import plot_motion_report
from m2p_eval.pose.joints import JOINT_NAMES

ROWS = [*JOINT_NAMES, "all"]

# A stick figure in a 10 x 4 box (pixels): x from 0 to 10, y from 0 to 4.
LAYOUT = np.array(
    [[5, 0], [5, 1], [2, 1], [1, 3], [0, 4], [8, 1], [9, 3], [10, 4]],
    dtype=float,
)


def still_poses(n_frames: int) -> np.ndarray:
    """LAYOUT in every frame, moved right by one pixel a frame: integer coordinates."""
    poses = np.repeat(LAYOUT[None], n_frames, axis=0)
    poses[:, :, 0] += np.arange(n_frames)[:, None]
    return poses


def swaying_poses(n_frames: int = 60, fps: float = 30.0) -> np.ndarray:
    """Every joint on its own ellipse around 0, so that halving the poses halves each motion."""
    t = np.arange(n_frames) / fps
    poses = np.empty((n_frames, 8, 2))
    for joint in range(8):
        frequency = 0.5 + 0.25 * joint
        poses[:, joint, 0] = (joint + 1) * np.sin(2 * np.pi * frequency * t)
        poses[:, joint, 1] = 0.5 * np.cos(2 * np.pi * frequency * t + joint)
    return poses


# --- validate -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("recorded", "generated", "message"),
    [
        (
            np.zeros((10, 7, 2)),
            np.zeros((10, 7, 2)),
            r"shaped \(10, 7, 2\); expected \(n_frames, 8, 2\)",
        ),
        (np.zeros((10, 8, 3)), np.zeros((10, 8, 3)), r"shaped \(10, 8, 3\)"),
        (np.zeros((10, 16)), np.zeros((10, 16)), r"shaped \(10, 16\)"),
        (np.zeros((3, 8, 2)), np.zeros((3, 8, 2)), "have 3 frames; expected at least 4"),
        (np.zeros((10, 8, 2)), np.zeros((9, 8, 2)), "10 frames and the generated 9"),
        (np.zeros((10, 8, 2)), [["a"]], "generated poses are not numbers"),
    ],
)
def test_validate_rejects_bad_shapes(recorded, generated, message) -> None:
    with pytest.raises(ValueError, match=message):
        validate(recorded, generated)


def test_validate_names_the_first_non_finite_coordinate() -> None:
    generated = np.zeros((5, 8, 2))
    generated[2, 4, 1] = np.nan
    generated[3, 0, 0] = np.inf
    with pytest.raises(InputError, match="generated poses have 2 non-finite .* frame 2, r_wrist_y"):
        validate(np.zeros((5, 8, 2)), generated)


def test_validate_accepts_four_frames_and_input_error_is_a_value_error() -> None:
    validate(np.zeros((4, 8, 2)), np.ones((4, 8, 2)))
    assert issubclass(InputError, ValueError)


# --- MAE, skeleton size, PCK --------------------------------------------------------------------


def test_mae_of_a_constant_offset() -> None:
    recorded = still_poses(6)
    # Joint j is off by (+j, -2) px in every frame: its MAE is (j + 2) / 2.
    offset = np.stack([np.arange(8), np.full(8, -2)], axis=1)
    mae = mae_per_joint(recorded, recorded + offset)
    assert list(mae) == ROWS
    assert [mae[name] for name in JOINT_NAMES] == [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5]
    assert mae["all"] == 2.75  # (0 + 1 + ... + 7 + 8 * 2) / 16 = 44 / 16


def test_mae_of_identical_sequences_is_zero() -> None:
    poses = swaying_poses()
    assert set(mae_per_joint(poses, poses).values()) == {0.0}


def test_skeleton_size_is_the_median_over_frames_of_the_larger_box_side() -> None:
    unit = LAYOUT / np.array([10.0, 4.0])  # the figure in a 1 x 1 box
    sides = [(10, 4), (2, 12), (30, 1), (6, 8), (9, 9)]  # max(w, h): 10, 12, 30, 8, 9
    poses = np.stack([unit * np.array(side) + 100 for side in sides])
    assert skeleton_size(poses) == 10.0  # median of 8, 9, 10, 12, 30


def test_pck_counts_a_distance_equal_to_the_threshold_and_not_one_just_beyond() -> None:
    recorded = still_poses(4)  # skeleton size 10 px, so alpha 0.5 gives a 5 px threshold
    assert skeleton_size(recorded) == 10.0
    offsets = np.zeros((4, 8, 2))
    offsets[:2, 0] = (3, 4)  # head: exactly 5 px off in frames 0, 1 ...
    offsets[2:, 0] = (3, 4 + 1e-6)  # ... just over 5 px in frames 2, 3
    offsets[:, 2] = (0, -5 - 1e-6)  # r_shoulder: just over, in every frame
    offsets[:3, 4] = (-5, 0)  # r_wrist: exactly 5 px in frames 0-2, 0 in frame 3
    result = pck(recorded, recorded + offsets, alpha=0.5)
    expected = dict.fromkeys(JOINT_NAMES, 1.0)
    expected.update(head=0.5, r_shoulder=0.0)
    expected["all"] = 26 / 32  # 4 + 2 frames missed of 8 joints x 4 frames
    assert result == expected
    # At alpha 0.1 (1 px) only the untouched joints and r_wrist's frame 3 are correct.
    small = pck(recorded, recorded + offsets, alpha=0.1)
    assert small["head"] == 0.0
    assert small["r_wrist"] == 0.25
    assert small["neck"] == 1.0


def test_pck_rejects_a_negative_alpha() -> None:
    with pytest.raises(InputError, match="alpha"):
        pck(still_poses(4), still_poses(4), alpha=-0.1)


# --- speed, acceleration, jerk ------------------------------------------------------------------


def test_half_amplitude_halves_speed_acceleration_and_jerk_exactly() -> None:
    recorded = swaying_poses()
    ratios = derivative_ratios(recorded, 0.5 * recorded, fps=30.0)
    assert list(ratios) == ["speed", "acceleration", "jerk"]
    for name in ("speed", "acceleration", "jerk"):
        assert list(ratios[name]) == ROWS
        assert set(ratios[name].values()) == {0.5}, name


def test_half_amplitude_around_an_offset_still_halves_the_motion() -> None:
    recorded = swaying_poses()
    centre = np.array([320.0, 240.0])
    ratios = derivative_ratios(recorded + centre, 0.5 * recorded + centre, fps=30.0)
    for name in ("speed", "acceleration", "jerk"):
        assert list(ratios[name].values()) == pytest.approx([0.5] * 9, rel=1e-9)


def test_derivative_ratio_of_constant_speeds_and_of_a_still_recorded_joint() -> None:
    # Recorded: every joint moves 1 px a frame to the right (30 px/s, no acceleration).
    # Generated: every joint moves 2 px a frame, except the head, 1 px a frame diagonally.
    recorded = still_poses(5)
    generated = still_poses(5)
    generated[:, :, 0] += np.arange(5)[:, None]
    generated[:, 0, 0] = recorded[:, 0, 0]
    generated[:, 0, 1] += np.arange(5)
    ratios = derivative_ratios(recorded, generated, fps=30.0)
    assert ratios["speed"]["head"] == pytest.approx(math.sqrt(2), rel=1e-15)
    assert ratios["speed"]["neck"] == 2.0
    # all: mean speed (7 * 60 + 30 * sqrt 2) / 8 px/s over the recorded 30 px/s.
    assert ratios["speed"]["all"] == pytest.approx((7 * 2 + math.sqrt(2)) / 8, rel=1e-15)
    # The recorded joints never accelerate: those ratios are undefined, not infinite.
    assert all(math.isnan(v) for v in ratios["acceleration"].values())
    assert all(math.isnan(v) for v in ratios["jerk"].values())


def test_derivative_ratios_reject_a_bad_frame_rate() -> None:
    with pytest.raises(InputError, match="frame rate"):
        derivative_ratios(still_poses(4), still_poses(4), fps=0)


# --- events: downbeats and phrase boundaries ----------------------------------------------------


def head_only(y: list[float] | np.ndarray) -> np.ndarray:
    poses = still_poses(len(y))
    poses[:, 0, 1] = y
    return poses


def test_event_displacement_by_hand() -> None:
    # fps 1: the moving average spans 3 frames (±1 s). Recorded head y = 0 0 3 0 0 0:
    # edge-padded 0 | 0 0 3 0 0 0 | 0, average 0 1 1 1 0 0, displacement d = 0 -1 2 -1 0 0.
    # One event at 2 s with a ±0.25 s window takes frame 2 only: |d| 2 there, elsewhere
    # (0 + 1 + 1 + 0 + 0) / 5 = 0.4. The generated head is still: d = 0 everywhere.
    recorded = head_only([0, 0, 3, 0, 0, 0])
    generated = head_only([0] * 6)
    result = event_displacement(recorded, generated, fps=1.0, event_times_s=[2.0])
    assert list(result) == [
        "recorded_at_events",
        "recorded_elsewhere",
        "generated_at_events",
        "generated_elsewhere",
        "recorded_ratio",
        "generated_ratio",
        "event_ratio_generated_vs_recorded",
    ]
    assert result["recorded_at_events"] == pytest.approx(2.0, rel=1e-12)
    assert result["recorded_elsewhere"] == pytest.approx(0.4, rel=1e-12)
    assert result["recorded_ratio"] == pytest.approx(5.0, rel=1e-12)
    assert result["generated_at_events"] == 0.0
    assert result["generated_elsewhere"] == 0.0
    assert math.isnan(result["generated_ratio"])  # 0 / 0
    assert result["event_ratio_generated_vs_recorded"] == 0.0
    # Events before 0 s or at or after the end (6 frames at 1 fps = 6 s) change nothing.
    outside = event_displacement(recorded, generated, 1.0, [-1.0, 2.0, 6.0, 100.0])
    assert outside == pytest.approx(result, nan_ok=True)
    # A ±1 s window takes frames 1-3: |d| (1 + 2 + 1) / 3 there, (0 + 0 + 0) / 3 elsewhere.
    wide = event_displacement(recorded, generated, 1.0, [2.0], window_s=1.0)
    assert wide["recorded_at_events"] == pytest.approx(4 / 3, rel=1e-12)
    assert wide["recorded_elsewhere"] == pytest.approx(0.0, abs=1e-15)


def test_event_displacement_without_event_frames_is_nan_not_an_error() -> None:
    recorded = head_only([0, 0, 3, 0, 0, 0])
    result = event_displacement(recorded, recorded, 1.0, [-3.0, 7.5])
    assert math.isnan(result["recorded_at_events"])
    assert math.isnan(result["generated_at_events"])
    assert math.isnan(result["recorded_ratio"])
    assert math.isnan(result["event_ratio_generated_vs_recorded"])
    assert result["recorded_elsewhere"] == pytest.approx(4 / 6, rel=1e-12)  # 0 1 2 1 0 0
    assert math.isnan(event_displacement(recorded, recorded, 1.0, [])["recorded_ratio"])


def test_a_head_that_bobs_at_events_and_a_flat_generated_head() -> None:
    fps = 30.0
    t = np.arange(int(20 * fps)) / fps
    events = np.arange(1.5, 20, 2.0)
    sway = 0.2 * np.sin(2 * np.pi * 2.0 * t)  # a fast 2 Hz sway, at events and elsewhere alike
    bob = -np.exp(-0.5 * ((t[:, None] - events[None, :]) / 0.08) ** 2).sum(axis=1)
    recorded = head_only(300 + sway + bob)  # head up (y smaller) at every event
    flat = head_only(np.full(t.size, 300.0))
    result = event_displacement(recorded, flat, fps, events)
    assert result["recorded_ratio"] > 2
    assert result["generated_at_events"] < 1e-9
    assert result["event_ratio_generated_vs_recorded"] < 1e-9
    # A generated head that sways but does not bob moves about as much at events as elsewhere.
    swaying = event_displacement(recorded, head_only(300 + sway), fps, events)
    assert 0.5 < swaying["generated_ratio"] < 2
    assert swaying["event_ratio_generated_vs_recorded"] < 0.5


def test_event_displacement_rejects_an_unknown_joint() -> None:
    with pytest.raises(InputError, match="joint 'nose' is unknown"):
        event_displacement(still_poses(4), still_poses(4), 30.0, [0.0], joint="nose")


def test_phrase_boundaries_are_every_fourth_downbeat_after_the_first() -> None:
    downbeats = np.arange(12, dtype=float)  # bars 1..12 start at 0..11 s
    np.testing.assert_array_equal(phrase_boundaries(downbeats), [4.0, 8.0])
    np.testing.assert_array_equal(phrase_boundaries(downbeats, 3), [3.0, 6.0, 9.0])
    assert phrase_boundaries([0.0, 2.0], 4).size == 0
    with pytest.raises(InputError, match="bars_per_phrase"):
        phrase_boundaries(downbeats, 0)


# --- evaluate, summarize, to_table --------------------------------------------------------------

METRICS = ["mae", "pck@0.1", "pck@0.2", "speed_ratio", "acceleration_ratio", "jerk_ratio"]


def test_evaluate_keys_in_order_and_values_from_the_metric_functions() -> None:
    recorded = swaying_poses(90)
    generated = 0.5 * recorded
    result = evaluate(recorded, generated, fps=30.0)
    assert list(result) == METRICS
    assert result["mae"] == mae_per_joint(recorded, generated)
    assert result["pck@0.2"] == pck(recorded, generated, 0.2)
    assert set(result["jerk_ratio"].values()) == {0.5}

    downbeats = np.arange(0.0, 3.0, 0.25)  # 12 downbeats; phrase boundaries at 1 s and 2 s
    with_beats = evaluate(recorded, generated, 30.0, downbeat_times_s=downbeats)
    assert list(with_beats) == [*METRICS, "head_at_downbeats", "head_at_phrase_boundaries"]
    assert with_beats["head_at_phrase_boundaries"] == event_displacement(
        recorded, generated, 30.0, [1.0, 2.0]
    )
    assert with_beats["head_at_downbeats"] == event_displacement(
        recorded, generated, 30.0, downbeats
    )


def test_summarize_weights_by_frames_and_ignores_nan() -> None:
    first = {"mae": {"head": 1.0, "all": 2.0}, "head_at_downbeats": {"recorded_ratio": 4.0}}
    second = {"mae": {"head": 3.0, "all": math.nan}}
    weighted = summarize([first, second], weights=[100, 300])
    # head: (1 * 100 + 3 * 300) / 400 = 2.5; all: only the first is a number.
    assert weighted == {
        "mae": {"head": 2.5, "all": 2.0},
        "head_at_downbeats": {"recorded_ratio": 4.0},
    }
    assert summarize([first, second])["mae"]["head"] == 2.0
    both_nan = summarize([{"x": {"a": math.nan}}, {"x": {"a": math.nan}}])
    assert math.isnan(both_nan["x"]["a"])


def test_summarize_of_repeated_evaluations_is_the_evaluation() -> None:
    recorded = swaying_poses(60)
    result = evaluate(recorded, 0.5 * recorded + 0.25, 30.0, downbeat_times_s=[0.5, 1.0, 1.5])
    summary = summarize([result, result, result], weights=[60, 60, 60])
    assert list(summary) == list(result)
    for key, values in result.items():
        assert summary[key] == pytest.approx(values, rel=1e-12, nan_ok=True), key


def test_summarize_rejects_bad_weights() -> None:
    with pytest.raises(InputError, match="no results"):
        summarize([])
    with pytest.raises(InputError, match="2 results and 3 weights"):
        summarize([{"mae": {"all": 1.0}}] * 2, weights=[1, 2, 3])
    with pytest.raises(InputError, match="all 0"):
        summarize([{"mae": {"all": 1.0}}] * 2, weights=[0, 0])


def test_to_table_has_a_row_a_joint_and_stable_columns() -> None:
    recorded = swaying_poses(60)
    result = evaluate(recorded, 0.5 * recorded, 30.0, downbeat_times_s=[0.5, 1.0])
    table = to_table(result)
    assert isinstance(table, pd.DataFrame)
    assert table.shape == (9, 6)
    assert list(table.columns) == METRICS == list(TABLE_COLUMNS)
    assert list(table.index) == ROWS
    assert table.index.name == "joint"
    assert table.loc["r_wrist", "mae"] == result["mae"]["r_wrist"]
    assert table.loc["all", "speed_ratio"] == 0.5
    assert to_table(summarize([result, result])).shape == (9, 6)
    with pytest.raises(InputError, match="lacks pck@0.1"):
        to_table({k: v for k, v in result.items() if k != "pck@0.1"})


# --- the figure ---------------------------------------------------------------------------------


def png_size_px(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def report_inputs() -> tuple[pd.DataFrame, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    recorded = swaying_poses(150)
    generated = 0.6 * recorded
    table = to_table(evaluate(recorded, generated, 30.0))
    time_s = np.arange(150) / 30.0
    return table, (time_s, recorded[:, 0, 1], generated[:, 0, 1])


def test_plot_motion_report_writes_a_150_dpi_png(tmp_path: Path) -> None:
    table, head_trace = report_inputs()
    path = tmp_path / "figures" / "motion.png"
    written = plot_motion_report(
        table, path, "Take 1", head_trace=head_trace, downbeat_times_s=[0.0, 2.0, 4.0, 9.0]
    )
    assert written == path
    assert path.stat().st_size > 10_000
    assert png_size_px(path) == (1350, 1530)  # 9 x 10.2 inches at 150 dpi
    assert sorted(p.name for p in path.parent.iterdir()) == ["motion.png"]  # no partial file


def test_plot_motion_report_writes_a_pdf_and_copes_with_nan_ratios(tmp_path: Path) -> None:
    table, _ = report_inputs()
    table.loc["head", "jerk_ratio"] = math.nan
    path = tmp_path / "motion.pdf"
    plot_motion_report(table, path, "Without the head trace")
    data = path.read_bytes()
    assert data.startswith(b"%PDF-")
    assert data.rstrip().endswith(b"%%EOF")
    assert len(data) > 10_000


def test_plot_motion_report_times_the_head_trace_by_fps(tmp_path: Path) -> None:
    table, (_, recorded_y, generated_y) = report_inputs()
    path = tmp_path / "motion.png"
    plot_motion_report(table, path, "Frames at 1 / fps", (None, recorded_y, generated_y), fps=25.0)
    assert png_size_px(path) == (1350, 1530)


def test_plot_motion_report_rejects_other_formats_and_bad_tables(tmp_path: Path) -> None:
    table, _ = report_inputs()
    with pytest.raises(InputError, match=r"expected \.png or \.pdf"):
        plot_motion_report(table, tmp_path / "motion.jpg", "x")
    with pytest.raises(InputError, match="lacks the columns jerk_ratio"):
        plot_motion_report(table.drop(columns="jerk_ratio"), tmp_path / "motion.png", "x")
    assert list(tmp_path.iterdir()) == []


def test_measurement_jitter_does_not_pass_for_agility() -> None:
    # the recorded joint is the generated motion plus 1 unit of frame-to-frame jitter
    rng = np.random.default_rng(0)
    t = np.arange(300) / 30.0
    generated = np.zeros((300, 8, 2))
    generated[:, :, 0] = 20 * np.sin(2 * np.pi * 0.5 * t)[:, None]
    recorded = generated + rng.normal(0, 1.0, generated.shape)
    raw = derivative_ratios(recorded, generated, fps=30.0, smoothing_frames=1)["speed"]["all"]
    smoothed = derivative_ratios(recorded, generated, fps=30.0)["speed"]["all"]
    assert raw < 0.8  # unsmoothed, the jitter makes the recording look far more agile
    assert abs(smoothed - 1) < abs(raw - 1) and smoothed > 0.85
