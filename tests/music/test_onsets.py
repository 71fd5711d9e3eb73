"""Lining a recording up with its MIDI: synthesised notes placed at known offsets in a noisy
recording (also one that starts after the music does) are found within 10 ms; noise, or
another piece, gives no clear offset."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.music.onsets import RATE, find_offset, onset_strength
from m2p_eval.music.synthesis import render_excerpt


def _notes(seed: int, seconds: float = 8.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    onsets = np.cumsum(rng.uniform(0.1, 0.5, 60))
    onsets = onsets[onsets < seconds - 0.5]
    pitches = rng.integers(45, 85, len(onsets))
    return np.column_stack([onsets, onsets + 0.25, pitches, np.full(len(onsets), 80)])


def _sound(notes: np.ndarray, seconds: float = 8.0) -> np.ndarray:
    return render_excerpt(notes, np.zeros((0, 3)), 0.0, seconds, sample_rate=RATE).mean(axis=1)


@pytest.mark.parametrize("offset_s", [2.3456, 0.0, -1.5])
def test_a_known_offset_is_found(offset_s):
    notes = _notes(1)
    music = _sound(notes)
    rng = np.random.default_rng(2)
    recording = rng.normal(0, 0.003, int(12 * RATE))  # a room's noise, 12 s
    start = int(round(offset_s * RATE))
    if start >= 0:
        recording[start : start + len(music)] += 0.7 * music
    else:  # the recording starts after the music did
        recording[: len(music) + start] += 0.7 * music[-start:]
    found = find_offset(onset_strength(_sound(notes)), onset_strength(recording), 10.0)
    assert abs(found.seconds - offset_s) < 0.01, found
    assert found.clear and found.confidence > 0.5


def test_noise_or_another_piece_gives_no_clear_offset():
    reference = onset_strength(_sound(_notes(1)))
    noise = np.random.default_rng(3).normal(0, 0.05, int(12 * RATE))
    assert not find_offset(reference, onset_strength(noise), 10.0).clear
    other = _sound(_notes(7), 12.0)
    assert not find_offset(reference, onset_strength(other), 10.0).clear
