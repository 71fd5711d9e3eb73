"""A seeded, synthetic "virtual pianist": MIDI, beats and upper-body poses shaped like MIDI2Pose's data.

No public data set pairs MIDI with a pianist's body poses, so this module writes one whose motion
carries, on purpose, each effect the MIDI2Pose paper measures: the metre moves the head and torso
in a way the piano roll cannot show (so beat features help a model), and two performers move
differently enough that a model of one fits the other worse. Nothing here is a human performance;
every file written says so.

Conventions: times in seconds, frame ``k`` at ``k / fps``; pixels of a 720 x 480 reference frame
(x right, y down; other frame sizes are the same picture scaled uniformly and centred); pitches
are MIDI numbers; a "beat" is the metre's beat (a dotted quarter in 6/8).

Pieces (shared by every performer, as in ASAP: one piece, several pianists)
    A metre of 2/4, 3/4, 4/4 or 6/8 (assigned round-robin in a seeded order, so every metre
    occurs), a nominal tempo of 60-140 beats a minute, a key (any tonic, major or natural minor),
    ``bars`` bars in 4-bar phrases. Right hand: a melody, a random walk in the scale within
    60-84, each beat's rhythm drawn from a small set of patterns (on any beat alike). Left hand:
    on every beat the same figure, a bass note (36-47) and a broken or block triad (48-59). The
    harmony changes on every beat (a new degree each beat, never the previous one), so neither
    the onsets nor the pitch classes of the roll tell a downbeat from another beat; the only
    metric cues are velocity (not in the roll) and the phrase-final ritardando (a deviation,
    noted: it marks phrase ends, every 4 bars, by timing alone).
Takes ("different nuances")
    Per take: a tempo factor (0.9-1.1), rubato (three slow sinusoids of the beat duration, 1-4 %
    each, plus a ritardando of 10-30 % growing through the last bar of each phrase), a velocity
    level (55-80) with a hairpin over each phrase (6-14) and a small downbeat accent (+6), an
    articulation factor (0.55-0.98 of the written duration), onset jitter (sd 10 ms, at most
    25 ms) and an expressive intensity (0.75-1.25) that scales the expressive motion below.
    The MIDI's tempo map has one tempo a beat, so the file's own beats (time signature + tempo
    map) are the performed beats; the beat file lists the same times (rounded to the us).
Motion (a virtual camera above and behind the pianist)
    The keyboard runs across the lower frame, pitch ``p`` at ``x = 360 + 7 (p - 60)`` px, keys at
    y ~ 390 px. Each wrist moves once a beat, on a minimum-jerk path of ``move_s``, to the mean
    key x of the notes its hand plays in that beat (right hand: the melody; left: the figure),
    arriving ``anticipation_s`` before the beat's first onset, so the model must look ahead. A
    move never starts before the previous beat's first onset; with no time left it arrives
    halfway between the two onsets. (A deviation from "once a note": with notes 0.1-0.2 s apart
    a wrist could not both be over each key when it strikes it and arrive 0.25 s before the
    next; a hand spans a beat's notes instead.) A wrist lifts
    before louder notes (up to ``wrist_lift_px``, peaking 0.12 s ahead) and a little while it
    travels (6 % of the distance). Elbows come from two-link inverse kinematics (upper arm,
    forearm), bent outwards; shoulders ride on the torso.
    The torso is a rod from the seat to the neck with a posture tilt; it sways sideways
    (``sway_px`` at the neck, period ``sway_period_bars``, phase-locked to the bars). The metre:
    a nod (head y down by ``nod_px``, neck by half of it, so the head also comes forward)
    peaking ``nod_lag_s`` after each downbeat, and a lift (``last_beat_lift_px`` up) on each
    bar's last beat, Gaussian in time with sd 0.3 beat - the largest head motion. Phrases: a
    lean of ``phrase_lean_px`` at each 4-bar boundary (rising over 0.5 beat, recovering over 2
    beats). Noise: a slow drift of the torso (three sinusoids, 0.02-0.12 Hz, ~2 px rms) and of
    each wrist (~1 px), and 1 px (sd) measurement jitter on every coordinate.
Performers
    A and B have fixed, documented styles (:data:`PERFORMER_A`, :data:`PERFORMER_B`): A is
    larger, broad-shouldered and long-necked, nods on the downbeat, anticipates by 0.12 s and
    sways little; B is smaller with narrower shoulders and a shorter neck, leans 0.15 s after
    the downbeat, anticipates by 0.25 s and sways 2.5 times as much. Per-take normalisation
    (mean x, mean y, one pooled std) removes position and overall size; the proportions,
    posture, timing and amplitudes that differ survive it. Performers C, D, ... are drawn from
    ranges spanning A and B.

Every random draw comes from ``np.random.default_rng([seed, stream, performer, piece, take])``,
so a configuration always writes the same bytes.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import mido
import numpy as np
from tqdm import tqdm

from m2p_eval import __version__
from m2p_eval.files import write_atomically
from m2p_eval.pose.joints import JOINT_NAMES, N_JOINTS
from m2p_eval.pose.pose_file import write_pose_csv
from m2p_eval.provenance import header_text, made_by

GENERATOR = "m2p-eval virtual pianist"
TAKES_COLUMNS = ("take_id", "performer", "piece", "midi", "pose", "beats", "fps", "source")
REFERENCE_WIDTH_PX, REFERENCE_HEIGHT_PX = 720, 480
TICKS_PER_QUARTER = 480
METRES: tuple[tuple[int, int], ...] = ((2, 4), (3, 4), (4, 4), (6, 8))
PHRASE_BARS = 4
MIDDLE_C_X_PX = 360.0  # the keyboard's middle C sits under the frame's centre
KEY_WIDTH_PX = 7.0  # x per semitone: 88 keys span 609 px
KEYBOARD_Y_PX = 390.0
RIGHT_HAND_CHANNEL, LEFT_HAND_CHANNEL = 0, 1
TAIL_S = 1.0  # the pose file runs this long after the last note-off

HEAD, NECK, R_SHOULDER, R_ELBOW, R_WRIST, L_SHOULDER, L_ELBOW, L_WRIST = range(N_JOINTS)

# Random streams: the first number after the seed in every generator's seed sequence.
_STREAM_METRES, _STREAM_PIECE, _STREAM_TAKES, _STREAM_PERFORMANCE, _STREAM_MOTION = range(5)
_STREAM_PERFORMER = 5

_MAJOR = (0, 2, 4, 5, 7, 9, 11)
_MINOR = (0, 2, 3, 5, 7, 8, 10)
_MAJOR_KEYS = {-6: "Gb", -5: "Db", -4: "Ab", -3: "Eb", -2: "Bb", -1: "F", 0: "C"}
_MAJOR_KEYS.update({1: "G", 2: "D", 3: "A", 4: "E", 5: "B", 6: "F#"})
_MINOR_KEYS = {-6: "Ebm", -5: "Bbm", -4: "Fm", -3: "Cm", -2: "Gm", -1: "Dm", 0: "Am"}
_MINOR_KEYS.update({1: "Em", 2: "Bm", 3: "F#m", 4: "C#m", 5: "G#m", 6: "D#m"})

# Melody rhythms, onsets in ticks within one beat, drawn alike on every beat; () holds the
# previous note through the beat.
_SIMPLE_RHYTHMS = ((0,), (0, 240), (0, 120, 240, 360), (0, 240, 360), (0, 360), ())
_SIMPLE_WEIGHTS = (0.25, 0.3, 0.1, 0.15, 0.1, 0.1)
_COMPOUND_RHYTHMS = ((0,), (0, 240, 480), (0, 480), (0, 240), ())
_COMPOUND_WEIGHTS = (0.3, 0.3, 0.15, 0.15, 0.1)
_MELODY_STEPS = (-2, -1, 0, 1, 2)  # scale steps
_MELODY_STEP_WEIGHTS = (0.15, 0.3, 0.1, 0.3, 0.15)
_HARMONY_DEGREES = (0, 1, 3, 4, 5)  # I ii IV V vi
_HARMONY_WEIGHTS = (0.3, 0.15, 0.2, 0.25, 0.1)
# Left-hand figures: (tick in the beat, triad tone or -1 for the bass, duration in ticks).
_FIGURES = {
    ("broken", False): ((0, -1, 480), (120, 1, 120), (240, 2, 120), (360, 1, 120)),
    ("block", False): ((0, -1, 480), (240, 0, 240), (240, 1, 240), (240, 2, 240)),
    ("broken", True): ((0, -1, 720), (240, 1, 240), (480, 2, 240)),
    ("block", True): ((0, -1, 720), *((at, tone, 240) for at in (240, 480) for tone in range(3))),
}


@dataclass(frozen=True)
class SynthConfig:
    """How big a virtual-pianist data set to write, and the seed that fixes every draw.

    ``bars`` is the inclusive range of bars a piece; ``takes_min``-``takes_max`` (inclusive)
    takes per performer and piece; ``fps`` frames a second; ``width`` x ``height`` the camera
    frame in pixels.
    """

    performers: int = 2
    pieces: int = 8
    takes_min: int = 3
    takes_max: int = 5
    bars: tuple[int, int] = (16, 24)
    seed: int = 0
    fps: float = 30.0
    width: int = 720
    height: int = 480

    def __post_init__(self) -> None:
        object.__setattr__(self, "bars", tuple(int(b) for b in self.bars))
        problems = []
        if not 1 <= self.performers <= 702:
            problems.append(f"performers is {self.performers}; expected 1 to 702")
        if not 1 <= self.pieces <= 999:
            problems.append(f"pieces is {self.pieces}; expected 1 to 999")
        if not 1 <= self.takes_min <= self.takes_max:
            problems.append(
                f"takes_min, takes_max are {self.takes_min}, {self.takes_max}; "
                "expected 1 <= takes_min <= takes_max"
            )
        if len(self.bars) != 2 or not 1 <= self.bars[0] <= self.bars[1]:
            problems.append(f"bars is {self.bars}; expected (lowest, highest) with 1 <= lowest")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            problems.append(f"seed is {self.seed!r}; expected a non-negative integer")
        if not (math.isfinite(self.fps) and self.fps > 0):
            problems.append(f"fps is {self.fps}; expected a positive number of frames a second")
        if not (self.width >= 16 and self.height >= 16):
            problems.append(f"the frame is {self.width} x {self.height}; expected at least 16 px")
        if problems:
            raise ValueError("Invalid SynthConfig: " + "; ".join(problems) + ".")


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


@dataclass(frozen=True, eq=False)
class Piece:
    """A piece's score: metre, nominal tempo, key and notes in score ticks (480 a quarter).

    Note arrays (one entry a note, sorted by onset): ``onset_ticks``, ``duration_ticks``,
    ``pitches`` and ``hands`` (0 right, 1 left).
    """

    piece_id: str
    index: int
    numerator: int
    denominator: int
    tempo_bpm: float
    bars: int
    tonic: int
    minor: bool
    accompaniment: str
    onset_ticks: np.ndarray
    duration_ticks: np.ndarray
    pitches: np.ndarray
    hands: np.ndarray

    @property
    def compound(self) -> bool:
        """True for 6/8: two dotted-quarter beats a bar."""
        return self.numerator % 3 == 0 and self.denominator == 8

    @property
    def beats_per_bar(self) -> int:
        return self.numerator // 3 if self.compound else self.numerator

    @property
    def beat_ticks(self) -> int:
        """Ticks a beat: a quarter (480), or a dotted quarter (720) in 6/8."""
        return 720 if self.compound else TICKS_PER_QUARTER * 4 // self.denominator

    @property
    def n_beats(self) -> int:
        return self.bars * self.beats_per_bar

    @property
    def key_fifths(self) -> int:
        """Sharps (positive) or flats (negative) of the key signature, as ASAP writes keys."""
        major_tonic = (self.tonic + 3) % 12 if self.minor else self.tonic
        fifths = major_tonic * 7 % 12
        return fifths - 12 if fifths > 6 else fifths

    @property
    def key_name(self) -> str:
        """The key spelled as its signature does, e.g. "Eb major", "D# minor"."""
        if self.minor:
            return f"{_MINOR_KEYS[self.key_fifths][:-1]} minor"
        return f"{_MAJOR_KEYS[self.key_fifths]} major"

    def summary(self) -> dict:
        """The piece's metre, tempo, key and size, for dataset.json."""
        return {
            "metre": f"{self.numerator}/{self.denominator}",
            "beats_per_bar": self.beats_per_bar,
            "tempo_bpm": round(self.tempo_bpm, 3),
            "bars": self.bars,
            "phrase_bars": PHRASE_BARS,
            "key": self.key_name,
            "key_fifths": self.key_fifths,
            "accompaniment": self.accompaniment,
            "notes": len(self.pitches),
        }


@dataclass(frozen=True, eq=False)
class Take:
    """One performed take: its nuances, its notes in ticks and seconds, and its beat times.

    ``tempo_us`` holds the tempo (us a quarter) of each beat; ``beat_times_s`` the performed
    time of each beat and, last, of the final barline (n_beats + 1 values).
    """

    take_id: str
    performer: PerformerStyle
    performer_index: int
    piece: Piece
    number: int
    nuances: dict
    tempo_us: np.ndarray
    beat_times_s: np.ndarray
    on_ticks: np.ndarray
    off_ticks: np.ndarray
    onset_s: np.ndarray
    offset_s: np.ndarray
    pitches: np.ndarray
    velocities: np.ndarray
    hands: np.ndarray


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
        rng = np.random.default_rng([config.seed, _STREAM_PERFORMER, index])
        values = {
            name: round(float(rng.uniform(lo, hi)), 3) for name, (lo, hi) in _STYLE_RANGES.items()
        }
        period = float(rng.choice(_SWAY_PERIODS_BARS))
        styles.append(PerformerStyle(name=performer_name(index), sway_period_bars=period, **values))
    return styles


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


# --- pieces ----------------------------------------------------------------------------------


def compose_piece(config: SynthConfig, index: int) -> Piece:
    """Compose piece number ``index`` (from 0): the same score for every performer."""
    order = np.random.default_rng([config.seed, _STREAM_METRES]).permutation(len(METRES))
    numerator, denominator = METRES[order[index % len(METRES)]]
    rng = np.random.default_rng([config.seed, _STREAM_PIECE, index])
    tempo_bpm = float(rng.uniform(60.0, 140.0))
    bars = int(rng.integers(config.bars[0], config.bars[1] + 1))
    tonic = int(rng.integers(12))
    minor = bool(rng.random() < 0.4)
    accompaniment = "broken" if rng.random() < 0.6 else "block"
    compound = numerator % 3 == 0 and denominator == 8
    beat_ticks = 720 if compound else TICKS_PER_QUARTER * 4 // denominator
    n_beats = bars * (numerator // 3 if compound else numerator)

    scale = _MINOR if minor else _MAJOR
    scale_pitches = np.array([p for p in range(60, 85) if (p - tonic) % 12 in scale])
    rhythms, weights = (
        (_COMPOUND_RHYTHMS, _COMPOUND_WEIGHTS) if compound else (_SIMPLE_RHYTHMS, _SIMPLE_WEIGHTS)
    )
    patterns = rng.choice(len(rhythms), size=n_beats, p=weights)
    while not rhythms[patterns[0]]:  # the piece opens with a melody note
        patterns[0] = rng.choice(len(rhythms), p=weights)
    melody_onsets = np.array(
        [beat * beat_ticks + at for beat in range(n_beats) for at in rhythms[patterns[beat]]]
    )
    steps = rng.choice(_MELODY_STEPS, size=len(melody_onsets), p=_MELODY_STEP_WEIGHTS)
    position = int(rng.integers(len(scale_pitches) // 3, 2 * len(scale_pitches) // 3))
    melody_pitches = np.empty(len(melody_onsets), dtype=np.int64)
    for i, step in enumerate(steps):
        if i:
            position += int(step)
            if not 0 <= position < len(scale_pitches):  # reflect at the register's edges
                position -= 2 * int(step)
        melody_pitches[i] = scale_pitches[position]
    melody_durations = np.diff(np.append(melody_onsets, n_beats * beat_ticks))

    degrees = np.empty(n_beats, dtype=np.int64)
    for beat in range(n_beats):
        allowed = [d for d in _HARMONY_DEGREES if beat == 0 or d != degrees[beat - 1]]
        p = np.array([_HARMONY_WEIGHTS[_HARMONY_DEGREES.index(d)] for d in allowed])
        degrees[beat] = allowed[rng.choice(len(allowed), p=p / p.sum())]
    figure = _FIGURES[(accompaniment, compound)]
    accompaniment_notes = []
    for beat, degree in enumerate(degrees):
        triad = [(tonic + scale[(degree + 2 * k) % 7]) % 12 for k in range(3)]
        for at, tone, duration in figure:
            pitch = 36 + triad[0] if tone < 0 else 48 + triad[tone]
            accompaniment_notes.append((beat * beat_ticks + at, duration, pitch, beat))
    left = np.array(accompaniment_notes, dtype=np.int64)

    onsets = np.concatenate([melody_onsets, left[:, 0]])
    order_notes = np.lexsort((np.r_[melody_pitches, left[:, 2]], onsets))
    return Piece(
        piece_id=_piece_id(index, config.pieces),
        index=index,
        numerator=numerator,
        denominator=denominator,
        tempo_bpm=tempo_bpm,
        bars=bars,
        tonic=tonic,
        minor=minor,
        accompaniment=accompaniment,
        onset_ticks=onsets[order_notes],
        duration_ticks=np.concatenate([melody_durations, left[:, 1]])[order_notes],
        pitches=np.concatenate([melody_pitches, left[:, 2]])[order_notes],
        hands=np.r_[np.zeros(len(melody_onsets), np.int64), np.ones(len(left), np.int64)][
            order_notes
        ],
    )


def _piece_id(index: int, n_pieces: int) -> str:
    return f"P{index + 1:0{max(2, len(str(n_pieces)))}d}"


# --- takes -----------------------------------------------------------------------------------


def perform(
    piece: Piece, style: PerformerStyle, config: SynthConfig, performer: int, take: int
) -> Take:
    """Perform ``piece`` once (take number ``take``, from 1): tempo, rubato, dynamics, timing."""
    rng = np.random.default_rng([config.seed, _STREAM_PERFORMANCE, performer, piece.index, take])
    nuances = {
        "tempo_factor": float(rng.uniform(0.9, 1.1)),
        "rubato_depth": [float(a) for a in rng.uniform(0.01, 0.04, 3)],
        "rubato_period_beats": [float(p) for p in rng.uniform(5.0, 23.0, 3)],
        "rubato_phase": [float(p) for p in rng.uniform(0.0, 2 * np.pi, 3)],
        "ritardando": float(rng.uniform(0.1, 0.3)),
        "velocity_level": float(rng.uniform(55.0, 80.0)),
        "crescendo": float(rng.uniform(6.0, 14.0)),
        "articulation": float(rng.uniform(0.55, 0.98)),
        "jitter_sd_s": 0.010,
        "intensity": float(rng.uniform(0.75, 1.25)),
    }
    bpb, beat_ticks, n_beats = piece.beats_per_bar, piece.beat_ticks, piece.n_beats

    beats = np.arange(n_beats)
    curve = 1.0 + sum(
        depth * np.sin(2 * np.pi * (beats + 0.5) / period + phase)
        for depth, period, phase in zip(
            nuances["rubato_depth"],
            nuances["rubato_period_beats"],
            nuances["rubato_phase"],
            strict=True,
        )
    )
    bar = beats // bpb
    phrase_end = (bar % PHRASE_BARS == PHRASE_BARS - 1) | (bar == piece.bars - 1)
    ritardando = 1.0 + np.where(
        phrase_end, nuances["ritardando"] * ((beats % bpb + 1) / bpb) ** 2, 0.0
    )
    beat_s = 60.0 / (piece.tempo_bpm * nuances["tempo_factor"]) * curve * ritardando
    tempo_us = np.rint(beat_s / (beat_ticks / TICKS_PER_QUARTER) * 1e6).astype(np.int64)
    # Seconds a tick per beat, as pretty_midi (and so read_midi) computes them.
    seconds_per_tick = 60.0 / ((6e7 / tempo_us) * TICKS_PER_QUARTER)
    beat_times_s = np.concatenate([[0.0], np.cumsum(seconds_per_tick * beat_ticks)])

    n_notes = len(piece.pitches)
    on_beat = np.minimum(piece.onset_ticks // beat_ticks, n_beats - 1)
    jitter_s = np.clip(rng.normal(0.0, nuances["jitter_sd_s"], n_notes), -0.025, 0.025)
    jitter_ticks = np.rint(jitter_s / seconds_per_tick[on_beat]).astype(np.int64)
    on_ticks = np.maximum(piece.onset_ticks + jitter_ticks, 0)
    length = np.rint(piece.duration_ticks * nuances["articulation"]).astype(np.int64)
    off_ticks = np.maximum(on_ticks + length + rng.integers(-6, 7, n_notes), on_ticks + 24)
    # A note ends before its key is struck again (the MIDI reader would end it there anyway).
    key = piece.hands * 128 + piece.pitches
    by_key = np.lexsort((on_ticks, key))
    same_key = key[by_key][1:] == key[by_key][:-1]
    off_sorted = off_ticks[by_key]
    off_sorted[:-1] = np.where(
        same_key, np.minimum(off_sorted[:-1], on_ticks[by_key][1:]), off_sorted[:-1]
    )
    off_ticks[by_key] = off_sorted

    in_phrase = (piece.onset_ticks / beat_ticks / (bpb * PHRASE_BARS)) % 1.0
    downbeat = piece.onset_ticks % (beat_ticks * bpb) == 0
    velocity = (
        nuances["velocity_level"]
        + nuances["crescendo"] * (np.sin(np.pi * in_phrase) - 0.5)
        + 6.0 * downbeat
        + np.where(piece.hands == 0, 4.0, -8.0)
        + rng.normal(0.0, 4.0, n_notes)
    )
    velocities = np.clip(np.rint(velocity), 15, 120).astype(np.int64)

    return Take(
        take_id=f"{style.name}_{piece.piece_id}_t{take}",
        performer=style,
        performer_index=performer,
        piece=piece,
        number=take,
        nuances=nuances,
        tempo_us=tempo_us,
        beat_times_s=beat_times_s,
        on_ticks=on_ticks,
        off_ticks=off_ticks,
        onset_s=_ticks_to_seconds(on_ticks, beat_ticks, seconds_per_tick, beat_times_s),
        offset_s=_ticks_to_seconds(off_ticks, beat_ticks, seconds_per_tick, beat_times_s),
        pitches=piece.pitches,
        velocities=velocities,
        hands=piece.hands,
    )


def _ticks_to_seconds(
    ticks: np.ndarray, beat_ticks: int, seconds_per_tick: np.ndarray, beat_times_s: np.ndarray
) -> np.ndarray:
    """Seconds at ``ticks`` under a tempo map with one tempo a beat (the last one runs on)."""
    segment = np.minimum(ticks // beat_ticks, len(seconds_per_tick) - 1)
    return beat_times_s[segment] + seconds_per_tick[segment] * (ticks - segment * beat_ticks)


# --- motion ----------------------------------------------------------------------------------


def take_motion(take: Take, config: SynthConfig) -> np.ndarray:
    """The take's upper-body motion: float64 (n_frames, 8, 2), pixels of the config's frame."""
    style, piece, nuances = take.performer, take.piece, take.nuances
    rng = np.random.default_rng(
        [config.seed, _STREAM_MOTION, take.performer_index, piece.index, take.number]
    )
    fps = config.fps
    n_frames = int(math.ceil((float(take.offset_s.max()) + TAIL_S) * fps)) + 1
    t = np.arange(n_frames) / fps
    intensity = nuances["intensity"]
    scale = style.body_scale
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

    xy = np.zeros((n_frames, N_JOINTS, 2))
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
    drift = _drift(rng, t, 2, 1.2)
    for joint in (head, neck, r_shoulder, l_shoulder):
        joint += drift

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


# --- files -----------------------------------------------------------------------------------


def synthesize_dataset(
    out_dir: str | os.PathLike[str], config: SynthConfig = SynthConfig(), progress: bool = True
) -> Path:
    """Write the data set; returns the path of takes.csv.

    Writes ``midi/``, ``beats/``, ``poses/``, ``dataset.json`` and ``README.md`` into
    ``out_dir`` (created if needed; files of the same names are replaced, others left alone),
    and ``takes.csv`` last, so a folder without it is unfinished.
    """
    out = Path(out_dir)
    for folder in ("midi", "beats", "poses"):
        (out / folder).mkdir(parents=True, exist_ok=True)
    label = _label(config)
    styles = performer_styles(config)
    pieces = [compose_piece(config, j) for j in range(config.pieces)]
    plan = []
    for p, style in enumerate(styles):
        for j, piece in enumerate(pieces):
            rng = np.random.default_rng([config.seed, _STREAM_TAKES, p, j])
            n_takes = int(rng.integers(config.takes_min, config.takes_max + 1))
            plan.extend((p, style, piece, number) for number in range(1, n_takes + 1))

    rows, take_summaries = [], []
    total_frames = 0
    for p, style, piece, number in tqdm(
        plan, desc="virtual pianist", unit="take", disable=not progress
    ):
        take = perform(piece, style, config, p, number)
        xy = take_motion(take, config)
        total_frames += len(xy)
        midi_rel = f"midi/{take.take_id}.mid"
        beats_rel = f"beats/{take.take_id}_annotations.txt"
        pose_rel = f"poses/{take.take_id}.csv"
        write_atomically(out / midi_rel, _midi_bytes(take, label))
        write_atomically(out / beats_rel, _beat_text(take, label).encode("utf-8"))
        write_pose_csv(out / pose_rel, xy, config.fps, provenance=_pose_provenance(take, config))
        rows.append(
            [take.take_id, style.name, piece.piece_id, midi_rel, pose_rel, beats_rel]
            + [repr(float(config.fps)), label]
        )
        take_summaries.append(
            {
                "take_id": take.take_id,
                "performer": style.name,
                "piece": piece.piece_id,
                "take": number,
                "frames": len(xy),
                "duration_s": round(len(xy) / config.fps, 3),
                "notes": len(take.pitches),
                **{key: _rounded(value) for key, value in take.nuances.items()},
            }
        )

    description = {
        "synthetic": True,
        "generator": GENERATOR,
        "version": __version__,
        "source": label,
        "config": asdict(config),
        "frame": {"width_px": config.width, "height_px": config.height, "fps": config.fps},
        "performers": {style.name: asdict(style) for style in styles},
        "pieces": {piece.piece_id: piece.summary() for piece in pieces},
        "takes": take_summaries,
        "total_frames": total_frames,
    }
    write_atomically(
        out / "dataset.json", (json.dumps(description, indent=2) + "\n").encode("utf-8")
    )
    write_atomically(out / "README.md", _readme(config, styles, pieces, rows, total_frames))
    table = io.StringIO()
    table.write(
        header_text(
            {
                "made_by": made_by("synth-data"),
                "synthetic": "yes (a generated virtual pianist, not human performances)",
                "seed": config.seed,
                "config": json.dumps(asdict(config)),
            }
        )
    )
    writer = csv.writer(table, lineterminator="\n")
    writer.writerow(TAKES_COLUMNS)
    writer.writerows(rows)
    takes_csv = out / "takes.csv"
    write_atomically(takes_csv, table.getvalue().encode("utf-8"))
    return takes_csv


def _label(config: SynthConfig) -> str:
    return f"synthetic: {GENERATOR} {__version__}, seed {config.seed}"


def _rounded(value: object) -> object:
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def _midi_bytes(take: Take, label: str) -> bytes:
    """A type-1 MIDI file: a conductor track (text, metre, key, one tempo a beat), then a track
    a hand (right on channel 0, left on channel 1)."""
    piece = take.piece
    conductor = [
        (0, 0, mido.MetaMessage("track_name", name="virtual pianist (synthetic)")),
        (
            0,
            0,
            mido.MetaMessage("text", text=f"{label}; take {take.take_id}; not a human performance"),
        ),
        (
            0,
            0,
            mido.MetaMessage(
                "time_signature", numerator=piece.numerator, denominator=piece.denominator
            ),
        ),
        (0, 0, mido.MetaMessage("key_signature", key=_key_signature(piece))),
    ]
    conductor += [
        (beat * piece.beat_ticks, 1, mido.MetaMessage("set_tempo", tempo=int(tempo)))
        for beat, tempo in enumerate(take.tempo_us)
    ]
    midi = mido.MidiFile(type=1, ticks_per_beat=TICKS_PER_QUARTER)
    midi.tracks.append(_track(conductor))
    for hand, channel, name in (
        (0, RIGHT_HAND_CHANNEL, "right hand (melody)"),
        (1, LEFT_HAND_CHANNEL, "left hand (accompaniment)"),
    ):
        mine = np.flatnonzero(take.hands == hand)
        events = [
            (0, 0, mido.MetaMessage("track_name", name=name)),
            (0, 0, mido.Message("program_change", program=0, channel=channel)),
        ]
        # note-offs before note-ons at one tick, so a re-struck key ends, then sounds again
        events += [
            (
                int(take.off_ticks[i]),
                1,
                mido.Message("note_off", note=int(take.pitches[i]), velocity=0, channel=channel),
            )
            for i in mine
        ]
        events += [
            (
                int(take.on_ticks[i]),
                2,
                mido.Message(
                    "note_on",
                    note=int(take.pitches[i]),
                    velocity=int(take.velocities[i]),
                    channel=channel,
                ),
            )
            for i in mine
        ]
        midi.tracks.append(_track(events))
    buffer = io.BytesIO()
    midi.save(file=buffer)
    return buffer.getvalue()


def _track(events: list[tuple[int, int, mido.Message]]) -> mido.MidiTrack:
    """A track from (absolute tick, order within a tick, message), with delta times."""
    track = mido.MidiTrack()
    tick = 0
    for at, _, message in sorted(events, key=lambda event: (event[0], event[1])):
        track.append(message.copy(time=at - tick))
        tick = at
    track.append(mido.MetaMessage("end_of_track", time=0))
    return track


def _key_signature(piece: Piece) -> str:
    return (_MINOR_KEYS if piece.minor else _MAJOR_KEYS)[piece.key_fifths]


def _beat_text(take: Take, label: str) -> str:
    """ASAP's beat file: ``time<TAB>time<TAB>db|b``, the metre and key after the first label."""
    piece = take.piece
    lines = [
        f"# {label}; take {take.take_id}; not a human performance",
        "# performed beat times (s), rubato included; db = downbeat, b = other beat",
    ]
    for beat, time_s in enumerate(take.beat_times_s[:-1]):
        text = f"{time_s:.6f}"
        labelled = "db" if beat % piece.beats_per_bar == 0 else "b"
        if beat == 0:
            labelled += f",{piece.numerator}/{piece.denominator},{piece.key_fifths}"
        lines.append(f"{text}\t{text}\t{labelled}")
    return "\n".join(lines) + "\n"


def _pose_provenance(take: Take, config: SynthConfig) -> dict[str, str]:
    return {
        "generator": GENERATOR,
        "version": __version__,
        "synthetic": "yes (a generated virtual pianist, not a human performance)",
        "seed": str(config.seed),
        "take": take.take_id,
        "performer": take.performer.name,
        "piece": take.piece.piece_id,
        "performer_parameters": json.dumps(asdict(take.performer)),
        "take_parameters": json.dumps({k: _rounded(v) for k, v in take.nuances.items()}),
        "config": json.dumps(asdict(config)),
        "joints": " ".join(JOINT_NAMES),
        "units": f"pixels of a {config.width}x{config.height} frame",
    }


def _readme(
    config: SynthConfig,
    styles: list[PerformerStyle],
    pieces: list[Piece],
    rows: list[list[str]],
    total_frames: int,
) -> bytes:
    style_fields = [f.name for f in fields(PerformerStyle) if f.name != "name"]
    performer_lines = ["| parameter | " + " | ".join(s.name for s in styles) + " |"]
    performer_lines.append("| --- |" + " ---: |" * len(styles))
    performer_lines += [
        f"| {name} | " + " | ".join(f"{getattr(s, name):g}" for s in styles) + " |"
        for name in style_fields
    ]
    piece_lines = ["| piece | metre | tempo (beats/min) | bars | key | left hand |"]
    piece_lines.append("| --- | --- | ---: | ---: | --- | --- |")
    piece_lines += [
        f"| {p.piece_id} | {p.numerator}/{p.denominator} | {p.tempo_bpm:.1f} | {p.bars} | "
        f"{p.key_name} | {p.accompaniment} |"
        for p in pieces
    ]
    text = f"""# Virtual pianist data set (SYNTHETIC)

Everything in this folder is **synthetic**: generated by {GENERATOR} {__version__}
(`m2p_eval.data.virtual_pianist`), seed {config.seed}. No human played these takes and no camera
filmed them. It stands in for a data set of pianists' MIDI and body poses, which does not exist
publicly, and is built so that the effects MIDI2Pose (Li and Maezawa, ISMIR 2018) measures are
present on purpose: the metre moves the head and torso in ways the piano roll cannot show, and
performers differ in body proportions, posture, timing and amplitude.

{len(rows)} takes ({config.performers} performers x {config.pieces} pieces x {config.takes_min}-{config.takes_max} takes), {total_frames} pose frames at {config.fps:g} fps, {config.width}x{config.height} px. Every performer plays the same pieces.

## Files

- `takes.csv`: `{", ".join(TAKES_COLUMNS)}` (paths relative to this folder).
- `midi/<take_id>.mid`: type 1; track 0 holds a `synthetic` text event, the time signature, the
  key and one tempo a beat (so the file's own beats are the performed beats); track 1 the right
  hand (melody, channel 0), track 2 the left hand (accompaniment, channel 1).
- `beats/<take_id>_annotations.txt`: ASAP format, `time<TAB>time<TAB>db|b`, the performed beats.
- `poses/<take_id>.csv`: head, neck, shoulders, elbows, wrists (OpenPose order) in pixels, frame k
  at k/{config.fps:g} s, from time 0 to 1 s after the last note-off; `#` lines give provenance.
- `dataset.json`: the configuration, every performer's and piece's parameters, every take's
  nuances, and `"synthetic": true`.

## How it was made

Pieces: a metre (2/4, 3/4, 4/4, 6/8), a tempo, a key, a melody (a random walk in the scale) and
an accompaniment (bass + broken or block triad, the same figure and a new harmony on every beat,
so the roll does not reveal the bar). Takes: tempo factor, rubato and phrase-final ritardando,
dynamics, articulation, 10 ms onset jitter, expressive intensity. Motion: each wrist moves once
a beat, on a minimum-jerk path, to the mean key of its hand's notes in the coming beat, arriving
early by a performer's anticipation time, and lifts before loud notes; elbows by inverse
kinematics; the head nods on downbeats and lifts on each bar's last beat, the torso leans at
each 4-bar phrase boundary and sways with the bars; a slow drift and 1 px jitter. See the
docstring of `m2p_eval.data.virtual_pianist` for every number.

## Performers

{chr(10).join(performer_lines)}

Body lengths (torso to forearm) in px, multiplied by body_scale; other `_px` in px of a 720x480\nframe (amplitudes at expressive intensity 1); times in s.

## Pieces

{chr(10).join(piece_lines)}

Configuration: `{json.dumps(asdict(config))}`
"""
    return text.encode("utf-8")


__all__ = [
    "PERFORMER_A",
    "PERFORMER_B",
    "TAKES_COLUMNS",
    "PerformerStyle",
    "Piece",
    "SynthConfig",
    "Take",
    "compose_piece",
    "key_x_px",
    "perform",
    "performer_name",
    "performer_styles",
    "synthesize_dataset",
    "take_motion",
]
