"""Binary piano rolls: 128 MIDI pitches x frames, the network's input.

Frame k covers [k / fps, (k + 1) / fps) seconds. Quantisation is the authors' own float
arithmetic, ``int(onset / hop)`` and ``int(offset / hop)`` with ``hop = 1 / fps``: dividing by the
hop and multiplying by fps can round differently, and the reference rolls were built by division.
A note sounds in frames ``int(onset / hop)`` up to, not including, ``int(offset / hop)``.
"""

from __future__ import annotations

import numpy as np

N_PITCHES = 128


def frame_index(time_s: float | np.ndarray, fps: float) -> int | np.ndarray:
    """The frame holding ``time_s`` (s): ``int(time_s / (1 / fps))``, the authors' quantisation;
    int64 element-wise for an array (truncated toward zero, as ``int`` does)."""
    hop = 1 / fps
    if np.ndim(time_s):
        return (np.asarray(time_s, dtype=np.float64) / hop).astype(np.int64)
    return int(time_s / hop)


def piano_roll(notes: np.ndarray, fps: float = 30.0, n_frames: int | None = None) -> np.ndarray:
    """float32 (128, n_frames): 1 where a pitch sounds, from notes (onset_s, offset_s, pitch, ...).

    ``n_frames`` defaults to ``int(max offset / hop)``; a given ``n_frames`` cuts the roll or pads
    it with silent frames.
    """
    notes = np.asarray(notes, dtype=np.float64)
    if notes.ndim != 2 or notes.shape[1] < 3:
        raise ValueError(f"notes must be (n, >=3): onset_s, offset_s, pitch; got {notes.shape}")
    starts = frame_index(notes[:, 0], fps)
    ends = frame_index(notes[:, 1], fps)
    pitches = notes[:, 2].astype(np.int64)
    if n_frames is None:
        n_frames = frame_index(notes[:, 1].max(), fps) if len(notes) else 0
    starts = np.clip(starts, 0, n_frames)
    ends = np.clip(ends, 0, n_frames)
    keep = ends > starts
    starts, ends, pitches = starts[keep], ends[keep], pitches[keep]

    # +1 at each start, -1 at each end, then a running sum along time: overlapping notes on one
    # pitch add up, so the roll is the running sum's sign.
    changes = np.zeros((N_PITCHES, n_frames + 1), dtype=np.int32)
    np.add.at(changes, (pitches, starts), 1)
    np.add.at(changes, (pitches, ends), -1)
    return (np.cumsum(changes[:, :n_frames], axis=1) > 0).astype(np.float32)
