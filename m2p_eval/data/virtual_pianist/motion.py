"""Motion: the take's upper body seen by a virtual camera above and behind the pianist (see the
package docstring's "Motion"), in pixels of the configured frame."""

from __future__ import annotations

import math

import numpy as np

from m2p_eval.data.virtual_pianist.config import STREAM_MOTION, SynthConfig
from m2p_eval.data.virtual_pianist.performers import PerformerStyle
from m2p_eval.data.virtual_pianist.pieces import PHRASE_BARS
from m2p_eval.data.virtual_pianist.takes import Take
from m2p_eval.pose.joints import N_JOINTS

REFERENCE_WIDTH_PX, REFERENCE_HEIGHT_PX = 720, 480
MIDDLE_C_X_PX = 360.0  # the keyboard's middle C sits under the frame's centre
KEY_WIDTH_PX = 7.0  # x per semitone: 88 keys span 609 px
KEYBOARD_Y_PX = 390.0
TAIL_S = 1.0  # the pose file runs this long after the last note-off

HEAD, NECK, R_SHOULDER, R_ELBOW, R_WRIST, L_SHOULDER, L_ELBOW, L_WRIST = range(N_JOINTS)


def key_x_px(pitch: np.ndarray | float, width: int = 720, height: int = 480) -> np.ndarray:
    """x (px) of a key in a ``width`` x ``height`` frame: linear in pitch, low keys at the left."""
    x_ref = MIDDLE_C_X_PX + KEY_WIDTH_PX * (np.asarray(pitch, dtype=np.float64) - 60.0)
    scale, x0, _ = _frame_map(width, height)
    return x0 + scale * x_ref


def _frame_map(width: int, height: int) -> tuple[float, float, float]:
    """Uniform scale and offsets mapping the 720 x 480 reference frame into ``width`` x ``height``."""
    scale = min(width / REFERENCE_WIDTH_PX, height / REFERENCE_HEIGHT_PX)
    x0 = (width - scale * REFERENCE_WIDTH_PX) / 2
    y0 = (height - scale * REFERENCE_HEIGHT_PX) / 2
    return scale, x0, y0


def take_motion(take: Take, config: SynthConfig) -> np.ndarray:
    """The take's upper-body motion: float64 (n_frames, 8, 2), pixels of the config's frame."""
    style, piece, intensity = take.performer, take.piece, take.nuances["intensity"]
    rng = np.random.default_rng(
        [config.seed, STREAM_MOTION, take.performer_index, piece.index, take.number]
    )
    fps = config.fps
    n_frames = int(math.ceil((float(take.offset_s.max()) + TAIL_S) * fps)) + 1
    t = np.arange(n_frames) / fps
    scale = style.body_scale

    nod, lean, sway_px = _metre_motion(take, t)
    head, neck, r_shoulder, l_shoulder = _torso(style, sway_px, nod, lean)
    # The draws in this order: the torso's drift, each wrist's drift, the measurement jitter.
    drift = _drift(rng, t, 2, 1.2)
    for joint in (head, neck, r_shoulder, l_shoulder):
        joint += drift

    xy = np.zeros((n_frames, N_JOINTS, 2))
    for hand, wrist_joint, shoulder, outward in (
        (0, R_WRIST, r_shoulder, 1.0),
        (1, L_WRIST, l_shoulder, -1.0),
    ):
        onset, x_target, velocity = _hand_events(take, hand)
        wrist = _wrist_path(t, onset, x_target, velocity, style, intensity)
        wrist += _drift(rng, t, 2, 0.8)
        xy[:, wrist_joint] = wrist
        elbow = _elbows(
            shoulder, wrist, style.upper_arm_px * scale, style.forearm_px * scale, outward
        )
        xy[:, wrist_joint - 1] = elbow
    xy[:, HEAD], xy[:, NECK] = head, neck
    xy[:, R_SHOULDER], xy[:, L_SHOULDER] = r_shoulder, l_shoulder
    xy += rng.normal(0.0, 1.0, xy.shape)

    frame_scale, x0, y0 = _frame_map(config.width, config.height)
    return xy * frame_scale + np.array([x0, y0])


def _metre_motion(take: Take, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nod (px down), the phrase lean (px down) and the sideways sway (px at the neck) at
    times ``t`` (s), at the take's expressive intensity."""
    style, piece, intensity = take.performer, take.piece, take.nuances["intensity"]
    bpb = piece.beats_per_bar
    # Metre: a nod at each downbeat, a lift on each bar's last beat (sd 0.3 beat), both lagged.
    beat_times = take.beat_times_s
    beat_s = np.diff(beat_times)
    beats = np.arange(piece.n_beats)
    amplitude = np.where(
        beats % bpb == 0,
        style.nod_px,
        np.where(beats % bpb == bpb - 1, -style.last_beat_lift_px, 0.0),
    )
    nod = intensity * _bump_sum(
        t, beat_times[:-1] + style.nod_lag_s, amplitude, 0.3 * beat_s, 0.3 * beat_s
    )
    # Phrases: a lean at each 4-bar boundary, the final barline included.
    boundary_beats = np.unique(np.r_[np.arange(0, piece.bars, PHRASE_BARS), piece.bars] * bpb)
    local_beat_s = beat_s[np.minimum(boundary_beats, piece.n_beats - 1)]
    lean = (intensity * style.phrase_lean_px) * _bump_sum(
        t,
        beat_times[boundary_beats] + style.nod_lag_s,
        np.ones(len(boundary_beats)),
        0.5 * local_beat_s,
        2.0 * local_beat_s,
    )
    # Sway, phase-locked to the bars (bar position extrapolated past the end at the last tempo).
    bar_position = np.interp(t, beat_times, np.arange(len(beat_times)) / bpb)
    after = t > beat_times[-1]
    bar_position[after] = piece.bars + (t[after] - beat_times[-1]) / (beat_s[-1] * bpb)
    # The sway's phase within the bar is the performer's habit, so the bar predicts it.
    sway_phase = 0.0 if take.performer_index % 2 == 0 else 0.5 * np.pi
    sway_px = (intensity * style.sway_px) * np.sin(
        2 * np.pi * bar_position / style.sway_period_bars + sway_phase
    )
    return nod, lean, sway_px


def _torso(
    style: PerformerStyle, sway_px: np.ndarray, nod: np.ndarray, lean: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Head, neck, right and left shoulder (each (n_frames, 2), px of the reference frame): a rod
    from the seat, tilted and swaying, brought towards the keyboard by the nod and lean."""
    scale = style.body_scale
    torso = style.torso_px * scale
    seat = np.array([MIDDLE_C_X_PX + style.seat_x_px, 330.0 + style.seat_y_px])
    angle = np.deg2rad(style.torso_tilt_deg) + sway_px / torso
    neck = np.stack([seat[0] + torso * np.sin(angle), seat[1] - torso * np.cos(angle)], axis=1)
    head_angle = 1.3 * angle
    head = neck + style.head_px * scale * np.stack([np.sin(head_angle), -np.cos(head_angle)], 1)
    cos_a, sin_a = np.cos(angle)[:, None], np.sin(angle)[:, None]
    half, drop = style.shoulder_half_width_px * scale, style.shoulder_drop_px * scale
    r_shoulder = neck + np.hstack([half * cos_a - drop * sin_a, half * sin_a + drop * cos_a])
    l_shoulder = neck + np.hstack([-half * cos_a - drop * sin_a, -half * sin_a + drop * cos_a])
    # The lean and nod bring the torso towards the keyboard: down in the image, the head most.
    head[:, 1] += nod + lean
    neck[:, 1] += 0.5 * nod + 0.7 * lean
    r_shoulder[:, 1] += 0.35 * nod + 0.6 * lean
    l_shoulder[:, 1] += 0.35 * nod + 0.6 * lean
    return head, neck, r_shoulder, l_shoulder


def _hand_events(take: Take, hand: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Onset (s), target key x (px) and loudest velocity of each beat one hand plays in.

    A wrist moves once a beat, to the mean key x of the notes its hand plays in that beat (a hand
    spans a figure), timed from the beat's first onset: alike on every beat of the bar.
    """
    mine = take.hands == hand
    onset, pitch, velocity = take.onset_s[mine], take.pitches[mine], take.velocities[mine]
    x = MIDDLE_C_X_PX + KEY_WIDTH_PX * (pitch - 60.0)
    beat = take.piece.onset_ticks[mine] // take.piece.beat_ticks
    groups, inverse = np.unique(beat, return_inverse=True)
    first = np.full(len(groups), np.inf)
    np.minimum.at(first, inverse, onset)
    mean_x = np.bincount(inverse, weights=x) / np.bincount(inverse)
    loudest = np.zeros(len(groups))
    np.maximum.at(loudest, inverse, velocity.astype(np.float64))
    order = np.argsort(first, kind="stable")
    return first[order], mean_x[order], loudest[order]


def _wrist_path(
    t: np.ndarray,
    onset_s: np.ndarray,
    x_px: np.ndarray,
    velocity: np.ndarray,
    style: PerformerStyle,
    intensity: float,
) -> np.ndarray:
    """(n_frames, 2) wrist: minimum-jerk moves to each event, ``anticipation_s`` before its onset.

    A move starts ``anticipation_s + move_s`` before its onset, but never before the previous
    event's onset (the hand strikes there first); where that leaves no time to arrive
    ``anticipation_s`` early, it arrives halfway between the previous onset and its own.
    """
    previous_onset = np.r_[-np.inf, onset_s[:-1]]
    start = np.maximum(previous_onset, onset_s - style.anticipation_s - style.move_s)
    arrive = np.maximum(onset_s - style.anticipation_s, start + 0.5 * (onset_s - start))
    move = np.searchsorted(start, t, side="right") - 1  # the latest move begun by t
    current = np.maximum(move, 0)
    progress = np.clip(
        (t - start[current]) / np.maximum(arrive[current] - start[current], 1e-9), 0.0, 1.0
    )
    progress[move < 0] = 1.0
    smooth = progress**3 * (10 - 15 * progress + 6 * progress**2)
    x_from = x_px[np.maximum(current - 1, 0)]
    step = np.where(move < 0, 0.0, x_px[current] - x_from)
    x = x_from + step * smooth
    travel_lift = 0.06 * np.abs(step) * np.sin(np.pi * progress)
    loudness = np.clip((velocity - 55.0) / 45.0, 0.0, 1.0)
    lift = (intensity * style.wrist_lift_px) * _bump_sum(
        t, onset_s - 0.12, loudness, np.full(len(onset_s), 0.05), np.full(len(onset_s), 0.05)
    )
    y = KEYBOARD_Y_PX + style.hand_y_px - travel_lift - lift
    return np.stack([x, y], axis=1)


def _elbows(
    shoulder: np.ndarray, wrist: np.ndarray, upper: float, fore: float, outward: float
) -> np.ndarray:
    """Elbows (n, 2) by two-link inverse kinematics, bent away from the body (``outward`` +-1 in x)."""
    v = wrist - shoulder
    distance = np.hypot(v[:, 0], v[:, 1])
    reach = np.clip(distance, abs(upper - fore) + 1e-6, upper + fore - 1e-6)
    u = v / np.maximum(distance, 1e-9)[:, None]
    cos_a = np.clip((upper**2 + reach**2 - fore**2) / (2 * upper * reach), -1.0, 1.0)
    along = upper * cos_a[:, None] * u
    across = upper * np.sqrt(1.0 - cos_a**2)[:, None] * np.stack([-u[:, 1], u[:, 0]], axis=1)
    first, second = shoulder + along + across, shoulder + along - across
    use_first = outward * (first[:, 0] - second[:, 0]) >= 0
    return np.where(use_first[:, None], first, second)


def _bump_sum(
    t: np.ndarray,
    centres_s: np.ndarray,
    amplitudes: np.ndarray,
    before_s: np.ndarray,
    after_s: np.ndarray,
) -> np.ndarray:
    """Sum over events of ``amplitude * exp(-(t - centre)^2 / 2 sd^2)``, sd ``before_s`` before the
    centre and ``after_s`` after it, evaluated within 4 sd (``t`` evenly spaced from 0)."""
    n_frames = len(t)
    if n_frames == 0 or len(centres_s) == 0:
        return np.zeros(n_frames)
    dt = t[1] - t[0] if n_frames > 1 else 1.0
    first = np.floor((centres_s - 4 * before_s) / dt).astype(np.int64)
    last = np.ceil((centres_s + 4 * after_s) / dt).astype(np.int64)
    lengths = np.maximum(last - first + 1, 0)
    event = np.repeat(np.arange(len(centres_s)), lengths)
    starts = np.cumsum(lengths) - lengths
    frames = first[event] + np.arange(lengths.sum()) - starts[event]
    keep = (frames >= 0) & (frames < n_frames)
    event, frames = event[keep], frames[keep]
    offset = t[frames] - centres_s[event]
    sd = np.where(offset < 0, before_s[event], after_s[event])
    values = amplitudes[event] * np.exp(-0.5 * (offset / sd) ** 2)
    return np.bincount(frames, weights=values, minlength=n_frames)


def _drift(rng: np.random.Generator, t: np.ndarray, dims: int, rms_px: float) -> np.ndarray:
    """(n_frames, dims) slow drift: three sinusoids of 0.02-0.12 Hz a dimension, ``rms_px`` rms."""
    freq = rng.uniform(0.02, 0.12, (3, dims))
    phase = rng.uniform(0.0, 2 * np.pi, (3, dims))
    amplitude = rng.uniform(0.5, 1.0, (3, dims))
    amplitude *= rms_px * np.sqrt(2.0) / np.sqrt((amplitude**2).sum(axis=0))
    return np.einsum("kd,nkd->nd", amplitude, np.sin(2 * np.pi * freq * t[:, None, None] + phase))
