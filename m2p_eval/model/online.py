"""Online generation: note events in time order in, one pose per frame out, a fixed delay behind.

The network's output for frame ``f`` reads the input up to frame ``f + tau - 1``, and the centred
moving average another ``smoothing_frames // 2`` frames beyond, so the pose of frame ``f`` is
emitted once frame ``f + tau + smoothing_frames // 2 - 1`` has been heard: a delay of
``tau + smoothing_frames // 2`` frames (1.1 s for the paper's tau = 30 and 7-frame smoothing at
30 fps). The piano roll is built with the offline reader's quantisation, so online output equals
offline output up to float rounding.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.offline import to_pixels
from m2p_eval.model.streaming import StreamingNetwork
from m2p_eval.music.piano_roll import frame_index


@dataclass(frozen=True)
class OnlinePose:
    """One emitted frame: its index, normalised coordinates (16,) and pixels (8, 2)."""

    frame: int
    normalized: np.ndarray
    pixels: np.ndarray


def delay_frames(checkpoint: Checkpoint) -> int:
    """How many frames after its own frame a pose is emitted (one more with the authors' edges)."""
    extra = 1 if checkpoint.settings.edge == "authors" else 0
    return checkpoint.config.window_half + checkpoint.settings.smoothing_frames // 2 + extra


class OnlineGenerator:
    """Feed ``note_on`` / ``note_off`` in time order and ``advance`` the clock; poses come out.

    ``metric`` holds the metric features (3, frames) known ahead (from a beat file or the tempo
    map, as a metronome would give them); frames past its end count as no beat information.
    """

    def __init__(self, checkpoint: Checkpoint, metric: np.ndarray | None = None) -> None:
        self.checkpoint = checkpoint
        self.model = checkpoint.model.eval()
        self.settings = checkpoint.settings
        config = checkpoint.config
        self.fps = config.fps
        self.tau = config.window_half
        self.half = self.settings.smoothing_frames // 2
        self.kernel = np.ones(self.settings.smoothing_frames) / self.settings.smoothing_frames
        self.authors_edge = self.settings.edge == "authors"
        if config.use_beats and metric is None:
            raise ValueError("this model uses beat features: pass the metric features")
        self.metric = None if metric is None else np.asarray(metric, np.float32)
        self.roll = np.zeros((config.n_pitches, 1024), dtype=np.float32)
        self._silence = np.zeros(config.n_pitches, np.float32)
        self._no_beat = np.zeros(3, np.float32)
        self.sounding: dict[int, list[int]] = {}  # pitch -> [first frame, overlapping notes held]
        self.complete_frames = 0  # input frames 0 .. complete_frames - 1 are final
        self.raw: list[np.ndarray] = []  # raw output of frames first_raw_frame, ...
        self.first_raw_frame = self.tau if self.authors_edge else 0
        self.next_emit = 0
        self.total_frames: int | None = None  # known once finish() is called
        self.network = StreamingNetwork(self.model)
        self.pushed_frames = 0  # input frames fed to the network
        if not self.authors_edge:  # tau frames of silence before the first frame
            for _ in range(self.tau):
                self._push(self._silence, None if self.network.metric is None else self._no_beat)

    # -- input ---------------------------------------------------------------------------------
    def _frame(self, time_s: float) -> int:
        return frame_index(time_s, self.fps)

    def _ensure(self, frames: int) -> None:
        if frames > self.roll.shape[1]:
            grown = np.zeros((self.roll.shape[0], max(frames, 2 * self.roll.shape[1])), np.float32)
            grown[:, : self.roll.shape[1]] = self.roll
            self.roll = grown

    def note_on(self, pitch: int, time_s: float) -> None:
        """A key goes down; notes of one pitch that overlap (other channels) join into one."""
        if pitch in self.sounding:
            self.sounding[pitch][1] += 1
        else:
            self.sounding[pitch] = [self._frame(time_s), 1]

    def note_off(self, pitch: int, time_s: float) -> None:
        """A key comes up; the pitch stops sounding when its last overlapping note ends."""
        held = self.sounding.get(pitch)
        if held is None:
            return  # a note-off with no sounding note is ignored
        held[1] -= 1
        if held[1] == 0:
            self._close(pitch, self._frame(time_s))

    def _close(self, pitch: int, end_frame: int) -> None:
        start, _ = self.sounding.pop(pitch)
        self._ensure(end_frame)
        self.roll[pitch, start:end_frame] = 1.0

    # -- output --------------------------------------------------------------------------------
    def advance(self, time_s: float) -> list[OnlinePose]:
        """Everything before ``time_s`` has been heard: emit the poses that are now determined."""
        frames = self._frame(time_s)
        if frames <= self.complete_frames:
            return []
        self._ensure(frames + self.tau)
        for pitch, (start, _) in self.sounding.items():
            self.roll[pitch, start:frames] = 1.0
        self.complete_frames = frames
        # With the authors' edges the last tau frames hold the mean pose, so a frame is generated
        # only once a later frame shows that it is not among them: hold one input frame back.
        self._push_columns(frames - 1 if self.authors_edge else frames)
        return self._emit()

    def finish(self, end_s: float) -> list[OnlinePose]:
        """The performance ends at ``end_s``: emit every remaining frame (as offline would)."""
        for pitch in list(self.sounding):
            self._close(pitch, self._frame(end_s))
        n = self._frame(end_s)
        self.total_frames = n
        self._ensure(n + self.tau)
        self.roll[:, n:] = 0.0
        self.complete_frames = max(self.complete_frames, n)
        if self.authors_edge:
            self._push_columns(n - 1)  # the authors' last window ends one frame short
        else:
            self._push_columns(n)
            for _ in range(self.tau - 1):  # silence after the last frame
                self._push(self._silence, None if self.network.metric is None else self._no_beat)
        return self._emit()

    def _push_columns(self, stop: int) -> None:
        """Feed input frames up to ``stop`` (exclusive) to the network, keeping the raw poses."""
        while self.pushed_frames < stop:
            k = self.pushed_frames
            metric = None
            if self.network.metric is not None:
                metric = np.zeros(3, np.float32)
                if self.metric is not None and k < self.metric.shape[1]:
                    metric = self.metric[:, k]
            self._push(self.roll[:, k], metric)
            self.pushed_frames += 1

    def _push(self, roll_column: np.ndarray, metric_column: np.ndarray | None) -> None:
        raw = self.network.push(roll_column, metric_column)
        if raw is not None:
            self.raw.append(raw.astype(np.float32))

    def _raw_at(self, frame: int) -> np.ndarray | None:
        """Raw output of a frame as the smoothing sees it; None while not yet known."""
        index = frame - self.first_raw_frame
        n = self.total_frames
        if self.authors_edge:
            # the authors' np.convolve(..., "same") sees zeros outside the generated frames
            if index < 0 or (n is not None and frame > n - self.tau - 1):
                return np.zeros(2 * self.checkpoint.config.n_joints, np.float32)
            return self.raw[index] if index < len(self.raw) else None
        if 0 <= index < len(self.raw):
            return self.raw[index]
        last_raw = self.first_raw_frame + len(self.raw) - 1
        if index < 0:
            return self.raw[0] if self.raw else None
        if n is not None and frame > last_raw and self.raw:
            return self.raw[-1]
        return None

    def _emit(self) -> list[OnlinePose]:
        out = []
        n = self.total_frames
        while n is None or self.next_emit < n:
            f = self.next_emit
            if self.authors_edge and (f < self.tau or (n is not None and f >= n - self.tau)):
                pose = np.zeros(2 * self.checkpoint.config.n_joints, np.float32)
            else:
                rows = [self._raw_at(g) for g in range(f - self.half, f + self.half + 1)]
                if any(r is None for r in rows):
                    break
                pose = (np.stack(rows).astype(np.float64) * self.kernel[:, None]).sum(0)
                pose = pose.astype(np.float32)
            pixels = to_pixels(
                pose[None], self.checkpoint.normalization, self.settings.truncate_pixels
            )
            out.append(OnlinePose(f, pose, pixels[0]))
            self.next_emit += 1
        return out


def stream_notes(
    generator: OnlineGenerator,
    notes: np.ndarray,
    end_s: float | None = None,
    clock: Callable[[float], None] | None = None,
) -> Iterator[OnlinePose]:
    """Play a note list (onset_s, offset_s, pitch, ...) into the generator in time order.

    ``clock(t)`` is called before the events at time ``t`` are fed (a real-time player sleeps
    there); poses are yielded as soon as they are determined.
    """
    events: list[tuple[float, int, int]] = []  # (time, 0 = off before 1 = on, pitch)
    for onset, offset, pitch, *_ in np.asarray(notes):
        if offset <= onset:
            continue  # sounds for no frame, offline too
        events.append((float(onset), 1, int(pitch)))
        events.append((float(offset), 0, int(pitch)))
    events.sort()
    if end_s is None:
        end_s = max((e[0] for e in events), default=0.0)
    for time_s, kind, pitch in events:
        if time_s >= end_s:
            break  # notes still sounding are closed at end_s by finish()
        if clock is not None:
            clock(time_s)
        yield from generator.advance(time_s)
        if kind:
            generator.note_on(pitch, time_s)
        else:
            generator.note_off(pitch, time_s)
    if clock is not None:
        clock(end_s)
    yield from generator.finish(end_s)


def collect(poses: Iterable[OnlinePose]) -> tuple[np.ndarray, np.ndarray]:
    """All emitted poses as arrays (normalised (n, 16), pixels (n, 8, 2)), checking the order."""
    items = list(poses)
    for i, pose in enumerate(items):
        if pose.frame != i:
            raise RuntimeError(f"online generation emitted frame {pose.frame} in place {i}")
    if not items:
        return np.zeros((0, 16), np.float32), np.zeros((0, 8, 2), np.float32)
    return np.stack([p.normalized for p in items]), np.stack([p.pixels for p in items])
