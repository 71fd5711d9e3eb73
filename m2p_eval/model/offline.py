"""Offline generation: a whole performance's piano roll (and metric features) to poses.

Conventions (frames at the model's fps; frame ``f`` covers ``[f / fps, (f + 1) / fps)``):

- The network's output for frame ``f`` reads input frames ``[f - tau, f + tau)``.
- Edges. ``edge="silence"`` pads the input with ``tau`` silent frames at both ends, so every frame
  gets a generated pose. ``edge="authors"`` reproduces the authors' code: only frames
  ``tau .. n - tau - 1`` are generated and the first and last ``tau`` frames hold the mean pose.
- Smoothing: a centred moving average of ``smoothing_frames`` frames. The authors' form
  (``numpy.convolve(..., "same")``, zero-padded ends) is used with ``edge="authors"``; otherwise
  the ends repeat the first and last pose, so the average does not pull them towards the mean.
- Pixels: ``normalised * std + mean``. The authors' code does this in float32 and truncates to
  int (``truncate_pixels``).
"""

from __future__ import annotations

import numpy as np
import torch

from m2p_eval.model.network import GenerationSettings, MIDI2Pose
from m2p_eval.pose.normalization import Normalization


def pad_for_windows(features: np.ndarray, window_half: int, edge: str) -> np.ndarray:
    """Input frames laid out so that output frame f's window is columns [f, f + 2 tau).

    With ``edge="silence"`` the result has n + 2 tau - 1 columns (tau zeros before, tau - 1
    after); with ``edge="authors"`` it is the input itself (outputs for frames tau.. only).
    """
    if edge == "authors":
        return features
    pad = np.zeros((features.shape[0], window_half), dtype=features.dtype)
    return np.concatenate([pad, features, pad[:, : window_half - 1]], axis=1)


@torch.no_grad()
def raw_poses(
    model: MIDI2Pose,
    piano_roll: np.ndarray,
    metric: np.ndarray | None = None,
    edge: str = "silence",
) -> np.ndarray:
    """The network's output, normalised, (frames, 16): one row per frame that gets one.

    With ``edge="authors"`` the rows are frames tau .. n - tau - 1, else all n frames; one LSTM
    state is carried from the first row to the last.
    """
    model.eval()
    tau = model.config.window_half
    roll = torch.from_numpy(pad_for_windows(np.asarray(piano_roll, np.float32), tau, edge))
    metric_t = None
    if model.metric is not None:
        if metric is None:
            raise ValueError("this model uses beat features: pass the metric features")
        metric_t = torch.from_numpy(pad_for_windows(np.asarray(metric, np.float32), tau, edge))
    elif metric is not None:
        metric_t = None  # a model without the metric branch ignores beats
    if edge == "authors":
        # Frame f reads [f - tau, f + tau) for f = tau .. n - tau - 1: exactly n - 2 tau + 1
        # windows fit, and the authors stop one short of that.
        n = roll.shape[1]
        roll = roll[:, : max(0, n - 1)]
        if metric_t is not None:
            metric_t = metric_t[:, : max(0, n - 1)]
    features = model.encode_sequence(roll, metric_t)
    if features.shape[0] == 0:
        return np.zeros((0, 2 * model.config.n_joints), dtype=np.float32)
    out, _ = model.decode(features.unsqueeze(0))
    return out[0].numpy()


def smooth(poses: np.ndarray, frames: int, edge: str) -> np.ndarray:
    """Centred moving average over ``frames`` frames, per coordinate (see the module docstring)."""
    if frames <= 1 or len(poses) == 0:
        return poses.astype(np.float32, copy=True)
    kernel = np.ones(frames) / frames
    out = np.empty(poses.shape, dtype=np.float32)
    half = frames // 2
    for j in range(poses.shape[1]):
        column = poses[:, j]
        if edge == "authors":
            out[:, j] = np.convolve(column, kernel, "same")
        else:
            padded = np.concatenate(
                [np.repeat(column[:1], half), column, np.repeat(column[-1:], half)]
            )
            out[:, j] = np.convolve(padded, kernel, "valid")
    return out


def finish_poses(
    raw: np.ndarray, n_frames: int, window_half: int, settings: GenerationSettings
) -> np.ndarray:
    """Smoothed normalised poses for all n frames, (n_frames, 16) float32."""
    smoothed = smooth(raw, settings.smoothing_frames, settings.edge)
    if settings.edge != "authors":
        return smoothed[:n_frames]
    out = np.zeros((n_frames, raw.shape[1]), dtype=np.float32)
    out[window_half : window_half + len(smoothed)] = smoothed[: max(0, n_frames - window_half)]
    return out


def to_pixels(poses: np.ndarray, normalization: Normalization, truncate: bool) -> np.ndarray:
    """Normalised (frames, 16) -> pixels (frames, 8, 2), in float32 as the authors' code does."""
    xy = poses.reshape(len(poses), -1, 2).astype(np.float32)
    xy = xy * np.float32(normalization.std)
    xy[:, :, 0] += np.float32(normalization.mean_x)
    xy[:, :, 1] += np.float32(normalization.mean_y)
    return xy.astype(np.int32) if truncate else xy


def generate_normalized(
    model: MIDI2Pose,
    settings: GenerationSettings,
    piano_roll: np.ndarray,
    metric: np.ndarray | None = None,
) -> np.ndarray:
    """Smoothed poses in the network's normalised coordinates, one row per frame (n, 16)."""
    raw = raw_poses(model, piano_roll, metric, settings.edge)
    return finish_poses(raw, piano_roll.shape[1], model.config.window_half, settings)
