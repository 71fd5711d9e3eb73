"""Piano rolls: the authors' reference rolls cell for cell; the quantisation rule on made notes."""

from __future__ import annotations

from pathlib import Path

import mido
import numpy as np
import pytest

from m2p_eval.music.midi import read_midi
from m2p_eval.music.piano_roll import frame_index, piano_roll


def reference(reference_dir: Path, name: str) -> dict[str, np.ndarray]:
    with np.load(reference_dir / f"outputs/{name}_reference.npz") as data:
        return {key: data[key] for key in data.files}


def roll_by_loop(
    notes: np.ndarray, fps: float, n_frames: int, hop_arithmetic: bool = True
) -> np.ndarray:
    """The authors' rule written out note by note (``onset * fps`` instead when asked)."""
    roll = np.zeros((128, n_frames), dtype=np.float32)
    hop = 1 / fps
    for onset, offset, pitch, *_ in notes:
        if hop_arithmetic:
            start, end = int(onset / hop), int(offset / hop)
        else:
            start, end = int(onset * fps), int(offset * fps)
        roll[int(pitch), start:end] = 1
    return roll


def test_mozart_roll_equals_the_authors_reference(reference_dir: Path) -> None:
    expected = reference(reference_dir, "Mozart_K545_Ch2")["pianoroll"]
    roll = piano_roll(read_midi(reference_dir / "midi/Mozart_K545_Ch2.mid").notes, 30, 1350)
    assert roll.dtype == np.float32 and roll.shape == (128, 1350)
    assert expected.sum() > 1000
    assert np.array_equal(roll, expected)


def test_schubert_roll_of_the_authors_notes_equals_their_roll(reference_dir: Path) -> None:
    data = reference(reference_dir, "Schubert_D960_Ch1")
    assert np.array_equal(piano_roll(data["notes"], 30, 1350), data["pianoroll"])
    # Our reader also takes the second instrument, which the authors' reader dropped.
    ours = piano_roll(read_midi(reference_dir / "midi/Schubert_D960_Ch1.mid").notes, 30, 1350)
    assert not np.array_equal(ours, data["pianoroll"])
    assert np.all(ours >= data["pianoroll"])  # every cell of theirs is on in ours


def test_division_by_the_hop_is_not_multiplication_by_fps(reference_dir: Path) -> None:
    """Why the roll divides by ``hop = 1/30``: ``x * 30`` and ``x / (1/30)`` round differently.

    In the references' 1350 frames the two happen to give the same cells, but further into the
    Mozart file a note ends at 54.2 s: ``54.2 * 30 = 1625.9999999999998`` while
    ``54.2 / (1/30) = 1626.0``, so multiplying would switch off frame 1625 of pitch 62.
    """
    notes = read_midi(reference_dir / "midi/Mozart_K545_Ch2.mid").notes
    expected = reference(reference_dir, "Mozart_K545_Ch2")["pianoroll"]
    assert np.array_equal(roll_by_loop(notes, 30, 1350, hop_arithmetic=False), expected)

    full = piano_roll(notes, 30)
    assert np.array_equal(full, roll_by_loop(notes, 30, full.shape[1]))
    multiplied = roll_by_loop(notes, 30, full.shape[1], hop_arithmetic=False)
    assert np.argwhere(full != multiplied).tolist() == [[62, 1625]]
    assert full[62, 1625] == 1


def test_times_summed_from_delta_seconds_would_flip_reference_cells(reference_dir: Path) -> None:
    """Why note times come from absolute ticks: mido's running sum of delta seconds drifts.

    Iterating a mido.MidiFile yields each message's delta time in seconds; summing those is
    another rounding of the same times, and it flips cells of the authors' roll.
    """
    path = reference_dir / "midi/Mozart_K545_Ch2.mid"
    now_s, sounding, notes = 0.0, {}, []
    for message in mido.MidiFile(path):
        now_s += message.time
        if message.type == "note_on" and message.velocity > 0:
            sounding[message.note] = now_s
        elif message.type in ("note_on", "note_off") and message.note in sounding:
            notes.append((sounding.pop(message.note), now_s, message.note))
    expected = reference(reference_dir, "Mozart_K545_Ch2")["pianoroll"]
    assert len(notes) == 583
    assert 0 < np.sum(piano_roll(np.array(notes), 30, 1350) != expected) < 20


def test_frames_cover_half_open_intervals() -> None:
    # At 10 fps frame k covers [k/10, (k+1)/10): a note from 0.5 s to 1.0 s fills frames 5..9.
    # Times are truncated after the float division: 1.2 / 0.1 = 11.999999999999998 -> 11.
    notes = np.array([[0.5, 1.0, 60, 80], [0.0, 0.35, 61, 10], [0.95, 1.2, 127, 1]])
    roll = piano_roll(notes, fps=10)
    assert roll.shape == (128, 11)
    assert np.flatnonzero(roll[60]).tolist() == [5, 6, 7, 8, 9]
    assert np.flatnonzero(roll[61]).tolist() == [0, 1, 2]
    assert np.flatnonzero(roll[127]).tolist() == [9, 10]
    assert roll.sum() == 10
    assert set(np.unique(roll)) == {0.0, 1.0}  # velocity is not kept


def test_n_frames_cuts_or_pads_the_roll() -> None:
    notes = np.array([[0.0, 1.0, 60, 80], [0.5, 2.0, 62, 80]])
    default = piano_roll(notes, fps=4)
    assert default.shape == (128, 8)
    cut = piano_roll(notes, fps=4, n_frames=3)
    assert np.array_equal(cut, default[:, :3])
    padded = piano_roll(notes, fps=4, n_frames=20)
    assert np.array_equal(padded[:, :8], default)
    assert not padded[:, 8:].any()
    assert piano_roll(np.zeros((0, 4)), n_frames=5).shape == (128, 5)


def test_overlapping_notes_on_one_pitch_give_their_union() -> None:
    notes = np.array([[0.0, 1.0, 60, 80], [0.5, 1.5, 60, 80], [0.5, 0.6, 60, 80]])
    roll = piano_roll(notes, fps=10)
    assert np.flatnonzero(roll[60]).tolist() == list(range(15))


@pytest.mark.parametrize("fps", [30.0, 25.0, 60.0])
def test_vectorised_roll_equals_the_rule_written_out(fps: float) -> None:
    rng = np.random.default_rng(7)
    onsets = rng.uniform(0, 60, 3000)
    notes = np.column_stack(
        [onsets, onsets + rng.exponential(0.3, 3000), rng.integers(21, 109, 3000), np.ones(3000)]
    )
    n_frames = int(notes[:, 1].max() / (1 / fps))
    roll = piano_roll(notes, fps)
    assert roll.shape == (128, n_frames)
    assert np.array_equal(roll, roll_by_loop(notes, fps, n_frames))


def test_frame_index_divides_by_the_hop_for_one_time_or_many() -> None:
    """3.6999999999999997 s (111 hops of 1/30 s, summed as floats) is frame 111 by the hop,
    ``t / (1/30) = 111.0``, though ``t * 30`` is 110.99999999999999; an array gives the same
    frames as each time alone."""
    t = 111 * (1 / 30)
    assert t == 3.6999999999999997 and int(t * 30) == 110
    assert frame_index(t, 30.0) == 111
    times = np.array([0.0, 1 / 30 - 1e-12, 1 / 30, t, 99.99])
    frames = frame_index(times, 30.0)
    assert frames.dtype == np.int64
    assert frames.tolist() == [0, 0, 1, 111, 2999]
    assert frames.tolist() == [frame_index(float(time_s), 30.0) for time_s in times]
