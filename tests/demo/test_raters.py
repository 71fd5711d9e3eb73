"""The simulated raters of the side-by-side designs judge what each design asks, from the clip
alone, and the analysis recovers what they were built to prefer: clips made here with known
motion (a square that moves more on one side; a square that jumps at the note onsets on one
side and at other moments on the other)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from m2p_eval.analysis.comparisons import mas_table, pair_table
from m2p_eval.demo.raters import (
    GAP,
    WIDTH,
    FitRater,
    PreferenceRater,
    alignment,
    alignment_of_halves,
    energy_of_halves,
    half_energies,
    onset_strength,
)
from m2p_eval.stimuli.encode import encode_mp4

FPS, SECONDS, RATE = 30.0, 4.0, 44100
HALF_W, H = 180, 120  # each half as the raters decode it (the clip: 2 x 180 + 2 wide)


def _clip(path, left_x, right_x, onsets_s=()) -> bytes:
    """A side-by-side clip: a square at ``left_x[k]`` / ``right_x[k]`` in frame k; clicks at
    ``onsets_s`` (seconds) in the audio, silence between."""
    n = len(left_x)
    frames = np.full((n, H, 2 * HALF_W + GAP, 3), 200, np.uint8)
    for k in range(n):
        for offset, x in ((0, left_x[k]), (HALF_W + GAP, right_x[k])):
            frames[k, 50:70, offset + int(x) : offset + int(x) + 20] = 20
    audio = np.zeros((round(n / FPS * RATE), 2), np.float32)
    t = np.arange(int(0.08 * RATE)) / RATE
    click = (0.6 * np.sin(2 * np.pi * 660 * t) * np.exp(-t * 40)).astype(np.float32)
    for onset in onsets_s:
        start = int(onset * RATE)
        audio[start : start + len(click)] += click[: len(audio) - start, None]
    encode_mp4(path, list(frames), FPS, audio, preset="ultrafast")
    return path.read_bytes()


def test_the_halves_are_measured_apart(tmp_path):
    n = int(FPS * SECONDS)
    still, moving = np.full(n, 40.0), 40 + 60 * (np.arange(n) % 2)  # 60 px every frame
    left, right = half_energies(_clip(tmp_path / "a.mp4", moving, still))
    assert len(left) == n - 1 and left.mean() > 5 and right.mean() < 0.5


def test_preference_raters_prefer_the_livelier_half_and_the_analysis_finds_it(tmp_path):
    n = int(FPS * SECONDS)
    slow = 40 + 20 * np.sin(np.arange(n) / 8)
    fast = 40 + 60 * np.sin(np.arange(n) / 2)
    clips = {
        "0a": _clip(tmp_path / "l.mp4", fast, slow),
        "0b": _clip(tmp_path / "r.mp4", slow, fast),
    }
    sides = {"0a": ("lively", "calm"), "0b": ("calm", "lively")}
    measured = energy_of_halves()
    rows = []
    for k in range(20):
        rater = PreferenceRater(k, measured, seed=3)
        for clip, video in clips.items():
            rows.append((f"r{k}", *sides[clip], rater(clip, video)))
    frame = pd.DataFrame(
        rows, columns=["participant_id", "left_condition", "right_condition", "rating"]
    )
    table = pair_table(frame, ["lively", "calm"], alpha=0.05).iloc[0]
    assert table["first_share"] > 0.9 and table["significant"]


def test_fit_raters_prefer_the_half_that_moves_with_the_onsets(tmp_path):
    n = int(FPS * SECONDS)
    onsets = np.array([0.4, 0.9, 1.5, 1.8, 2.6, 3.1, 3.5])
    others = np.array([0.2, 0.7, 1.2, 2.2, 2.9, 3.3, 3.7])  # as many jumps, at other moments

    def jumping(times):
        x = np.full(n, 40.0)
        for t in times:  # a jump a frame after the moment, then back
            k = int(round(t * FPS)) + 1
            x[k : k + 3] = 110
        return x

    matched_left = _clip(tmp_path / "ml.mp4", jumping(onsets), jumping(others), onsets)
    matched_right = _clip(tmp_path / "mr.mp4", jumping(others), jumping(onsets), onsets)
    left, right = half_energies(matched_left)
    heard = onset_strength(matched_left, len(left) + 1)
    assert len(heard) == len(left)
    assert alignment(left, heard) > 0.5 > alignment(right, heard) + 0.3
    measured = alignment_of_halves()
    rows = []
    for k in range(20):
        rater = FitRater(k, measured, seed=4)
        rows.append((f"r{k}", "system", rater("0c", matched_left), "left"))
        rows.append((f"r{k}", "system", rater("0d", matched_right), "right"))
    frame = pd.DataFrame(rows, columns=["participant_id", "condition", "rating", "matched_side"])
    table = mas_table(frame, ["system"], 0.05, "none", seed=0).iloc[0]
    assert table["mas"] > 1.0 and table["mas_low"] > 0.5 and table["significant"]


@pytest.mark.parametrize("half", [0, 1])
def test_the_decoded_halves_line_up_with_the_clip(tmp_path, half):
    """The raters' halves are the clip's: a square drawn only in one half shows only there."""
    n = 10
    x = 40 + 50 * (np.arange(n) % 2)
    still = np.full(n, 40.0)
    left, right = half_energies(
        _clip(tmp_path / "h.mp4", *((x, still) if half == 0 else (still, x)))
    )
    moving, quiet = (left, right) if half == 0 else (right, left)
    assert moving.mean() > 10 * max(quiet.mean(), 0.05)
    assert WIDTH == HALF_W
