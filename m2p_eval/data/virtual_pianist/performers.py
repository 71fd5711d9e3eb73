"""The performers: A and B with fixed, documented styles, C, D, ... drawn from ranges spanning
them (see the package docstring's "Performers")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from m2p_eval.data.virtual_pianist.config import STREAM_PERFORMER, SynthConfig


@dataclass(frozen=True)
class PerformerStyle:
    """One virtual pianist's body and habits (lengths in px of the 720 x 480 frame, times in s).

    Body lengths (``torso_px`` .. ``forearm_px``) are multiplied by ``body_scale``; the seat is
    ``seat_*_px`` from the point under middle C at y 330. ``torso_tilt_deg`` leans the torso
    towards image right; ``hand_y_px`` moves the wrists off the keyboard line (y 390, + down).
    Motion amplitudes (``*_px`` after ``hand_y_px``) are at expressive intensity 1.
    """

    name: str
    body_scale: float
    seat_x_px: float
    seat_y_px: float
    torso_px: float
    head_px: float
    shoulder_half_width_px: float
    shoulder_drop_px: float
    upper_arm_px: float
    forearm_px: float
    torso_tilt_deg: float
    hand_y_px: float
    anticipation_s: float
    move_s: float
    nod_px: float
    last_beat_lift_px: float
    nod_lag_s: float
    phrase_lean_px: float
    sway_px: float
    sway_period_bars: float
    wrist_lift_px: float


PERFORMER_A = PerformerStyle(
    name="A",
    body_scale=1.0,
    seat_x_px=-8.0,
    seat_y_px=0.0,
    torso_px=160.0,
    head_px=62.0,
    shoulder_half_width_px=64.0,
    shoulder_drop_px=12.0,
    upper_arm_px=130.0,
    forearm_px=114.0,
    torso_tilt_deg=-2.0,
    hand_y_px=2.0,
    anticipation_s=0.12,
    move_s=0.15,
    nod_px=28.0,
    last_beat_lift_px=10.0,
    nod_lag_s=0.0,
    phrase_lean_px=12.0,
    sway_px=4.0,
    sway_period_bars=1.0,
    wrist_lift_px=6.0,
)
PERFORMER_B = PerformerStyle(
    name="B",
    body_scale=0.92,
    seat_x_px=14.0,
    seat_y_px=12.0,
    torso_px=160.0,
    head_px=50.0,
    shoulder_half_width_px=54.0,
    shoulder_drop_px=16.0,
    upper_arm_px=126.0,
    forearm_px=120.0,
    torso_tilt_deg=4.0,
    hand_y_px=-4.0,
    anticipation_s=0.25,
    move_s=0.15,
    nod_px=24.0,
    last_beat_lift_px=12.0,
    nod_lag_s=0.15,
    phrase_lean_px=16.0,
    sway_px=8.0,
    sway_period_bars=1.0,
    wrist_lift_px=9.0,
)
# Ranges (low, high) that performers C, D, ... are drawn from; they span A and B.
_STYLE_RANGES = {
    "body_scale": (0.88, 1.06),
    "seat_x_px": (-20.0, 20.0),
    "seat_y_px": (-5.0, 15.0),
    "torso_px": (155.0, 165.0),
    "head_px": (48.0, 66.0),
    "shoulder_half_width_px": (50.0, 66.0),
    "shoulder_drop_px": (10.0, 18.0),
    "upper_arm_px": (124.0, 134.0),
    "forearm_px": (112.0, 122.0),
    "torso_tilt_deg": (-5.0, 5.0),
    "hand_y_px": (-6.0, 4.0),
    "anticipation_s": (0.05, 0.3),
    "move_s": (0.12, 0.2),
    "nod_px": (10.0, 22.0),
    "last_beat_lift_px": (5.0, 11.0),
    "nod_lag_s": (0.0, 0.2),
    "phrase_lean_px": (10.0, 18.0),
    "sway_px": (3.0, 11.0),
    "wrist_lift_px": (5.0, 10.0),
}
_SWAY_PERIODS_BARS = (1.0, 2.0, 4.0)


def performer_name(index: int) -> str:
    """ "A", "B", ..., "Z", then "AA", "AB", ... for the performer numbered ``index`` (from 0)."""
    name = ""
    index += 1
    while index:
        index, rest = divmod(index - 1, 26)
        name = chr(ord("A") + rest) + name
    return name


def performer_styles(config: SynthConfig) -> list[PerformerStyle]:
    """The styles of every performer: A and B fixed, the others drawn from seeded ranges."""
    styles = [PERFORMER_A, PERFORMER_B][: config.performers]
    for index in range(2, config.performers):
        rng = np.random.default_rng([config.seed, STREAM_PERFORMER, index])
        values = {
            name: round(float(rng.uniform(lo, hi)), 3) for name, (lo, hi) in _STYLE_RANGES.items()
        }
        period = float(rng.choice(_SWAY_PERIODS_BARS))
        styles.append(PerformerStyle(name=performer_name(index), sway_period_bars=period, **values))
    return styles
