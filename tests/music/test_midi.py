"""MIDI reading: the authors' reference notes, pretty_midi as an independent reader, and small files
written with mido in each test to pin down tempo maps, channels, overlaps, pedal and bad input."""

from __future__ import annotations

from pathlib import Path

import mido
import numpy as np
import pretty_midi
import pytest

from m2p_eval.errors import InputError
from m2p_eval.music.midi import midi_file_bytes, read_midi
from m2p_eval.music.piano_roll import piano_roll

TPB = 480
ASAP_MIDI = sorted((Path(__file__).resolve().parents[3] / "shared/data/asap-sample").rglob("*.mid"))


def write_midi(
    path: Path,
    tracks: list[list[tuple[int, mido.Message | mido.MetaMessage]]],
    midi_type: int = 1,
    ticks_per_beat: int = TPB,
) -> Path:
    """Write tracks of (absolute tick, message) as a MIDI file; returns the path."""
    midi = mido.MidiFile(type=midi_type, ticks_per_beat=ticks_per_beat)
    for events in tracks:
        track = mido.MidiTrack()
        tick = 0
        for at, message in sorted(events, key=lambda event: event[0]):
            track.append(message.copy(time=at - tick))
            tick = at
        midi.tracks.append(track)
    midi.save(path)
    return path


def on(tick: int, pitch: int, velocity: int = 64, channel: int = 0) -> tuple[int, mido.Message]:
    return tick, mido.Message("note_on", note=pitch, velocity=velocity, channel=channel)


def off(tick: int, pitch: int, channel: int = 0) -> tuple[int, mido.Message]:
    return tick, mido.Message("note_off", note=pitch, velocity=0, channel=channel)


def tempo(tick: int, us_per_quarter: int) -> tuple[int, mido.MetaMessage]:
    return tick, mido.MetaMessage("set_tempo", tempo=us_per_quarter)


def pedal(tick: int, value: int, channel: int = 0) -> tuple[int, mido.Message]:
    return tick, mido.Message("control_change", control=64, value=value, channel=channel)


def assert_close(actual: np.ndarray, expected: list[list[float]]) -> None:
    """Same shape, and equal to within float rounding of the tick arithmetic."""
    np.testing.assert_allclose(actual, np.array(expected, dtype=np.float64), rtol=0, atol=1e-12)


def by_onset_pitch(notes: np.ndarray) -> np.ndarray:
    """Rows sorted by onset, then pitch, then offset (the reader's order)."""
    return notes[np.lexsort((notes[:, 1], notes[:, 2], notes[:, 0]))]


def pretty_midi_notes(path: Path) -> np.ndarray:
    midi = pretty_midi.PrettyMIDI(str(path))
    rows = [
        (note.start, note.end, note.pitch, note.velocity)
        for instrument in midi.instruments
        for note in instrument.notes
    ]
    return by_onset_pitch(np.array(rows, dtype=np.float64).reshape(-1, 4))


# --- the authors' reference and real performances -------------------------------------------


def test_mozart_notes_equal_the_authors_reference_exactly(reference_dir: Path) -> None:
    reference = np.load(reference_dir / "outputs/Mozart_K545_Ch2_reference.npz")["notes"]
    performance = read_midi(reference_dir / "midi/Mozart_K545_Ch2.mid")
    # The reference holds every note of the file (583, onsets up to 87.6 s), not only the 45 s
    # the network was run on, so the whole note list is compared, bit for bit.
    assert len(reference) == 583 and reference[:, 0].max() > 45
    assert performance.notes.dtype == np.float64
    assert np.array_equal(performance.notes, by_onset_pitch(reference))
    assert performance.ticks_per_beat == 480
    assert performance.tempo_changes == ((0, 500000),)
    assert performance.time_signatures == ((0, 4, 4),)


def test_schubert_reads_both_instruments_where_the_authors_kept_one(reference_dir: Path) -> None:
    reference = np.load(reference_dir / "outputs/Schubert_D960_Ch1_reference.npz")["notes"]
    performance = read_midi(reference_dir / "midi/Schubert_D960_Ch1.mid")
    assert len(reference) == 183
    assert len(performance.notes) == 364
    ours = {tuple(row) for row in performance.notes}
    assert len(ours) == 364
    assert {tuple(row) for row in reference} <= ours
    # The file's 3/4 and the 1/8 bar near its end, both on track 0.
    assert performance.time_signatures == ((0, 3, 4), (44640, 1, 8))


@pytest.mark.parametrize("path", ASAP_MIDI, ids=lambda path: f"{path.parent.name}-{path.stem}")
def test_asap_notes_agree_with_pretty_midi(path: Path, asap_dir: Path) -> None:
    """All instruments' notes from pretty_midi, concatenated, equal ours one for one.

    pretty_midi closes every sounding note of a key at its note-off, where we end a sounding note
    when its key is struck again; the two differ only for re-struck keys, which these 16 files do
    not have, so the note lists agree exactly (overlaps are checked on a made file below).
    """
    ours = read_midi(path)
    theirs = pretty_midi_notes(path)
    assert len(ours.notes) > 400
    assert np.array_equal(ours.notes, theirs)
    assert np.all(np.diff(ours.notes[:, 0]) >= 0)


def test_asap_sample_has_sixteen_files(asap_dir: Path) -> None:
    assert len(ASAP_MIDI) == 16


# --- tempo maps -----------------------------------------------------------------------------


def test_type_0_and_type_1_files_with_the_same_content_give_the_same_notes(
    tmp_path: Path,
) -> None:
    meta = [tempo(0, 600000), tempo(1920, 400000)]
    right = [on(0, 72, 90), off(480, 72), on(480, 74, 80), off(2400, 74), pedal(100, 127)]
    left = [on(0, 48, 50, 1), off(2000, 48, 1), pedal(300, 0, 1)]
    type_1 = read_midi(write_midi(tmp_path / "one.mid", [meta, right, left]))
    type_0 = read_midi(write_midi(tmp_path / "zero.mid", [meta + right + left], midi_type=0))
    assert len(type_1.notes) == 3
    assert np.array_equal(type_0.notes, type_1.notes)
    assert np.array_equal(type_0.channels, type_1.channels)
    assert np.array_equal(type_0.pedal, type_1.pedal)
    assert type_0.tempo_changes == type_1.tempo_changes == ((0, 600000), (1920, 400000))
    assert type_0.end_s == type_1.end_s


def test_tempo_change_mid_file_gives_seconds_computed_by_hand(tmp_path: Path) -> None:
    # 120 BPM (0.5 s a quarter) up to tick 960 = 1.0 s, then 60 BPM (1.0 s a quarter).
    path = write_midi(
        tmp_path / "tempo.mid",
        [[tempo(0, 500000), tempo(960, 1000000)], [on(480, 60), off(1440, 60), on(1920, 62)]],
    )
    performance = read_midi(path)
    # The note on 62 is never released: it ends at the file's last event, its own onset, so it
    # has zero length and is dropped.
    assert performance.notes.shape == (1, 4)
    assert performance.notes[0] == pytest.approx([0.5, 2.0, 60, 64], abs=1e-12)
    assert performance.tempo_changes == ((0, 500000), (960, 1000000))
    assert performance.tick_to_seconds(np.array([0, 480, 960, 1440, 1920])) == pytest.approx(
        [0.0, 0.5, 1.0, 2.0, 3.0], abs=1e-12
    )


def test_tempo_event_on_a_later_track_and_default_tempo_before_the_first(tmp_path: Path) -> None:
    # No tempo at tick 0: 120 BPM until tick 960 (1.0 s); then 240 BPM, set on the notes' track
    # (pretty_midi reads tempo from track 0 only; we read it from every track).
    path = write_midi(
        tmp_path / "late_tempo.mid",
        [[], [tempo(960, 250000), on(0, 60), off(1920, 60)]],
    )
    performance = read_midi(path)
    assert performance.tempo_changes == ((0, 500000), (960, 250000))
    assert performance.notes[0, :2] == pytest.approx([0.0, 1.5], abs=1e-12)


def test_tick_to_seconds_is_bit_identical_to_pretty_midi(tmp_path: Path) -> None:
    # Awkward tempi so that the float sums round; a repeated tempo that must not start a segment.
    meta = [
        tempo(0, 545455),
        tempo(700, 545455),
        tempo(1111, 512821),
        tempo(2345, 733333),
        tempo(5000, 433333),
    ]
    notes = [on(0, 60), off(9999, 60)]
    path = write_midi(tmp_path / "tempi.mid", [meta, notes], ticks_per_beat=384)
    performance = read_midi(path)
    reference = pretty_midi.PrettyMIDI(str(path))
    ticks = np.arange(0, 10000, 7)
    expected = np.array([reference.tick_to_time(int(tick)) for tick in ticks])
    assert np.array_equal(performance.tick_to_seconds(ticks), expected)
    assert len(performance.tempo_changes) == 4  # the repeat at tick 700 is not a change
    assert performance.end_s == reference.tick_to_time(9999)


# --- note pairing ----------------------------------------------------------------------------


def test_two_channels_keep_their_own_notes_on_the_same_key(tmp_path: Path) -> None:
    path = write_midi(
        tmp_path / "channels.mid",
        [[on(0, 60, 100, 0), on(240, 60, 30, 3), off(480, 60, 0), off(960, 60, 3)]],
        midi_type=0,
    )
    performance = read_midi(path)
    assert_close(performance.notes, [[0.0, 0.5, 60, 100], [0.25, 1.0, 60, 30]])
    assert performance.channels.tolist() == [0, 3]


def test_overlapping_same_pitch_notes_do_not_overlap_but_roll_like_pretty_midi(
    tmp_path: Path,
) -> None:
    path = write_midi(
        tmp_path / "overlap.mid",
        [
            [
                on(0, 60, 90),
                on(240, 60, 70),  # re-struck while sounding
                off(480, 60),
                off(720, 60),  # a second note-off: nothing left to close
                on(960, 64),
                on(1440, 64),
                off(1440, 64),  # note-on then note-off at one tick: the new note goes on
                off(1920, 64),
                on(2400, 67),
                off(2400, 67),  # zero length: dropped
                on(2880, 65),  # never released: ends at the last event
                (3360, mido.Message("control_change", control=7, value=100)),
            ]
        ],
        midi_type=0,
    )
    performance = read_midi(path)
    assert_close(
        performance.notes,
        [
            [0.0, 0.25, 60, 90],
            [0.25, 0.5, 60, 70],
            [1.0, 1.5, 64, 64],
            [1.5, 2.0, 64, 64],
            [3.0, 3.5, 65, 64],
        ],
    )
    assert performance.end_s == pytest.approx(3.5)
    # pretty_midi gives notes 60: [0, 0.5] and [0.25, 0.5] (it closes both at one note-off) and
    # drops the unreleased note, so compare the rolls up to the last note-off.
    theirs = pretty_midi_notes(path)
    assert len(theirs) == 4
    ours = performance.notes[performance.notes[:, 2] != 65]
    assert np.array_equal(piano_roll(ours, 100, 250), piano_roll(theirs, 100, 250))


def test_notes_are_sorted_by_onset_then_pitch(tmp_path: Path) -> None:
    path = write_midi(
        tmp_path / "order.mid",
        [[on(480, 50), off(960, 50), on(0, 70), off(480, 70)], [on(0, 40), off(1000, 40)]],
    )
    assert read_midi(path).notes[:, 2].tolist() == [40, 70, 50]


# --- sustain pedal ---------------------------------------------------------------------------


def test_sustain_pedal_events_from_all_tracks_in_time_order(tmp_path: Path) -> None:
    meta = [tempo(0, 500000), tempo(960, 1000000)]
    right = [on(0, 60), off(1920, 60), pedal(480, 127), pedal(1440, 0)]
    left = [
        pedal(960, 64, 1),
        (1000, mido.Message("control_change", control=67, value=127, channel=1)),  # soft pedal
    ]
    performance = read_midi(write_midi(tmp_path / "pedal.mid", [meta, right, left]))
    assert performance.pedal.dtype == np.float64
    # 0.5 s a quarter up to tick 960 (1.0 s), then 1.0 s a quarter: tick 1440 is at 2.0 s.
    assert_close(performance.pedal, [[0.5, 127, 0], [1.0, 64, 1], [2.0, 0, 0]])


# --- bad input -------------------------------------------------------------------------------


def valid_file(tmp_path: Path) -> Path:
    notes = []
    for i in range(40):
        notes += [on(i * 120, 60 + i % 12), off(i * 120 + 60, 60 + i % 12)]
    return write_midi(tmp_path / "valid.mid", [[tempo(0, 500000)], notes])


def test_text_file_is_not_a_midi_file(tmp_path: Path) -> None:
    path = tmp_path / "notes.mid"
    path.write_text("onset,offset,pitch\n0.0,0.5,60\n")
    with pytest.raises(InputError, match="MIDI") as error:
        read_midi(path)
    assert str(path) in str(error.value)


def test_empty_file_is_not_a_midi_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.mid"
    path.write_bytes(b"")
    with pytest.raises(InputError) as error:
        read_midi(path)
    assert str(path) in str(error.value)


def test_truncated_midi_file(tmp_path: Path) -> None:
    data = valid_file(tmp_path).read_bytes()
    assert len(read_midi(tmp_path / "valid.mid").notes) == 40
    path = tmp_path / "truncated.mid"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as error:
        read_midi(path)
    assert str(path) in str(error.value)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.mid"
    with pytest.raises(InputError, match="does not exist") as error:
        read_midi(path)
    assert str(path) in str(error.value)


def test_midi_file_without_notes(tmp_path: Path) -> None:
    path = write_midi(tmp_path / "silent.mid", [[tempo(0, 500000), pedal(100, 127)]])
    with pytest.raises(InputError, match="no notes") as error:
        read_midi(path)
    assert str(path) in str(error.value)


# --- writing ---------------------------------------------------------------------------------


def absolute_events(midi: mido.MidiFile) -> list[list[tuple[int, str]]]:
    """Each track as (absolute tick, message as text without its delta time)."""
    tracks = []
    for track in midi.tracks:
        tick, events = 0, []
        for message in track:
            tick += message.time
            events.append((tick, str(message.copy(time=0))))
        tracks.append(events)
    return tracks


def test_written_tracks_are_in_tick_then_order_order_with_ties_as_given(tmp_path: Path) -> None:
    a_on = mido.Message("note_on", note=60, velocity=90)
    a_off = mido.Message("note_off", note=60, velocity=0)
    b_on = mido.Message("note_on", note=64, velocity=70, channel=1)
    text = mido.MetaMessage("text", text="first")
    name = mido.MetaMessage("track_name", name="second")
    conductor = [(480, (0,), mido.MetaMessage("set_tempo", tempo=400_000)), (0, (0,), text)]
    conductor.append((0, (0,), name))  # ties keep the order given: text, then name
    notes = [(480, (1,), a_on), (960, (0,), a_off), (480, (0,), a_off), (0, (1,), a_on)]
    notes.append((0, (0, 5), b_on))  # (0, 5) sorts after (0,) and before (1,)
    path = tmp_path / "written.mid"
    path.write_bytes(midi_file_bytes([conductor, notes], ticks_per_beat=240, midi_type=1))

    midi = mido.MidiFile(path)
    assert (midi.type, midi.ticks_per_beat) == (1, 240)
    end = "MetaMessage('end_of_track', time=0)"
    assert absolute_events(midi) == [
        [(0, str(text)), (0, str(name)), (480, "MetaMessage('set_tempo', tempo=400000, time=0)")]
        + [(480, end)],
        [(0, str(b_on)), (0, str(a_on)), (480, str(a_off)), (480, str(a_on)), (960, str(a_off))]
        + [(960, end)],
    ]


def test_a_written_restrike_reads_back_as_two_notes_as_pretty_midi_reads_it(
    tmp_path: Path,
) -> None:
    """A note-off before a note-on at one tick (order 0, then 1): two notes of the key."""
    struck = [mido.Message("note_on", note=67, velocity=v) for v in (50, 80)]
    released = mido.Message("note_off", note=67, velocity=0)
    events = [(480, (1,), struck[1]), (480, (0,), released), (0, (1,), struck[0])]
    events.append((960, (0,), released))
    path = tmp_path / "restrike.mid"
    path.write_bytes(midi_file_bytes([events], ticks_per_beat=TPB, midi_type=0))
    # 120 bpm (the default tempo), 480 ticks a quarter: a tick is 1/960 s
    assert_close(read_midi(path).notes, [[0.0, 0.5, 67, 50], [0.5, 1.0, 67, 80]])
    assert_close(pretty_midi_notes(path), [[0.0, 0.5, 67, 50], [0.5, 1.0, 67, 80]])
