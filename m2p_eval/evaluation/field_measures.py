"""The motion-generation field's measures, for a 2-D upper body at a piano.

The conventions are :mod:`m2p_eval.evaluation.motion`'s: poses are (n_frames, 8, 2) arrays in
:data:`~m2p_eval.pose.joints.JOINT_NAMES` order, frame k at k / fps seconds; a piano roll is
(128, n_frames), 1 where a MIDI pitch sounds in that frame.

- **Beat and onset alignment** (Bailando's and AIST++'s beat-align score, adapted to a pianist):
  the *kinematic accents* are the local minima of the skeleton's speed (the mean over the eight
  joints of their speed, smoothed by a Gaussian of ``ACCENT_SMOOTHING_FRAMES`` frames), the
  moments a movement stops or turns. ``align(a, b)`` is the mean over the times of ``a`` of
  ``exp(-d**2 / (2 sigma**2))``, ``d`` the distance to the nearest time of ``b`` and ``sigma``
  ``ALIGN_SIGMA_S`` (0.1 s, the tolerance): 1 when every time of ``a`` has one of ``b`` on it,
  about 0 when none is within 0.3 s. Both directions are reported: accents to note onsets
  (does the motion stop on the notes?) and onsets to accents (is there an accent for every
  note?), the same with the beats.
- **Diversity**: the mean Euclidean distance between every two windows of
  ``DIVERSITY_WINDOW_S`` seconds (every ``DIVERSITY_HOP_S``) of the whole pose, flattened
  (units of the input); a model that makes the same gesture all the time has little, a frozen
  one none. Reported for the recorded and the generated motion and as their ratio.
- **Wrists that follow the keyboard**: for each wrist, the Pearson correlation between its
  horizontal position and the mean pitch of the notes sounding in its half of the keyboard
  (the right wrist: pitches from ``SPLIT_PITCH``, middle C, up; the left: below), over the
  frames where that half sounds; recorded and generated, and the generated minus the recorded.
- **Motion energy per joint**: the mean squared speed of each joint (units**2/s**2) after the
  7-frame moving average the speed ratios use (so that a recording's jitter is not energy),
  generated over recorded.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.distance import pdist

from m2p_eval.errors import InputError
from m2p_eval.evaluation.kinematics import (
    SMOOTHING_FRAMES,
    _derivative_magnitudes,
    _moving_average,
    _per_joint,
    _ratio,
)
from m2p_eval.pose.joints import JOINT_NAMES

ACCENT_SMOOTHING_FRAMES = 2.0  # Gaussian sigma, frames
ALIGN_SIGMA_S = 0.1
DIVERSITY_WINDOW_S = 1.5
DIVERSITY_HOP_S = 0.5
SPLIT_PITCH = 60
#: The wrists and the half of the keyboard each plays.
WRISTS = {"r_wrist": "upper", "l_wrist": "lower"}
ALIGN_FIELDS = (
    "accents_to_onsets",
    "onsets_to_accents",
    "accents_to_beats",
    "beats_to_accents",
)


def skeleton_speed(poses: np.ndarray, fps: float) -> np.ndarray:
    """Per frame step, the mean over joints of their speed (units/s), n_frames - 1 values."""
    return _derivative_magnitudes(np.asarray(poses, dtype=float), 1, fps).mean(axis=1)


def sliding_windows(motion: np.ndarray, window: int, hop: int) -> np.ndarray:
    """Windows of ``window`` frames every ``hop`` frames, each flattened frame by frame:
    (n_windows, window * coordinates a frame)."""
    flat = np.asarray(motion).reshape(len(motion), -1)
    if len(flat) < window:
        return np.zeros((0, window * flat.shape[1]), flat.dtype)
    view = sliding_window_view(flat, window, axis=0)[::hop]  # (windows, coordinates, frames)
    return view.transpose(0, 2, 1).reshape(len(view), -1)


def kinematic_accents(poses: np.ndarray, fps: float) -> np.ndarray:
    """Times (seconds) of the local minima of the smoothed skeleton speed: a speed sample lies
    between frames k and k + 1, at (k + 0.5) / fps. A motion that does not move has none."""
    speed = skeleton_speed(np.asarray(poses, dtype=float), fps)
    if len(speed) < 3 or not np.any(speed > 1e-12):
        return np.zeros(0)
    smooth = gaussian_filter1d(speed, ACCENT_SMOOTHING_FRAMES, mode="nearest")
    inner = np.flatnonzero((smooth[1:-1] < smooth[:-2]) & (smooth[1:-1] <= smooth[2:])) + 1
    return (inner + 0.5) / fps


def align(times: np.ndarray, targets: np.ndarray, sigma_s: float = ALIGN_SIGMA_S) -> float:
    """Mean over ``times`` of exp(-d**2 / (2 sigma**2)), d the distance to the nearest target
    (seconds); NaN without times, 0 without targets."""
    times, targets = np.asarray(times, dtype=float), np.sort(np.asarray(targets, dtype=float))
    if times.size == 0:
        return math.nan
    if targets.size == 0:
        return 0.0
    right = np.clip(np.searchsorted(targets, times), 0, targets.size - 1)
    left = np.clip(right - 1, 0, targets.size - 1)
    nearest = np.minimum(np.abs(times - targets[left]), np.abs(times - targets[right]))
    return float(np.mean(np.exp(-(nearest**2) / (2 * sigma_s**2))))


def note_onsets(piano_roll: np.ndarray, fps: float) -> np.ndarray:
    """Times (seconds) of the frames where some pitch starts to sound."""
    roll = np.asarray(piano_roll) > 0
    starts = roll & ~np.concatenate([np.zeros((roll.shape[0], 1), bool), roll[:, :-1]], axis=1)
    return np.flatnonzero(starts.any(axis=0)) / fps


def alignment(
    poses: np.ndarray, fps: float, onsets_s: np.ndarray, beats_s: np.ndarray | None
) -> dict[str, float]:
    """The four beat-align scores of one motion (``ALIGN_FIELDS``; beats NaN without beats)."""
    accents = kinematic_accents(poses, fps)
    result = {
        "accents_to_onsets": align(accents, onsets_s),
        "onsets_to_accents": align(onsets_s, accents),
    }
    if beats_s is None:
        result |= {"accents_to_beats": math.nan, "beats_to_accents": math.nan}
    else:
        result |= {
            "accents_to_beats": align(accents, beats_s),
            "beats_to_accents": align(beats_s, accents),
        }
    return result


def diversity(poses: np.ndarray, fps: float) -> float:
    """Mean Euclidean distance between every two windows of the flattened pose (input units);
    NaN for a motion shorter than two windows."""
    window, hop = round(DIVERSITY_WINDOW_S * fps), max(1, round(DIVERSITY_HOP_S * fps))
    windows = sliding_windows(np.asarray(poses, dtype=float), window, hop)
    return float(pdist(windows).mean()) if len(windows) >= 2 else math.nan


def _mean_pitch(piano_roll: np.ndarray, half: str) -> np.ndarray:
    """Per frame, the mean pitch sounding in that half of the keyboard (NaN where none)."""
    roll = np.asarray(piano_roll, dtype=float) > 0
    pitches = np.arange(roll.shape[0])
    mask = pitches >= SPLIT_PITCH if half == "upper" else pitches < SPLIT_PITCH
    sounding = roll & mask[:, None]
    count = sounding.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (sounding * pitches[:, None]).sum(axis=0) / count, np.nan)


def wrist_keyboard(poses: np.ndarray, piano_roll: np.ndarray) -> dict[str, float]:
    """Per wrist, the correlation of its horizontal position with the mean pitch in its half of
    the keyboard, over the frames where that half sounds (NaN with fewer than 3 such frames, or
    where either does not vary)."""
    poses = np.asarray(poses, dtype=float)
    if piano_roll.shape[1] != len(poses):
        raise InputError(
            f"the piano roll has {piano_roll.shape[1]} frames and the poses {len(poses)}; "
            "expected one frame each"
        )
    result = {}
    for wrist, half in WRISTS.items():
        pitch = _mean_pitch(piano_roll, half)
        keep = ~np.isnan(pitch)
        x = poses[keep, JOINT_NAMES.index(wrist), 0]
        if keep.sum() < 3 or np.std(x) < 1e-12 or np.std(pitch[keep]) < 1e-12:
            result[wrist] = math.nan
        else:
            result[wrist] = float(np.corrcoef(x, pitch[keep])[0, 1])
    return result


def energy_per_joint(
    poses: np.ndarray, fps: float, smoothing_frames: int = SMOOTHING_FRAMES
) -> np.ndarray:
    """Each joint's mean squared speed (units**2/s**2), 8 values, after the centred moving
    average of ``smoothing_frames`` frames that the speed ratios use (7, as generation smooths;
    1 = none), so that a recording's frame-to-frame jitter does not count as energy."""
    smooth = _moving_average(np.asarray(poses, dtype=float), smoothing_frames)
    return (_derivative_magnitudes(smooth, 1, fps) ** 2).mean(axis=0)


def field_measures(
    recorded: np.ndarray,
    generated: np.ndarray,
    fps: float,
    piano_roll: np.ndarray,
    beats_s: np.ndarray | None = None,
    onsets_s: np.ndarray | None = None,
) -> dict[str, dict[str, float]]:
    """Every measure of this module for one take, as :func:`motion.evaluate`'s entries:
    ``energy_ratio`` (per joint and "all"), ``beat_align`` (ALIGN_FIELDS for the recorded and
    the generated motion), ``diversity`` (recorded, generated, ratio) and ``wrist_keyboard``
    (each wrist's correlation, recorded and generated, and their difference). The note onsets
    are ``onsets_s`` (seconds, from the notes) when given, else read off the roll (where a note
    struck again as the last one ends is not seen)."""
    onsets = note_onsets(piano_roll, fps) if onsets_s is None else np.asarray(onsets_s, float)
    recorded_energy, generated_energy = (energy_per_joint(p, fps) for p in (recorded, generated))
    energy = _per_joint(
        np.array([_ratio(g, r) for g, r in zip(generated_energy, recorded_energy, strict=True)]),
        _ratio(generated_energy.mean(), recorded_energy.mean()),
    )
    scores = {}
    for label, poses in (("recorded", recorded), ("generated", generated)):
        for key, value in alignment(poses, fps, onsets, beats_s).items():
            scores[f"{label}_{key}"] = value
    spread = {"recorded": diversity(recorded, fps), "generated": diversity(generated, fps)}
    spread["ratio"] = _ratio(spread["generated"], spread["recorded"])
    follows = {}
    recorded_wrists, generated_wrists = (
        wrist_keyboard(p, piano_roll) for p in (recorded, generated)
    )
    for wrist in WRISTS:
        follows[f"recorded_{wrist}"] = recorded_wrists[wrist]
        follows[f"generated_{wrist}"] = generated_wrists[wrist]
        follows[f"difference_{wrist}"] = generated_wrists[wrist] - recorded_wrists[wrist]
    return {
        "energy_ratio": energy,
        "beat_align": scores,
        "diversity": spread,
        "wrist_keyboard": follows,
    }
