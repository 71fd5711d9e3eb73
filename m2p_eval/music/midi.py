"""Read a MIDI performance into note, pedal, tempo and metre arrays, and write MIDI files.

Conventions: times are in seconds from the file's tick 0; pitches and velocities are MIDI numbers
(0-127). Tick-to-second conversion repeats pretty_midi's float arithmetic step for step (tick scale
``60.0 / ((6e7 / tempo) * resolution)`` per tempo segment, times accumulated segment by segment),
so onsets and offsets are bit-identical to what pretty_midi computes from the same file, and so
are the piano rolls the authors of MIDI2Pose built from them. Unlike pretty_midi (and the authors'
reader, which kept pretty_midi's first instrument only) every track and channel is read, and tempo
and time-signature events are taken from any track.

Note pairing, per (channel, pitch) across all tracks: a note-off (or a note-on of velocity 0)
closes the sounding note, except a note re-struck at that very tick (pretty_midi's rule for a
note-off and a note-on sharing a tick); a note-on on a key that is already sounding ends the
sounding note there and starts a new one. pretty_midi instead lets both notes run to the next
note-off; the union of sounding time per key, and so the piano roll, is the same, but our notes
never overlap. Notes still sounding at the end of the file end at its last event; notes of zero
length are dropped.

Writing (:func:`midi_file_bytes`): every file the project writes (the virtual pianist's takes,
the live page's saved sessions) goes through one writer, given each track's events at absolute
ticks with an order within a tick, so a note-off can come before a note-on at the same tick.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from os import PathLike
from pathlib import Path

import mido
import numpy as np

from m2p_eval.errors import InputError

DEFAULT_TEMPO_US = 500_000  # 120 quarter notes a minute, the Standard MIDI File default
DEFAULT_TIME_SIGNATURE = (4, 4)
SUSTAIN_PEDAL_CONTROL = 64


def tick_seconds(tempo_us: int | np.ndarray, ticks_per_beat: int) -> float | np.ndarray:
    """Seconds per tick at a tempo in microseconds per quarter note, as pretty_midi computes it
    (so a writer's times read back bit for bit); element-wise for an array of tempi."""
    return 60.0 / ((6e7 / tempo_us) * ticks_per_beat)


@dataclass(frozen=True, eq=False)
class MidiPerformance:
    """The notes, sustain pedal and tempo/metre maps of one MIDI file (times in seconds).

    ``notes`` is float64 (n, 4): onset_s, offset_s, pitch, velocity, sorted by onset then pitch;
    ``channels`` gives each note's MIDI channel (0-15). ``pedal`` is float64 (m, 3): time_s,
    value (0-127), channel of every sustain-pedal (CC64) event, in time order. ``tempo_changes``
    holds (tick, microseconds per quarter note), the first at tick 0; ``time_signatures`` holds
    (tick, numerator, denominator), the first at tick 0. ``end_s`` is the time of the file's last
    event of any kind (end-of-track included).
    """

    path: str
    notes: np.ndarray
    channels: np.ndarray
    pedal: np.ndarray
    ticks_per_beat: int
    tempo_changes: tuple[tuple[int, int], ...]
    time_signatures: tuple[tuple[int, int, int], ...]
    end_s: float

    @cached_property
    def _segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _tempo_segments(self.tempo_changes, self.ticks_per_beat)

    def tick_to_seconds(self, ticks: int | np.ndarray) -> np.ndarray:
        """Seconds at absolute ``ticks`` (ints, or floats for positions between ticks)."""
        return _ticks_to_seconds(ticks, self._segments)


def _tempo_segments(
    tempo_changes: tuple[tuple[int, int], ...], ticks_per_beat: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start tick, seconds per tick and start time (s) of each tempo segment."""
    starts = np.array([tick for tick, _ in tempo_changes], dtype=np.int64)
    scales = np.array([tick_seconds(tempo, ticks_per_beat) for _, tempo in tempo_changes])
    start_times = np.zeros(len(starts))
    last_end_time = 0.0
    for i in range(1, len(starts)):
        # pretty_midi's `last_end_time`: the previous segment's time at this segment's start.
        last_end_time = last_end_time + scales[i - 1] * (starts[i] - starts[i - 1])
        start_times[i] = last_end_time
    return starts, scales, start_times


def _ticks_to_seconds(
    ticks: int | np.ndarray, segments: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> np.ndarray:
    """Seconds at absolute ``ticks``: segment start time + seconds per tick * ticks into it."""
    starts, scales, start_times = segments
    ticks = np.asarray(ticks)
    segment = np.maximum(np.searchsorted(starts, ticks, side="right") - 1, 0)
    return start_times[segment] + scales[segment] * (ticks - starts[segment])


def _open_midi(path: Path) -> mido.MidiFile:
    """Parse ``path`` with mido, turning every way it can fail into one InputError sentence."""
    if not path.exists():
        raise InputError(f"MIDI file {path} does not exist.", path)
    if not path.is_file():
        raise InputError(f"{path} is not a file; expected a MIDI file (.mid).", path)
    try:
        midi = mido.MidiFile(path)
    except Exception as error:  # mido raises OSError, EOFError, ValueError, KeyError, ...
        raise InputError(
            f"{path} could not be read as a Standard MIDI File "
            f"({type(error).__name__}: {error}); is it a complete .mid file?",
            path,
        ) from error
    if midi.type == 2:
        raise InputError(
            f"{path} is a type 2 MIDI file (independent sequences), which is not supported; "
            "expected type 0 or 1.",
            path,
        )
    if midi.ticks_per_beat <= 0:
        raise InputError(
            f"{path} uses SMPTE time division, which is not supported; expected ticks per beat.",
            path,
        )
    return midi


def _merged_events(midi: mido.MidiFile) -> list[tuple[int, mido.Message]]:
    """All tracks' messages as (absolute tick, message), stably ordered by tick."""
    events: list[tuple[int, mido.Message]] = []
    for track in midi.tracks:
        tick = 0
        for message in track:
            tick += message.time
            events.append((tick, message))
    events.sort(key=lambda event: event[0])  # stable: track order, then file order, within a tick
    return events


def _tempo_changes(
    events: list[tuple[int, mido.Message]], ticks_per_beat: int
) -> tuple[tuple[int, int], ...]:
    """(tick, microseconds per quarter) segments exactly as pretty_midi builds its tick scales."""
    changes = [(0, DEFAULT_TEMPO_US)]
    for tick, message in events:
        if message.type != "set_tempo":
            continue
        if tick == 0:
            changes = [(0, message.tempo)]
        # pretty_midi skips a tempo equal to the one in force; keeping it would start a new
        # segment and change the float sums after it.
        elif tick_seconds(message.tempo, ticks_per_beat) != tick_seconds(
            changes[-1][1], ticks_per_beat
        ):
            changes.append((tick, message.tempo))
    return tuple(changes)


def _time_signatures(events: list[tuple[int, mido.Message]]) -> tuple[tuple[int, int, int], ...]:
    """(tick, numerator, denominator), the last at each tick; 4/4 from tick 0 where unset."""
    by_tick: dict[int, tuple[int, int, int]] = {}
    for tick, message in events:
        if message.type == "time_signature":
            by_tick[tick] = (tick, message.numerator, message.denominator)
    signatures = [by_tick[tick] for tick in sorted(by_tick)]
    if not signatures or signatures[0][0] > 0:
        signatures.insert(0, (0, *DEFAULT_TIME_SIGNATURE))
    return tuple(signatures)


def _pair_notes(events: list[tuple[int, mido.Message]], end_tick: int) -> np.ndarray:
    """int64 (n, 5): onset tick, offset tick, pitch, velocity, channel, in closing order."""
    # (channel, pitch) -> [onset tick, velocity, re-struck at its onset tick]
    sounding: dict[tuple[int, int], list] = {}
    notes: list[tuple[int, int, int, int, int]] = []

    def close(key: tuple[int, int], tick: int) -> None:
        onset, velocity, _ = sounding.pop(key)
        if tick != onset:
            notes.append((onset, tick, key[1], velocity, key[0]))

    for tick, message in events:
        if message.type not in ("note_on", "note_off"):
            continue
        key = (message.channel, message.note)
        if message.type == "note_on" and message.velocity > 0:
            restruck = False
            if key in sounding:
                restruck = sounding[key][0] < tick
                close(key, tick)
            sounding[key] = [tick, message.velocity, restruck]
        elif key in sounding:  # a note-off for a key not sounding is ignored, as pretty_midi does
            onset, _, restruck = sounding[key]
            if onset == tick and restruck:
                # note-on (re-strike) then note-off at one tick: the new note goes on sounding.
                sounding[key][2] = False
            else:
                close(key, tick)
    for key in list(sounding):
        close(key, end_tick)
    return np.array(notes, dtype=np.int64).reshape(-1, 5)


def read_midi(path: str | PathLike[str]) -> MidiPerformance:
    """Read every note, sustain-pedal event, tempo and time signature of a type 0 or 1 MIDI file.

    Raises :class:`InputError` naming the file when it is missing, is not a (complete) MIDI file,
    or holds no notes.
    """
    path = Path(path)
    midi = _open_midi(path)
    ticks_per_beat = int(midi.ticks_per_beat)
    events = _merged_events(midi)
    end_tick = events[-1][0] if events else 0

    note_ticks = _pair_notes(events, end_tick)
    if len(note_ticks) == 0:
        raise InputError(f"{path} contains no notes; expected a MIDI performance.", path)
    pedal_events = [
        (tick, message.value, message.channel)
        for tick, message in events
        if message.type == "control_change" and message.control == SUSTAIN_PEDAL_CONTROL
    ]

    tempo_changes = _tempo_changes(events, ticks_per_beat)
    segments = _tempo_segments(tempo_changes, ticks_per_beat)
    onset_s = _ticks_to_seconds(note_ticks[:, 0], segments)
    offset_s = _ticks_to_seconds(note_ticks[:, 1], segments)
    order = np.lexsort((note_ticks[:, 4], offset_s, note_ticks[:, 2], onset_s))
    notes = np.column_stack([onset_s, offset_s, note_ticks[:, 2], note_ticks[:, 3]])[order]

    pedal = np.zeros((len(pedal_events), 3))
    if pedal_events:
        pedal_ticks = np.array(pedal_events, dtype=np.int64)
        pedal[:, 0] = _ticks_to_seconds(pedal_ticks[:, 0], segments)
        pedal[:, 1:] = pedal_ticks[:, 1:]

    return MidiPerformance(
        path=str(path),
        notes=notes.astype(np.float64),
        channels=note_ticks[order, 4].copy(),
        pedal=pedal,
        ticks_per_beat=ticks_per_beat,
        tempo_changes=tempo_changes,
        time_signatures=_time_signatures(events),
        end_s=float(_ticks_to_seconds(end_tick, segments)),
    )


#: One event of a track to write: (absolute tick, order within its tick, message).
TrackEvent = tuple[int, tuple[int, ...], mido.Message | mido.MetaMessage]


def midi_file_bytes(
    tracks: Sequence[Sequence[TrackEvent]], ticks_per_beat: int, midi_type: int = 1
) -> bytes:
    """A Standard MIDI File (type 0 or 1) of ``tracks``, each written in (tick, order) order
    (events alike in both keep the order given) with delta times and an end-of-track event."""
    midi = mido.MidiFile(type=midi_type, ticks_per_beat=ticks_per_beat)
    for events in tracks:
        track = mido.MidiTrack()
        tick = 0
        for at, _, message in sorted(events, key=lambda event: (event[0], event[1])):
            track.append(message.copy(time=at - tick))
            tick = at
        track.append(mido.MetaMessage("end_of_track", time=0))
        midi.tracks.append(track)
    buffer = io.BytesIO()
    midi.save(file=buffer)
    return buffer.getvalue()
