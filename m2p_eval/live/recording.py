"""A live session saved as a take: the played notes as a MIDI file, the generated motion as a
pose CSV (pixels, with provenance), a beat file when a metronome ran, listed in the folder's
takes.csv, so the folder is a data set that ``study init`` and ``render`` read like any other.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path

import mido
import numpy as np

from m2p_eval.data.takes import append_take
from m2p_eval.files import write_atomically
from m2p_eval.music.beats import Beats, beat_annotations_text
from m2p_eval.music.midi import midi_file_bytes
from m2p_eval.music.piano_roll import frame_index
from m2p_eval.pose.pose_file import write_pose_csv
from m2p_eval.provenance import made_by

TICKS_PER_BEAT = 480
TEMPO_US = 500_000  # 120 quarter notes a minute: 960 ticks a second
TICKS_PER_S = TICKS_PER_BEAT * 1_000_000 / TEMPO_US


def _tick(time_s: float, fps: float) -> int:
    """The tick nearest ``time_s`` that reads back in the same frame (``int(t / (1 / fps))``,
    the generator's quantisation), so a saved session regenerates the motion it saved."""
    frame = frame_index(time_s, fps)
    tick = round(time_s * TICKS_PER_S)
    for candidate in (tick, tick + 1, tick - 1, tick + 2, tick - 2):
        if candidate >= 0 and frame_index(candidate / TICKS_PER_S, fps) == frame:
            return candidate
    return tick


def notes_to_midi(notes: np.ndarray, text: str, fps: float = 30.0) -> bytes:
    """(n, 4) onset_s, offset_s, pitch, velocity as a one-track MIDI file (120 bpm, 480 ticks a
    beat, so a tick is 1/960 s; each time in the frame at ``fps`` that it was in), with ``text``
    as a text event."""
    events = [
        (0, (-1,), mido.MetaMessage("set_tempo", tempo=TEMPO_US)),
        (0, (-1,), mido.MetaMessage("text", text=text)),
    ]
    # At one tick: note-offs first, then by pitch and velocity.
    for onset, offset, pitch, velocity in np.asarray(notes, float).reshape(-1, 4):
        on, off = _tick(onset, fps), _tick(offset, fps)
        key, loudness = int(pitch), max(1, int(velocity))
        note_on = mido.Message("note_on", note=key, velocity=loudness)
        events.append((on, (1, key, loudness), note_on))
        note_off = mido.Message("note_off", note=key, velocity=0)
        events.append((max(off, on + 1), (0, key, 0), note_off))
    return midi_file_bytes([events], TICKS_PER_BEAT, midi_type=0)


def kept_history(session) -> tuple[int, list, list, float]:
    """What a take of ``session`` holds, at one moment: its first frame, the poses (pixels) from
    it, the note events and the session time, seconds. When the session has let its oldest
    notes go, the take starts at the first frame after the oldest note kept."""
    with session._lock:  # one consistent picture: the notes and the poses of the same moment
        pixels = list(session.pixels)  # references only; the array is made outside
        first = session.first_kept_frame
        events = list(session.notes)
        if len(events) == session.notes.maxlen:
            lost = max(0, math.ceil(events[0].time_s * session.fps) - first)
            first, pixels = first + lost, pixels[lost:]
        return first, pixels, events, session.now()


def save_session(session, out_dir: str | Path, checkpoint_name: str) -> dict[str, Path]:
    """Write the session so far under ``out_dir``; returns the paths written (midi, pose,
    beats when a metronome ran, takes)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    take_id = f"live-{stamp}"
    k = 2
    while (out / f"{take_id}.mid").exists():
        take_id, k = f"live-{stamp}-{k}", k + 1
    first_frame, pixels_list, events, end_s = kept_history(session)
    pixels = np.array(pixels_list, dtype=np.float64).reshape(-1, 8, 2)
    from m2p_eval.live.session import merge_overlaps, pair_notes

    start_s = first_frame / session.fps  # the take's time 0 (0 unless the history is full)
    notes = merge_overlaps(pair_notes(events, end_s))  # what the model heard
    notes = notes[notes[:, 0] >= start_s] - [start_s, start_s, 0, 0]
    provenance = {
        "made_by": made_by("live"),
        "checkpoint": checkpoint_name,
        "fps": f"{session.fps:g}",
        "delay_frames": str(session.delay_frames),
        "smoothing_frames": str(session.checkpoint.settings.smoothing_frames),
        "metronome": "none"
        if session.metronome is None
        else f"{session.metronome.bpm:g} bpm, {session.metronome.beats_per_bar} a bar",
        "note": "generated motion of a live session (m2p-eval live), not a recording",
        "first_frame": str(first_frame),
    }
    paths: dict[str, Path] = {}
    paths["midi"] = out / f"{take_id}.mid"
    text = "m2p-eval live: " + json.dumps(provenance)
    write_atomically(paths["midi"], notes_to_midi(notes, text, session.fps))
    if len(pixels) == 0:
        pixels = np.full((1, 8, 2), np.nan)  # nothing generated yet: one empty frame
    paths["pose"] = write_pose_csv(out / f"{take_id}.csv", pixels, session.fps, provenance)
    beats_name = ""
    times_s = session.beats.times_s - start_s if session.beats is not None else np.zeros(0)
    played = (times_s >= 0) & (times_s <= end_s - start_s)
    if played.any():
        beats = Beats(times_s[played], session.beats.is_downbeat[played], "live")
        paths["beats"] = out / f"{take_id}_annotations.txt"
        comment = f"the metronome of m2p-eval live ({provenance['metronome']})"
        write_atomically(paths["beats"], beat_annotations_text(beats, (comment,)))
        beats_name = paths["beats"].name
    row = {
        "take_id": take_id,
        "performer": "live",
        "piece": take_id,
        "midi": paths["midi"].name,
        "pose": paths["pose"].name,
        "beats": beats_name,
        "fps": f"{session.fps:g}",
        "source": "generated (m2p-eval live)",
    }
    header = f"# made_by: {made_by('live')}\n# note: sessions of m2p-eval live (generated motion)\n"
    paths["takes"] = append_take(out, row, header)
    return paths
