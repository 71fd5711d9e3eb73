"""Kinematic helpers shared by the objective measures (:mod:`.motion`, :mod:`.field_measures`)."""

from __future__ import annotations

import math

import numpy as np

from m2p_eval.model.config import GenerationSettings
from m2p_eval.pose.joints import JOINT_NAMES

ALL = "all"
#: The moving average both sequences get before speeds and energies (generation's own, 7 frames),
#: so that a recording's frame-to-frame jitter does not pass for motion.
SMOOTHING_FRAMES = GenerationSettings().smoothing_frames


def _ratio(numerator: float, denominator: float) -> float:
    """numerator / denominator, NaN where the denominator is 0 or either is NaN."""
    if denominator == 0 or math.isnan(numerator) or math.isnan(denominator):
        return math.nan
    return float(numerator / denominator)


def _per_joint(values: np.ndarray, pooled: float) -> dict[str, float]:
    result = {name: float(value) for name, value in zip(JOINT_NAMES, values, strict=True)}
    result[ALL] = float(pooled)
    return result


def _derivative_magnitudes(poses: np.ndarray, order: int, fps: float) -> np.ndarray:
    """|k-th finite difference| * fps**k per frame and joint, in units/s**k."""
    difference = np.diff(poses, n=order, axis=0) * fps**order
    return np.sqrt(np.sum(difference**2, axis=-1))


def _moving_average(poses: np.ndarray, frames: int) -> np.ndarray:
    """Centred moving average over ``frames`` frames, only where the window is full (the poses
    as they are when they are too few for it and three differences)."""
    if frames <= 1 or len(poses) < frames + 3:
        return poses
    kernel = np.ones(frames) / frames
    return np.apply_along_axis(lambda column: np.convolve(column, kernel, "valid"), 0, poses)
