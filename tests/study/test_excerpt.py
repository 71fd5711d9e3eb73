"""Excerpts: music throughout, frame-aligned, seeded per piece, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.study.excerpt import choose_excerpt, longest_silences, sounding_intervals
from tests.helpers import random_notes


def test_overlapping_notes_merge_into_sounding_intervals():
    notes = np.array([[0.0, 1.0, 60, 64], [0.5, 2.0, 62, 64], [3.0, 4.0, 64, 64]])
    assert sounding_intervals(notes).tolist() == [[0.0, 2.0], [3.0, 4.0]]


def test_longest_silence_counts_gaps_and_the_edges():
    notes = np.array([[1.0, 2.0, 60, 64], [5.0, 6.0, 60, 64]])
    silences = longest_silences(notes, np.array([0.0, 1.5, 4.5]), 2.0)
    # [0,2]: silent 0-1 -> 1 s; [1.5,3.5]: silent 2-3.5 -> 1.5 s; [4.5,6.5]: 0.5 and 0.5 -> 0.5 s
    assert silences.tolist() == pytest.approx([1.0, 1.5, 0.5])


def test_the_excerpt_avoids_a_long_silence_and_is_seeded_per_piece():
    # music 0-20 s, silence 20-26 s, music 26-60 s: no 15 s excerpt may cover 20-26
    notes = np.array(
        [[t, t + 0.5, 60, 64] for t in np.r_[np.arange(0, 20, 0.5), np.arange(26, 60, 0.5)]]
    )
    picks = {
        choose_excerpt(notes, f"P{i}", seed=1, n_frames=450, fps=30, available_frames=1800).start_s
        for i in range(40)
    }
    for start in picks:
        assert start + 15 <= 22 + 1e-9 or start >= 24 - 1e-9  # at most 2 s of the 20-26 s gap
    assert len(picks) > 10  # spread over the allowed starts
    first = choose_excerpt(notes, "P1", seed=1, n_frames=450, fps=30, available_frames=1800)
    again = choose_excerpt(notes, "P1", seed=1, n_frames=450, fps=30, available_frames=1800)
    other_seed = [
        choose_excerpt(notes, "P1", seed=s, n_frames=450, fps=30, available_frames=1800).start_frame
        for s in range(2, 8)
    ]
    assert first == again and any(f != first.start_frame for f in other_seed)
    assert first.start_s * 30 == first.start_frame and first.duration_s == 15.0


def test_a_piece_shorter_than_the_clip_and_one_with_silence_everywhere():
    notes = np.array([[0.0, 10.0, 60, 64]])
    with pytest.raises(InputError, match="piece P1 lasts 10.0 s, shorter than the 15 s clip"):
        choose_excerpt(notes, "P1", 0, 450, 30, available_frames=300, source="study.toml")
    sparse = np.array([[t, t + 0.1, 60, 64] for t in range(0, 60, 5)])
    with pytest.raises(InputError, match="no 15 s excerpt without a silence longer than 2 s"):
        choose_excerpt(sparse, "P2", 0, 450, 30, available_frames=1800)


def test_excerpts_start_where_the_previous_main_started_them():
    """Frozen values, drawn by the previous main's code (aa6e726, ``stimuli/excerpt.py`` with
    its own generator) on these notes: the stimulus's excerpt and two stretches apart from it."""
    notes = random_notes(20.0, seed=3)
    starts = [
        choose_excerpt(notes, "A_P01", 7, 90, 30.0, 600, purpose=purpose, avoid=avoid).start_frame
        for purpose, avoid in (("", None), ("check0", (100, 90)), ("practice1", (100, 90)))
    ]
    assert starts == [448, 369, 455]
