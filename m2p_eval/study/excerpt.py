"""Where each piece's clip starts: one excerpt a piece, drawn from the study seed.

The paper showed listeners "a randomly chosen 15 s" of each performance. The start is drawn
uniformly among the frame-aligned starts whose excerpt has music throughout: no stretch longer
than ``max_silence_s`` (2 s) without a sounding note (note on to note off; the pedal's ring is not
counted). Starts fall on frame boundaries (``start_frame / fps``), so video frames and audio
samples line up exactly. The draw depends only on the study seed and the piece's id, so adding a
piece to a study does not move the others' excerpts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.study.seeding import excerpt_rng


@dataclass(frozen=True)
class Excerpt:
    """A piece's excerpt: first frame, frame count, and the same in seconds."""

    piece: str
    start_frame: int
    n_frames: int
    fps: float

    @property
    def start_s(self) -> float:
        return self.start_frame / self.fps

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps


def sounding_intervals(notes: np.ndarray) -> np.ndarray:
    """The union of the notes' [onset, offset] intervals, (k, 2) seconds, sorted."""
    if len(notes) == 0:
        return np.zeros((0, 2))
    order = np.argsort(notes[:, 0], kind="stable")
    merged: list[list[float]] = []
    for onset, offset in notes[order, :2]:
        if merged and onset <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], offset)
        else:
            merged.append([float(onset), float(offset)])
    return np.array(merged)


def longest_silences(notes: np.ndarray, starts_s: np.ndarray, duration_s: float) -> np.ndarray:
    """For each excerpt start, the longest stretch (s) inside it where no note sounds."""
    intervals = sounding_intervals(notes)
    starts_s = np.asarray(starts_s, dtype=np.float64)
    ends_s = starts_s + duration_s
    # silent gaps: before the first note, between merged intervals, after the last
    gap_starts = np.r_[-np.inf, intervals[:, 1]]
    gap_ends = np.r_[intervals[:, 0], np.inf]
    lo = np.maximum(gap_starts[None, :], starts_s[:, None])
    hi = np.minimum(gap_ends[None, :], ends_s[:, None])
    return np.clip(hi - lo, 0.0, None).max(axis=1)


def choose_excerpt(
    notes: np.ndarray,
    piece: str,
    seed: int,
    n_frames: int,
    fps: float,
    available_frames: int,
    max_silence_s: float = 2.0,
    source: str = "",
    avoid: tuple[int, int] | None = None,
    purpose: str = "",
) -> Excerpt:
    """Draw the excerpt of ``n_frames`` frames for a piece, within its first ``available_frames``.

    ``available_frames`` is what both the recording and the MIDI cover. Raises InputError when
    the piece is shorter than the clip or has no excerpt without a long silence. ``avoid`` (first
    frame, frames) keeps the excerpt clear of another one (a practice or check clip never shows
    a stimulus's stretch); ``purpose`` draws independently of the stimulus's excerpt.
    """
    duration_s = n_frames / fps
    last_start = available_frames - n_frames
    where = f"{source}: " if source else ""
    if last_start < 0:
        raise InputError(
            f"{where}piece {piece} lasts {available_frames / fps:.1f} s, shorter than the "
            f"{duration_s:g} s clip; expected a longer performance or a shorter clip_s."
        )
    starts = np.arange(last_start + 1)
    silences = longest_silences(notes, starts / fps, duration_s)
    good = starts[silences <= max_silence_s + 1e-9]
    if avoid is not None:
        begin, length = avoid
        good = good[(good + n_frames <= begin) | (good >= begin + length)]
        if len(good) == 0:
            raise InputError(
                f"{where}piece {piece} has no {duration_s:g} s stretch apart from its stimulus "
                "for a practice or check clip."
            )
    if len(good) == 0:
        raise InputError(
            f"{where}piece {piece} has no {duration_s:g} s excerpt without a silence longer than "
            f"{max_silence_s:g} s (every excerpt has a silence of at least {silences.min():.1f} s)."
        )
    start = int(good[excerpt_rng(seed, piece, purpose).integers(len(good))])
    return Excerpt(piece, start, n_frames, fps)
