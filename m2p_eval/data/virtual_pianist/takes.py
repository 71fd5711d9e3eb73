"""Takes: a piece performed once, with its tempo, rubato, dynamics, articulation and timing
(see the package docstring's "Takes")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from m2p_eval.data.virtual_pianist.config import STREAM_PERFORMANCE, SynthConfig
from m2p_eval.data.virtual_pianist.performers import PerformerStyle
from m2p_eval.data.virtual_pianist.pieces import PHRASE_BARS, TICKS_PER_QUARTER, Piece
from m2p_eval.music.midi import tick_seconds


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


def perform(
    piece: Piece, style: PerformerStyle, config: SynthConfig, performer: int, take: int
) -> Take:
    """Perform ``piece`` once (take number ``take``, from 1): tempo, rubato, dynamics, timing."""
    rng = np.random.default_rng([config.seed, STREAM_PERFORMANCE, performer, piece.index, take])
    # The draws in this order: nuances, onset jitter, note lengths, velocities.
    nuances = _draw_nuances(rng)
    tempo_us, seconds_per_tick, beat_times_s = _tempo_map(piece, nuances)
    on_ticks, off_ticks = _note_ticks(piece, nuances, seconds_per_tick, rng)
    beat_ticks = piece.beat_ticks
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
        velocities=_velocities(piece, nuances, rng),
        hands=piece.hands,
    )


def _draw_nuances(rng: np.random.Generator) -> dict:
    """A take's nuances: tempo factor, rubato, ritardando, dynamics, articulation, intensity."""
    return {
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


def _tempo_map(piece: Piece, nuances: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One tempo a beat (us a quarter), the seconds a tick of each beat, and the beat times (s,
    the final barline last): the nominal tempo with rubato and phrase-final ritardando."""
    bpb, beat_ticks = piece.beats_per_bar, piece.beat_ticks
    beats = np.arange(piece.n_beats)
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
    seconds_per_tick = tick_seconds(tempo_us, TICKS_PER_QUARTER)
    beat_times_s = np.concatenate([[0.0], np.cumsum(seconds_per_tick * beat_ticks)])
    return tempo_us, seconds_per_tick, beat_times_s


def _note_ticks(
    piece: Piece, nuances: dict, seconds_per_tick: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Performed note-on and note-off ticks: onset jitter, articulation, a little length noise."""
    beat_ticks, n_notes = piece.beat_ticks, len(piece.pitches)
    on_beat = np.minimum(piece.onset_ticks // beat_ticks, piece.n_beats - 1)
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
    return on_ticks, off_ticks


def _velocities(piece: Piece, nuances: dict, rng: np.random.Generator) -> np.ndarray:
    """Each note's velocity: the take's level, a hairpin a phrase, a downbeat accent, the melody
    above the accompaniment, and noise (sd 4)."""
    bpb, beat_ticks = piece.beats_per_bar, piece.beat_ticks
    in_phrase = (piece.onset_ticks / beat_ticks / (bpb * PHRASE_BARS)) % 1.0
    downbeat = piece.onset_ticks % (beat_ticks * bpb) == 0
    velocity = (
        nuances["velocity_level"]
        + nuances["crescendo"] * (np.sin(np.pi * in_phrase) - 0.5)
        + 6.0 * downbeat
        + np.where(piece.hands == 0, 4.0, -8.0)
        + rng.normal(0.0, 4.0, len(piece.pitches))
    )
    return np.clip(np.rint(velocity), 15, 120).astype(np.int64)


def _ticks_to_seconds(
    ticks: np.ndarray, beat_ticks: int, seconds_per_tick: np.ndarray, beat_times_s: np.ndarray
) -> np.ndarray:
    """Seconds at ``ticks`` under a tempo map with one tempo a beat (the last one runs on)."""
    segment = np.minimum(ticks // beat_ticks, len(seconds_per_tick) - 1)
    return beat_times_s[segment] + seconds_per_tick[segment] * (ticks - segment * beat_ticks)
