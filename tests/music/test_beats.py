"""Beats: ASAP annotation files, beats from a MIDI file's metre, and per-frame metric features."""

from __future__ import annotations

from pathlib import Path

import mido
import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.music.beats import (
    Beats,
    beat_classes,
    beats_from_midi,
    metric_features,
    read_beat_annotations,
)
from m2p_eval.music.midi import read_midi

TPB = 480
DB, LAST, OTHER = 0, 1, 2


def beats(times_s: list[float], labels: str) -> Beats:
    """Beats from times and a string of labels, D for a downbeat and b for any other beat."""
    assert len(times_s) == len(labels)
    return Beats(np.array(times_s, dtype=np.float64), np.array([c == "D" for c in labels]), "test")


def one_hot(classes: list[int]) -> np.ndarray:
    return np.eye(3, dtype=np.float32)[classes].T


# --- metric features from hand-made beat lists ------------------------------------------------


def test_three_four_with_an_upbeat() -> None:
    # One beat a second from 1 s; frame k at k s (fps 1). Upbeat, three 3/4 bars, then a last bar
    # with no downbeat after it, taken as long as the one before.
    upbeat_three_four = beats([1, 2, 3, 4, 5, 6, 7, 8, 9, 10], "bDbbDbbDbb")
    assert beat_classes(upbeat_three_four).tolist() == [
        LAST, DB, OTHER, LAST, DB, OTHER, LAST, DB, OTHER, LAST,
    ]  # fmt: skip
    features = metric_features(upbeat_three_four, n_frames=12, fps=1)
    assert features.dtype == np.float32 and features.shape == (3, 12)
    # Frame 0 comes before the first beat; frame 11 is still in the last beat.
    expected = [OTHER, LAST, DB, OTHER, LAST, DB, OTHER, LAST, DB, OTHER, LAST, LAST]
    assert np.array_equal(features, one_hot(expected))
    assert features[:, 2].tolist() == [1, 0, 0]
    assert features[:, 0].tolist() == [0, 0, 1]


def test_four_four_frames_between_beats_keep_the_current_beat() -> None:
    # Beats every 0.5 s from 0; at 4 fps two frames a beat, the first exactly on the beat.
    four_four = beats([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5], "DbbbDbbb")
    features = metric_features(four_four, n_frames=16, fps=4)
    per_beat = [DB, OTHER, OTHER, LAST, DB, OTHER, OTHER, LAST]
    assert np.array_equal(features, one_hot([c for c in per_beat for _ in range(2)]))


def test_metre_change_from_three_to_two_beats_a_bar() -> None:
    changing = beats(list(np.arange(10) * 0.5), "DbbDbbDbDb")
    assert beat_classes(changing).tolist() == [DB, OTHER, LAST, DB, OTHER, LAST, DB, LAST, DB, LAST]
    # A final bar of three after a bar of two: only its second beat is taken as the last.
    longer_end = beats(list(np.arange(11) * 0.5), "DbbDbbDbDbb")
    assert beat_classes(longer_end)[-3:].tolist() == [DB, LAST, OTHER]


def test_without_a_complete_bar_the_end_has_no_last_beat() -> None:
    assert beat_classes(beats([1, 2, 3, 4], "bDbb")).tolist() == [LAST, DB, OTHER, OTHER]
    assert beat_classes(beats([1, 2, 3], "bbb")).tolist() == [OTHER] * 3
    features = metric_features(beats([], ""), n_frames=4)
    assert np.array_equal(features, one_hot([OTHER] * 4))


def test_frame_on_a_beat_at_thirty_fps() -> None:
    # Frame 30 is at 30 / 30 = 1.0 s exactly, the downbeat's time: it belongs to the downbeat.
    features = metric_features(beats([0.5, 1.0, 1.5], "bDb"), n_frames=46, fps=30.0)
    classes = features.argmax(axis=0)
    assert classes[:15].tolist() == [OTHER] * 15
    assert classes[15:30].tolist() == [LAST] * 15
    assert classes[30:45].tolist() == [DB] * 15
    assert classes[45] == OTHER
    assert np.all(features.sum(axis=0) == 1)


# --- ASAP annotation files --------------------------------------------------------------------


def test_every_asap_annotation_file_reads(asap_dir: Path) -> None:
    files = sorted(asap_dir.rglob("*_annotations.txt"))
    assert len(files) == 16
    for path in files:
        lines = [line.split("\t") for line in path.read_text().splitlines() if line.strip()]
        result = read_beat_annotations(path)
        assert result.source == str(path)
        assert np.array_equal(result.times_s, [float(fields[0]) for fields in lines])
        assert result.is_downbeat.sum() == sum(fields[2].startswith("db") for fields in lines)
        assert result.is_downbeat.dtype == bool
        assert np.all(np.diff(result.times_s) > 0)


def test_labels_may_carry_time_signature_and_key(tmp_path: Path) -> None:
    path = tmp_path / "beats.txt"
    path.write_text("0.5\t0.5\tdb,3/4,-1\n1.0\t1.0\tb,,0\n1.5\t1.5\tb\n2.0\t2.0\tdb,,4\n\n")
    result = read_beat_annotations(path)
    assert result.times_s.tolist() == [0.5, 1.0, 1.5, 2.0]
    assert result.is_downbeat.tolist() == [True, False, False, True]


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("0.5\t0.5\tdb\n1.0\t1.0\n", 2, "fields"),
        ("0.5\t0.5\tdb\n1.0 1.0 b\n", 2, "fields"),
        ("0.5\t0.5\tdb\n1.0\t1.0\tb\t\n", 2, "fields"),
        ("0.5\t0.5\tdb\n1.0\t1.0\tb\nabc\tabc\tb\n", 3, "numbers"),
        ("0.5\t0.5\tdb\n1.0\tnan?\tb\n", 2, "numbers"),
        ("0.5\t0.5\tdownbeat\n", 1, "label"),
        ("0.5\t0.5\tdb\n1.0\t1.0\tbR\n", 2, "label"),
        ("0.5\t0.5\tdb\n1.0\t1.0\tb\n0.8\t0.8\tb\n", 3, "increase"),
        ("0.5\t0.5\tdb\n0.5\t0.5\tb\n", 2, "increase"),
    ],
)
def test_bad_annotation_lines_name_file_and_line(
    tmp_path: Path, text: str, line: int, words: str
) -> None:
    path = tmp_path / "bad_annotations.txt"
    path.write_text(text)
    with pytest.raises(InputError, match=words) as error:
        read_beat_annotations(path)
    assert f"{path}, line {line}:" in str(error.value)


@pytest.mark.parametrize("text", ["", "\n  \n"])
def test_empty_annotation_file(tmp_path: Path, text: str) -> None:
    path = tmp_path / "empty_annotations.txt"
    path.write_text(text)
    with pytest.raises(InputError, match="no beats") as error:
        read_beat_annotations(path)
    assert str(path) in str(error.value)


def test_missing_annotation_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        read_beat_annotations(tmp_path / "absent.txt")


# --- beats from a MIDI file's tempo and time-signature maps -----------------------------------


def midi_with_metre(path: Path, meta: list[tuple[int, mido.MetaMessage]], last_tick: int) -> Path:
    """A type 1 file: ``meta`` on track 0, one note from tick 0 to ``last_tick`` on track 1."""
    midi = mido.MidiFile(type=1, ticks_per_beat=TPB)
    tick = 0
    track = mido.MidiTrack()
    for at, message in meta:
        track.append(message.copy(time=at - tick))
        tick = at
    midi.tracks.append(track)
    midi.tracks.append(
        mido.MidiTrack(
            [
                mido.Message("note_on", note=60, velocity=64, time=0),
                mido.Message("note_off", note=60, velocity=0, time=last_tick),
            ]
        )
    )
    midi.save(path)
    return path


def signature(tick: int, numerator: int, denominator: int) -> tuple[int, mido.MetaMessage]:
    return tick, mido.MetaMessage("time_signature", numerator=numerator, denominator=denominator)


def tempo(tick: int, us_per_quarter: int) -> tuple[int, mido.MetaMessage]:
    return tick, mido.MetaMessage("set_tempo", tempo=us_per_quarter)


def assert_times(actual: np.ndarray, expected: list[float]) -> None:
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-12)


def test_three_four_at_120_bpm(tmp_path: Path) -> None:
    path = midi_with_metre(tmp_path / "waltz.mid", [tempo(0, 500000), signature(0, 3, 4)], 5760)
    result = beats_from_midi(read_midi(path))
    assert result.source == "midi tempo map"
    assert_times(result.times_s, list(np.arange(13) * 0.5))  # up to end_s = 6.0 s, included
    assert_times(result.times_s[result.is_downbeat], [0.0, 1.5, 3.0, 4.5, 6.0])


@pytest.mark.parametrize(
    ("numerator", "denominator", "beat_s", "beats_a_bar"),
    [(6, 8, 0.75, 2), (12, 8, 0.75, 4), (9, 16, 0.375, 3), (3, 8, 0.25, 3), (2, 2, 1.0, 2)],
)
def test_beat_unit_follows_the_denominator_dotted_in_compound_metres(
    tmp_path: Path, numerator: int, denominator: int, beat_s: float, beats_a_bar: int
) -> None:
    meta = [tempo(0, 500000), signature(0, numerator, denominator)]
    path = midi_with_metre(tmp_path / "metre.mid", meta, 12 * TPB)  # 6.0 s
    result = beats_from_midi(read_midi(path))
    n_beats = int(round(6.0 / beat_s)) + 1
    assert_times(result.times_s, list(np.arange(n_beats) * beat_s))
    assert result.is_downbeat.tolist() == [k % beats_a_bar == 0 for k in range(n_beats)]


def test_tempo_change_shifts_the_beats(tmp_path: Path) -> None:
    # 120 BPM for two beats, then 60 BPM: beats at 0, 0.5, then one a second from 1.0 s.
    meta = [tempo(0, 500000), signature(0, 4, 4), tempo(960, 1000000)]
    path = midi_with_metre(tmp_path / "slower.mid", meta, 4 * TPB)
    result = beats_from_midi(read_midi(path))
    assert_times(result.times_s, [0.0, 0.5, 1.0, 2.0, 3.0])
    assert result.is_downbeat.tolist() == [True, False, False, False, True]


def test_time_signature_change_starts_a_new_bar(tmp_path: Path) -> None:
    # 4/4 cut short after two beats by a 3/4, whose first beat is a downbeat.
    meta = [tempo(0, 500000), signature(0, 4, 4), signature(960, 3, 4)]
    path = midi_with_metre(tmp_path / "cut.mid", meta, 8 * TPB)
    result = beats_from_midi(read_midi(path))
    assert_times(result.times_s, list(np.arange(9) * 0.5))
    assert result.is_downbeat.tolist() == [k in (0, 2, 5, 8) for k in range(9)]


def test_repeated_identical_time_signature_is_not_a_change(tmp_path: Path) -> None:
    meta = [tempo(0, 500000), signature(0, 4, 4), signature(960, 4, 4)]
    path = midi_with_metre(tmp_path / "repeat.mid", meta, 8 * TPB)
    result = beats_from_midi(read_midi(path))
    assert result.is_downbeat.tolist() == [k % 4 == 0 for k in range(9)]


def test_midi_without_time_signature_is_four_four(tmp_path: Path) -> None:
    path = midi_with_metre(tmp_path / "plain.mid", [tempo(0, 600000)], 8 * TPB)
    result = beats_from_midi(read_midi(path))
    assert_times(result.times_s, list(np.arange(9) * 0.6))
    assert result.is_downbeat.tolist() == [k % 4 == 0 for k in range(9)]
    features = metric_features(result, n_frames=int(4.8 * 30) + 1)
    assert features[:, 0].tolist() == [1, 0, 0]
    assert features[:, 3 * 18].tolist() == [0, 1, 0]  # 3 * 0.6 s: the fourth beat, the last
