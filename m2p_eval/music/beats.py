"""Beats and downbeats, from ASAP annotation files or a MIDI file's own metre, and the per-frame
metric features of MIDI2Pose.

Times are in seconds. The metric feature of a frame is a one-hot vector of three classes, from the
last beat at or before the frame's time: 0 the bar's first beat (downbeat), 1 the bar's last beat,
2 any other beat, or no beat yet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.music.midi import MidiPerformance

DOWNBEAT, LAST_BEAT, OTHER_BEAT = 0, 1, 2
N_METRIC_CLASSES = 3
MIDI_SOURCE = "midi tempo map"
_LABELS = {"db": True, "b": False}
_COMPOUND_NUMERATORS = (6, 9, 12)
_COMPOUND_DENOMINATORS = (8, 16)


@dataclass(frozen=True, eq=False)
class Beats:
    """Beat times (s, float64, strictly increasing), which of them start a bar, and where from."""

    times_s: np.ndarray
    is_downbeat: np.ndarray
    source: str


def beat_annotations_text(beats: Beats, comments: tuple[str, ...] = ()) -> str:
    """``beats`` as an ASAP beat file (what :func:`read_beat_annotations` reads): ``# `` comment
    lines, then ``time_s<TAB>time_s<TAB>db|b`` a beat, times to the microsecond."""
    lines = [f"# {comment}" for comment in comments]
    for time_s, downbeat in zip(beats.times_s, beats.is_downbeat, strict=True):
        lines.append(f"{time_s:.6f}\t{time_s:.6f}\t{'db' if downbeat else 'b'}")
    return "\n".join(lines) + "\n"


def read_beat_annotations(path: str | PathLike[str]) -> Beats:
    """Read an ASAP beat file: ``time_s<TAB>time_s<TAB>label`` a line, label ``db`` or ``b``.

    A label may go on with ``,TIME_SIGNATURE,KEY`` (either part may be empty); these are not read.
    Blank lines and lines starting with ``#`` (comments, such as a synthetic data set's label) are
    skipped. Raises :class:`InputError` naming the file and line for anything else.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"Beat annotation file {path} does not exist.", path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path} could not be read as UTF-8 text ({error}).", path) from error

    times: list[float] = []
    downbeats: list[bool] = []
    for line_number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        where = f"{path}, line {line_number}"
        fields = line.split("\t")
        if len(fields) != 3:
            raise InputError(
                f"{where}: found {len(fields)} tab-separated fields; "
                "expected 3 (time_s, time_s, label).",
                path,
            )
        try:
            time_s = float(fields[0])
            float(fields[1])
        except ValueError:
            raise InputError(
                f"{where}: the times {fields[0]!r}, {fields[1]!r} are not both numbers of seconds.",
                path,
            ) from None
        if not math.isfinite(time_s):
            raise InputError(f"{where}: the time {fields[0]!r} is not a finite number.", path)
        parts = fields[2].strip().split(",")
        if parts[0] not in _LABELS or len(parts) > 3:
            raise InputError(
                f"{where}: unknown label {fields[2]!r}; expected db or b, "
                "optionally followed by ,TIME_SIGNATURE,KEY.",
                path,
            )
        if times and time_s <= times[-1]:
            raise InputError(
                f"{where}: the beat at {time_s} s does not come after the previous one at "
                f"{times[-1]} s; beat times must strictly increase.",
                path,
            )
        times.append(time_s)
        downbeats.append(_LABELS[parts[0]])
    if not times:
        raise InputError(f"{path} holds no beats; expected one line a beat.", path)
    return Beats(np.array(times, dtype=np.float64), np.array(downbeats, dtype=bool), str(path))


def _beat_unit(numerator: int, denominator: int, ticks_per_beat: int) -> tuple[float, int]:
    """Ticks a beat and beats a bar: the denominator's note, dotted in compound metres."""
    ticks = ticks_per_beat * 4 / denominator
    if numerator in _COMPOUND_NUMERATORS and denominator in _COMPOUND_DENOMINATORS:
        return 3 * ticks, numerator // 3
    return ticks, numerator


def beats_from_midi(performance: MidiPerformance) -> Beats:
    """Beats from the file's time-signature and tempo maps, up to ``performance.end_s``.

    Each change of time signature starts a new bar (a repeated, identical signature does not).
    """
    signatures: list[tuple[int, int, int]] = []
    for signature in performance.time_signatures:
        if not signatures or signature[1:] != signatures[-1][1:]:
            signatures.append(signature)

    times: list[np.ndarray] = []
    downbeats: list[np.ndarray] = []
    chunk = 1024
    for i, (start_tick, numerator, denominator) in enumerate(signatures):
        next_tick = signatures[i + 1][0] if i + 1 < len(signatures) else math.inf
        beat_ticks, beats_per_bar = _beat_unit(numerator, denominator, performance.ticks_per_beat)
        first = 0
        while True:
            index = np.arange(first, first + chunk)
            ticks = start_tick + index * beat_ticks
            seconds = performance.tick_to_seconds(ticks)
            keep = (ticks < next_tick) & (seconds <= performance.end_s)
            times.append(seconds[keep])
            downbeats.append(index[keep] % beats_per_bar == 0)
            if not keep[-1]:
                break
            first += chunk
    times_s = np.concatenate(times) if times else np.zeros(0)
    is_downbeat = np.concatenate(downbeats) if downbeats else np.zeros(0, dtype=bool)
    return Beats(times_s, is_downbeat, MIDI_SOURCE)


def beat_classes(beats: Beats) -> np.ndarray:
    """int (n_beats,): DOWNBEAT, LAST_BEAT (the next beat is a downbeat) or OTHER_BEAT.

    After the last downbeat no following downbeat is known: there the bar is taken to be as long
    as the bar before it (in beats); with fewer than two downbeats, those beats count as other.
    """
    is_downbeat = np.asarray(beats.is_downbeat, dtype=bool)
    n = len(is_downbeat)
    is_last = np.zeros(n, dtype=bool)
    is_last[:-1] = is_downbeat[1:]
    bar_starts = np.flatnonzero(is_downbeat)
    if len(bar_starts) >= 2:
        last_start = bar_starts[-1]
        beats_per_bar = last_start - bar_starts[-2]
        after = np.arange(last_start + 1, n)
        is_last[after] = (after - last_start) % beats_per_bar == beats_per_bar - 1
    classes = np.full(n, OTHER_BEAT, dtype=np.int64)
    classes[is_last] = LAST_BEAT
    classes[is_downbeat] = DOWNBEAT
    return classes


def metric_features(beats: Beats, n_frames: int, fps: float = 30.0) -> np.ndarray:
    """float32 (3, n_frames) one-hot metric class of frame k, at time k / fps seconds.

    The class is that of the last beat at or before the frame (see :func:`beat_classes`); frames
    before the first beat are "other".
    """
    frame_times_s = np.arange(n_frames) / fps
    current_beat = np.searchsorted(beats.times_s, frame_times_s, side="right") - 1
    classes = np.append(beat_classes(beats), OTHER_BEAT)  # index -1: before the first beat
    features = np.zeros((N_METRIC_CLASSES, n_frames), dtype=np.float32)
    features[classes[current_beat], np.arange(n_frames)] = 1.0
    return features
