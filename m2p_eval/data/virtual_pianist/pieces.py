"""Pieces: metre, tempo, key, a melody over an accompaniment, in score ticks (see the package
docstring's "Pieces"); one score is shared by every performer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from m2p_eval.data.virtual_pianist.config import STREAM_METRES, STREAM_PIECE, SynthConfig

TICKS_PER_QUARTER = 480
METRES: tuple[tuple[int, int], ...] = ((2, 4), (3, 4), (4, 4), (6, 8))
PHRASE_BARS = 4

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
    def key_signature(self) -> str:
        """The key as MIDI's key-signature event names it, e.g. "Eb", "D#m"."""
        return (_MINOR_KEYS if self.minor else _MAJOR_KEYS)[self.key_fifths]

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


def compose_piece(config: SynthConfig, index: int) -> Piece:
    """Compose piece number ``index`` (from 0): the same score for every performer."""
    order = np.random.default_rng([config.seed, STREAM_METRES]).permutation(len(METRES))
    numerator, denominator = METRES[order[index % len(METRES)]]
    rng = np.random.default_rng([config.seed, STREAM_PIECE, index])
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
