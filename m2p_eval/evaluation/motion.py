"""Objective motion metrics: a generated pose sequence against the recorded one of the same take.

Conventions
-----------
- Both sequences are float arrays shaped (n_frames, 8, 2): frame, joint (in the order of
  :data:`m2p_eval.pose.joints.JOINT_NAMES`), then x and y. Frame k is at k / fps seconds. Both
  have the same number of frames (at least 4, so that a third difference exists) and the same
  coordinates, pixels or normalised units: every length and error is in the input's units, every
  speed in units/s, acceleration in units/s^2 and jerk in units/s^3.
- y grows downward, as in the camera image and in the normalised coordinates
  (:mod:`m2p_eval.pose.normalization` centres and scales, it does not flip).
- Per-joint metrics come as a dict keyed by joint name, plus ``"all"``, which pools every joint
  and frame (for a mean this equals the mean over joints; for a ratio it is the ratio of the
  pooled means, not the mean of the per-joint ratios).
- A ratio whose denominator is 0 (a joint that does not move in the recorded take, say) is NaN,
  as is a mean over no frames; :func:`summarize` ignores NaNs.
- :func:`evaluate` returns every metric as one ordered dict; :func:`to_table` makes it a
  DataFrame with one row a joint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from m2p_eval.errors import InputError
from m2p_eval.evaluation.kinematics import (
    ALL,
    SMOOTHING_FRAMES,
    _derivative_magnitudes,
    _moving_average,
    _per_joint,
    _ratio,
)
from m2p_eval.pose.joints import JOINT_NAMES, N_JOINTS

MIN_FRAMES = 4
DERIVATIVES: tuple[str, ...] = ("speed", "acceleration", "jerk")
PCK_ALPHAS: tuple[float, ...] = (0.1, 0.2)
TABLE_COLUMNS: tuple[str, ...] = (
    "mae",
    "pck@0.1",
    "pck@0.2",
    "speed_ratio",
    "acceleration_ratio",
    "jerk_ratio",
)
EVENT_FIELDS: tuple[str, ...] = (
    "recorded_at_events",
    "recorded_elsewhere",
    "generated_at_events",
    "generated_elsewhere",
    "recorded_ratio",
    "generated_ratio",
    "event_ratio_generated_vs_recorded",
)
# Half the span of the moving average that event_displacement subtracts, in seconds.
TREND_HALF_SPAN_S = 1.0
# Frame times are k / fps in floating point: a frame exactly window_s from an event counts.
_TIME_TOLERANCE_S = 1e-9


def _as_poses(poses: object, name: str) -> np.ndarray:
    try:
        array = np.asarray(poses, dtype=float)
    except (TypeError, ValueError) as error:
        raise InputError(f"the {name} poses are not numbers: {error}") from None
    return array


def validate(recorded: np.ndarray, generated: np.ndarray) -> None:
    """Check both sequences are finite, shaped (n_frames, 8, 2) alike, with n_frames >= 4.

    Raises :class:`~m2p_eval.errors.InputError` (a ValueError) naming what is wrong.
    """
    shapes = {}
    for name, poses in (("recorded", recorded), ("generated", generated)):
        array = _as_poses(poses, name)
        if array.ndim != 3 or array.shape[1:] != (N_JOINTS, 2):
            raise InputError(
                f"the {name} poses are shaped {array.shape}; expected (n_frames, {N_JOINTS}, 2): "
                f"frames, the joints {', '.join(JOINT_NAMES)}, then x and y"
            )
        if array.shape[0] < MIN_FRAMES:
            raise InputError(
                f"the {name} poses have {array.shape[0]} frames; expected at least {MIN_FRAMES}, "
                "so that speed, acceleration and jerk can be computed"
            )
        bad = ~np.isfinite(array)
        if bad.any():
            frame, joint, axis = np.argwhere(bad)[0]
            raise InputError(
                f"the {name} poses have {int(bad.sum())} non-finite coordinates, the first at "
                f"frame {frame}, {JOINT_NAMES[joint]}_{'xy'[axis]}; expected finite numbers "
                "(interpolate missing points first)"
            )
        shapes[name] = array.shape
    if shapes["recorded"] != shapes["generated"]:
        raise InputError(
            f"the recorded poses have {shapes['recorded'][0]} frames and the generated "
            f"{shapes['generated'][0]}; expected the same take, frame for frame"
        )


def mae_per_joint(recorded: np.ndarray, generated: np.ndarray) -> dict[str, float]:
    """Mean absolute error per joint over frames and both coordinates, in input units.

    ``"all"`` is the mean over every coordinate, which equals the mean over joints.
    """
    validate(recorded, generated)
    error = np.abs(np.asarray(generated, dtype=float) - np.asarray(recorded, dtype=float))
    return _per_joint(error.mean(axis=(0, 2)), error.mean())


def skeleton_size(recorded: np.ndarray) -> float:
    """The PCK reference length, in input units.

    In each frame, the larger of the width and the height of the bounding box of the 8 recorded
    joints; then the median over frames (robust to a few badly tracked frames). This is the
    usual PCK normalisation for 2-D pose when no torso or head box is annotated. A skeleton
    whose joints all coincide has size 0.
    """
    poses = np.asarray(recorded, dtype=float)
    validate(poses, poses)
    extent = poses.max(axis=1) - poses.min(axis=1)  # (n_frames, 2): width, height
    return float(np.median(extent.max(axis=1)))


def _distances(recorded: np.ndarray, generated: np.ndarray) -> np.ndarray:
    """Euclidean distance per frame and joint, (n_frames, 8), in input units."""
    difference = np.asarray(generated, dtype=float) - np.asarray(recorded, dtype=float)
    return np.sqrt(np.sum(difference**2, axis=-1))


def pck(recorded: np.ndarray, generated: np.ndarray, alpha: float) -> dict[str, float]:
    """Percentage of correct keypoints, as a fraction 0..1, per joint and ``"all"``.

    A generated joint is correct in a frame when its Euclidean distance from the recorded joint
    is at most (<=) ``alpha * skeleton_size(recorded)``.
    """
    validate(recorded, generated)
    if not (math.isfinite(alpha) and alpha >= 0):
        raise InputError(f"PCK's alpha is {alpha!r}; expected a finite number >= 0")
    threshold = alpha * skeleton_size(recorded)
    correct = _distances(recorded, generated) <= threshold
    return _per_joint(correct.mean(axis=0), correct.mean())


def _check_fps(fps: float) -> float:
    if not (isinstance(fps, (int, float, np.number)) and math.isfinite(fps) and fps > 0):
        raise InputError(
            f"the frame rate is {fps!r}; expected a positive number of frames a second"
        )
    return float(fps)


def derivative_ratios(
    recorded: np.ndarray,
    generated: np.ndarray,
    fps: float,
    smoothing_frames: int = SMOOTHING_FRAMES,
) -> dict[str, dict[str, float]]:
    """Generated over recorded mean speed, acceleration and jerk, per joint and ``"all"``.

    For k = 1, 2, 3 ("speed", "acceleration", "jerk"): the mean over frames of the magnitude of
    the k-th finite difference (``np.diff``) times fps**k, units/s**k, of the generated joint,
    divided by that of the recorded joint. Below 1 the generated joint is less agile; ``"all"``
    divides the means pooled over every joint. NaN where the recorded mean is 0.

    Both sequences are first smoothed by the same centred moving average of ``smoothing_frames``
    frames (7, as generation smooths; 1 = none), so that frame-to-frame measurement jitter in a
    recording (pose estimators jitter by pixels) does not pass for agility.
    """
    validate(recorded, generated)
    fps = _check_fps(fps)
    recorded = _moving_average(np.asarray(recorded, dtype=float), smoothing_frames)
    generated = _moving_average(np.asarray(generated, dtype=float), smoothing_frames)
    result = {}
    for order, name in enumerate(DERIVATIVES, start=1):
        recorded_mag = _derivative_magnitudes(recorded, order, fps)
        generated_mag = _derivative_magnitudes(generated, order, fps)
        per_joint = [
            _ratio(g, r)
            for g, r in zip(generated_mag.mean(axis=0), recorded_mag.mean(axis=0), strict=True)
        ]
        result[name] = _per_joint(
            np.array(per_joint), _ratio(generated_mag.mean(), recorded_mag.mean())
        )
    return result


def _times(values: object, name: str) -> np.ndarray:
    try:
        times = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"the {name} are not numbers; expected times in seconds") from None
    if times.ndim != 1 or not np.isfinite(times).all():
        raise InputError(f"the {name} are not a flat list of finite times in seconds")
    return times


def _vertical_displacement(y: np.ndarray, fps: float) -> np.ndarray:
    """y minus its centred moving average over ±1 s (2·round(fps)+1 frames), edges repeated."""
    half = max(1, round(TREND_HALF_SPAN_S * fps))
    padded = np.pad(y, half, mode="edge")
    trend = np.convolve(padded, np.ones(2 * half + 1) / (2 * half + 1), mode="valid")
    return y - trend


def _mean_or_nan(values: np.ndarray) -> float:
    return float(values.mean()) if values.size else math.nan


def event_displacement(
    recorded: np.ndarray,
    generated: np.ndarray,
    fps: float,
    event_times_s: Sequence[float] | np.ndarray,
    joint: str = "head",
    window_s: float = 0.25,
) -> dict[str, float]:
    """How much a joint moves vertically around events (downbeats, phrase ends) and elsewhere.

    For each sequence, d(t) = y(t) minus the centred moving average of y over 2 s (±1 s, that is
    2·round(fps)+1 frames, the first and last value repeated beyond the ends). Event frames are
    those within ±window_s of an event; events outside the sequence (before 0 s or at or after
    n_frames / fps) are ignored. Returns, in input units, the mean |d| over event frames and
    over the other frames for both sequences, each sequence's ratio of the two, and
    ``event_ratio_generated_vs_recorded`` = generated_at_events / recorded_at_events (near 0:
    the generated joint stays flat where the pianist moved). With no event frames (or no other
    frames) the affected means and ratios are NaN rather than an error, so that a short take
    without events can still be evaluated and averaged.
    """
    validate(recorded, generated)
    fps = _check_fps(fps)
    if joint not in JOINT_NAMES:
        raise InputError(
            f"the joint {joint!r} is unknown; expected one of {', '.join(JOINT_NAMES)}"
        )
    if not (math.isfinite(window_s) and window_s >= 0):
        raise InputError(f"the event window is {window_s!r} s; expected a finite number >= 0")
    events = _times(event_times_s, "event times")
    n_frames = np.shape(recorded)[0]
    events = events[(events >= 0) & (events < n_frames / fps)]
    frame_times = np.arange(n_frames) / fps
    if events.size:
        gap = np.abs(frame_times[:, None] - events[None, :]).min(axis=1)
        at_events = gap <= window_s + _TIME_TOLERANCE_S
    else:
        at_events = np.zeros(n_frames, dtype=bool)

    index = JOINT_NAMES.index(joint)
    means = {}
    for name, poses in (("recorded", recorded), ("generated", generated)):
        y = np.asarray(poses, dtype=float)[:, index, 1]
        size = np.abs(_vertical_displacement(y, fps))
        means[f"{name}_at_events"] = _mean_or_nan(size[at_events])
        means[f"{name}_elsewhere"] = _mean_or_nan(size[~at_events])
    result = dict(means)
    for name in ("recorded", "generated"):
        result[f"{name}_ratio"] = _ratio(means[f"{name}_at_events"], means[f"{name}_elsewhere"])
    result["event_ratio_generated_vs_recorded"] = _ratio(
        means["generated_at_events"], means["recorded_at_events"]
    )
    return {field: result[field] for field in EVENT_FIELDS}


def phrase_boundaries(
    downbeat_times_s: Sequence[float] | np.ndarray, bars_per_phrase: int = 4
) -> np.ndarray:
    """The downbeats that end a phrase of ``bars_per_phrase`` bars, in seconds.

    ``downbeats[bars_per_phrase::bars_per_phrase]``: with 4, the starts of bars 5, 9, 13, ...,
    that is the boundaries after the 1st, 2nd, 3rd, ... four-bar phrase, counted from the first
    downbeat. The first downbeat itself (the piece's start) is not a boundary.
    """
    if isinstance(bars_per_phrase, bool) or not isinstance(bars_per_phrase, (int, np.integer)):
        raise InputError(f"bars_per_phrase is {bars_per_phrase!r}; expected a whole number >= 1")
    if bars_per_phrase < 1:
        raise InputError(f"bars_per_phrase is {bars_per_phrase}; expected a whole number >= 1")
    downbeats = _times(downbeat_times_s, "downbeat times")
    return downbeats[bars_per_phrase::bars_per_phrase].copy()


def evaluate(
    recorded: np.ndarray,
    generated: np.ndarray,
    fps: float,
    downbeat_times_s: Sequence[float] | np.ndarray | None = None,
    bars_per_phrase: int = 4,
    piano_roll: np.ndarray | None = None,
    beats_s: Sequence[float] | np.ndarray | None = None,
    onsets_s: Sequence[float] | np.ndarray | None = None,
) -> dict[str, dict[str, float]]:
    """Every motion metric of one take, as an ordered dict.

    Keys, in order: "mae", "pck@0.1", "pck@0.2", "speed_ratio", "acceleration_ratio",
    "jerk_ratio" (each a dict per joint plus "all"), then, when downbeats are given,
    "head_at_downbeats" and "head_at_phrase_boundaries" (:func:`event_displacement` of the head
    with the default ±0.25 s window, at every downbeat and at :func:`phrase_boundaries`), then,
    when the take's piano roll (128, n_frames) is given, the field's measures of
    :func:`~m2p_eval.evaluation.field_measures.field_measures`: "energy_ratio" (per joint and
    "all"), "beat_align" (against the note onsets ``onsets_s``, else the roll's, and the
    beats ``beats_s``), "diversity",
    "wrist_keyboard".
    """
    validate(recorded, generated)
    fps = _check_fps(fps)
    result: dict[str, dict[str, float]] = {"mae": mae_per_joint(recorded, generated)}
    for alpha in PCK_ALPHAS:
        result[f"pck@{alpha}"] = pck(recorded, generated, alpha)
    for name, ratios in derivative_ratios(recorded, generated, fps).items():
        result[f"{name}_ratio"] = ratios
    if downbeat_times_s is not None:
        downbeats = _times(downbeat_times_s, "downbeat times")
        result["head_at_downbeats"] = event_displacement(recorded, generated, fps, downbeats)
        result["head_at_phrase_boundaries"] = event_displacement(
            recorded, generated, fps, phrase_boundaries(downbeats, bars_per_phrase)
        )
    if piano_roll is not None:
        from m2p_eval.evaluation.field_measures import field_measures

        beats = None if beats_s is None else _times(beats_s, "beat times")
        onsets = None if onsets_s is None else _times(onsets_s, "note onset times")
        result |= field_measures(
            np.asarray(recorded, float),
            np.asarray(generated, float),
            fps,
            piano_roll,
            beats,
            onsets,
        )
    return result


def _weighted_nanmean(values: list[float], weights: np.ndarray) -> float:
    array = np.asarray(values, dtype=float)
    keep = ~np.isnan(array) & (weights > 0)
    if not keep.any():
        return math.nan
    return float(np.sum(array[keep] * weights[keep]) / np.sum(weights[keep]))


def _summarize_level(mappings: list[dict | None], weights: np.ndarray, where: str) -> dict:
    keys: list[str] = []
    for mapping in mappings:
        for key in mapping or {}:
            if key not in keys:
                keys.append(key)
    result = {}
    for key in keys:
        present = [m[key] for m in mappings if m is not None and key in m]
        if all(isinstance(value, dict) for value in present):
            children = [m.get(key) if m is not None else None for m in mappings]
            result[key] = _summarize_level(children, weights, f"{where}[{key!r}]")
            continue
        values = []
        for mapping in mappings:
            value = math.nan if mapping is None else mapping.get(key, math.nan)
            if isinstance(value, dict) or not isinstance(value, (int, float, np.number)):
                raise InputError(
                    f"the results' {where}[{key!r}] is a number in some and not in others; "
                    "expected outputs of evaluate()"
                )
            values.append(float(value))
        result[key] = _weighted_nanmean(values, weights)
    return result


def summarize(results: list[dict], weights: list[int] | None = None) -> dict:
    """Average several takes' :func:`evaluate` outputs, key by key, with the same nesting.

    Each number is the mean over takes, weighted by ``weights`` (e.g. each take's number of
    frames) when given, else equal. NaNs are ignored (a weighted nanmean), as is a key that a
    take lacks (one without downbeats, say); a number with no take to average is NaN.
    """
    if not results:
        raise InputError("there are no results to summarize; expected at least one take's")
    if weights is None:
        weight_array = np.ones(len(results))
    else:
        weight_array = np.asarray(weights, dtype=float)
        if weight_array.shape != (len(results),):
            raise InputError(
                f"there are {len(results)} results and {weight_array.size} weights; "
                "expected one weight a result"
            )
        if not np.isfinite(weight_array).all() or (weight_array < 0).any():
            raise InputError("the weights are not all finite and >= 0; expected frame counts")
        if not (weight_array > 0).any():
            raise InputError("the weights are all 0; expected at least one positive frame count")
    return _summarize_level(list(results), weight_array, "results")


def to_table(result: dict) -> pd.DataFrame:
    """One row a joint (then "all"), one column a per-joint metric, from evaluate or summarize.

    Columns, always in this order: mae, pck@0.1, pck@0.2, speed_ratio, acceleration_ratio,
    jerk_ratio, then energy_ratio when the result has it (a piano roll was given); the index is
    named "joint".
    """
    missing = [column for column in TABLE_COLUMNS if column not in result]
    if missing:
        raise InputError(
            f"the result lacks {', '.join(missing)}; expected an output of evaluate() or summarize()"
        )
    rows = (*JOINT_NAMES, ALL)
    columns = [*TABLE_COLUMNS, *(["energy_ratio"] if "energy_ratio" in result else [])]
    data = {
        column: [float(result[column].get(row, math.nan)) for row in rows] for column in columns
    }
    table = pd.DataFrame(data, index=pd.Index(rows, name="joint"), columns=columns)
    return table


__all__ = [
    "ALL",
    "DERIVATIVES",
    "EVENT_FIELDS",
    "TABLE_COLUMNS",
    "derivative_ratios",
    "evaluate",
    "event_displacement",
    "mae_per_joint",
    "pck",
    "phrase_boundaries",
    "skeleton_size",
    "summarize",
    "to_table",
]
