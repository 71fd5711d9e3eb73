"""One live session: notes in as they are played, poses out as the model makes them.

Times are seconds on the session's clock (``time.monotonic`` from the session's start). A note
is stamped with the time the server receives it and fed at once to the streaming generator
(:class:`~m2p_eval.model.online.OnlineGenerator`); a ticker thread advances the generator at
every frame boundary, so each pose leaves the moment it is determined: the pose of frame ``f``
(at ``f / fps`` s) is ready at ``(f + delay) / fps`` s, ``delay`` being the model's own delay in
frames (tau + smoothing // 2). The poses made are kept, numbered by their frame, so that a
watcher who reconnects resumes where it was and a recording holds them: the latest
``LiveLimits.max_poses_kept`` poses and ``max_notes_kept`` note events (an hour and more), the
older let go. Watchers subscribe with the first frame they want (a replay of at most
``max_replay_frames``, none without one) and get every later message on a queue of their own.
"""

from __future__ import annotations

import itertools
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from m2p_eval.live.limits import LiveLimits
from m2p_eval.live.sources import FileSource
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.online import OnlineGenerator, delay_frames
from m2p_eval.music.beats import Beats, metric_features

#: How far ahead the metronome's beats are laid out, seconds (a session may run this long).
METRONOME_HORIZON_S = 4 * 3600.0
#: Messages a watcher may leave unread (about 100 s of poses) before it is dropped.
MAX_BACKLOG = 3000
#: Poses a replay message carries at most.
REPLAY_CHUNK = 300
#: Processing times kept (the latest), per note and per frame, for the benchmark.
TIMES_KEPT = 100_000


@dataclass(frozen=True)
class Metronome:
    """A steady beat: ``bpm`` beats a minute, ``beats_per_bar`` to a bar, the first downbeat at
    ``start_s`` (session seconds)."""

    bpm: float
    beats_per_bar: int
    start_s: float = 1.0

    @property
    def period_s(self) -> float:
        return 60.0 / self.bpm

    def beats(self, horizon_s: float = METRONOME_HORIZON_S) -> Beats:
        times = self.start_s + np.arange(0.0, horizon_s, self.period_s)
        downbeats = np.arange(len(times)) % self.beats_per_bar == 0
        return Beats(times, downbeats, f"metronome {self.bpm:g} bpm, {self.beats_per_bar} a bar")


@dataclass
class NoteEvent:
    """A note played: ``kind`` "on" or "off", received at ``time_s`` (session seconds)."""

    kind: str
    pitch: int
    velocity: int
    time_s: float
    source: str
    processing_s: float = 0.0  # the server's time to take it, seconds


@dataclass
class SessionTimes:
    """Server processing, seconds: per note event and per frame (advance + publish)."""

    note_s: deque[float] = field(default_factory=lambda: deque(maxlen=TIMES_KEPT))
    frame_s: deque[float] = field(default_factory=lambda: deque(maxlen=TIMES_KEPT))


class LiveSession:
    """The generator, its clock, what was played and made, and who watches."""

    def __init__(
        self,
        checkpoint: Checkpoint,
        metronome: Metronome | None = None,
        smoothing_frames: int | None = None,
        clock: Callable[[], float] = time.monotonic,
        file: FileSource | None = None,
        limits: LiveLimits | None = None,
    ) -> None:
        settings = checkpoint.settings
        if smoothing_frames is not None:
            settings = replace(settings, smoothing_frames=int(smoothing_frames))
        if settings.edge == "authors":  # their edges need the piece's end, which live never has
            settings = replace(settings, edge="silence")
        checkpoint = replace(checkpoint, settings=settings)
        if checkpoint.config.use_beats and metronome is None:
            raise ValueError(
                "this checkpoint uses beat features, which a free player cannot give ahead; "
                "start a metronome (--tempo BPM --metre N/D) or use a checkpoint without them"
            )
        self.checkpoint = checkpoint
        self.fps = checkpoint.config.fps
        self.delay_frames = delay_frames(checkpoint)
        self.metronome = metronome
        self.beats = metronome.beats() if metronome else None
        metric = None
        if checkpoint.config.use_beats and self.beats is not None:
            n_frames = int(METRONOME_HORIZON_S * self.fps)
            metric = metric_features(self.beats, n_frames, self.fps)
        self._clock = clock
        self._started = clock()
        self._lock = threading.Lock()
        self._metric = metric
        self._generator = OnlineGenerator(checkpoint, metric)
        self.file = file
        self.limits = limits or LiveLimits()
        self._clear_history()
        self.times = SessionTimes()
        self._watchers: list[queue.Queue] = []
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None
        self._next_beat = 0
        self.epoch = 0  # one more at every restart

    def _clear_history(self) -> None:
        """Nothing played or made: the bounded note and pose history, empty."""
        self.notes: deque[NoteEvent] = deque(maxlen=self.limits.max_notes_kept)
        # the kept poses: frame first_kept_frame + k at index k
        self.normalized: deque[np.ndarray] = deque(maxlen=self.limits.max_poses_kept)
        self.pixels: deque[np.ndarray] = deque(maxlen=self.limits.max_poses_kept)
        self.frames_made = 0

    @property
    def first_kept_frame(self) -> int:
        """The frame of the oldest pose kept (0 until the history is full)."""
        return self.frames_made - len(self.normalized)

    # -- the clock -----------------------------------------------------------------------------
    def now(self) -> float:
        """Seconds since the session started."""
        return self._clock() - self._started

    @property
    def delay_s(self) -> float:
        """The model's own delay, seconds: a pose leaves this long after its frame."""
        return self.delay_frames / self.fps

    def ready_s(self, frame: int) -> float:
        """When the pose of ``frame`` is determined, session seconds."""
        return (frame + self.delay_frames) / self.fps

    # -- input ---------------------------------------------------------------------------------
    def note(self, kind: str, pitch: int, velocity: int = 64, source: str = "page") -> NoteEvent:
        """A note-on or note-off, stamped now and fed to the generator; watchers are told."""
        if kind not in ("on", "off"):
            raise ValueError(f"a note is 'on' or 'off', not {kind!r}")
        pitch = int(pitch)
        if not 0 <= pitch <= 127:
            raise ValueError(f"a MIDI pitch is 0-127, not {pitch}")
        velocity = min(max(int(velocity), 0), 127)
        started = time.perf_counter()
        with self._lock:
            event = self._feed(kind, pitch, velocity, self.now(), source)
            event.processing_s = time.perf_counter() - started
            self.times.note_s.append(event.processing_s)
        return event

    def _feed(self, kind: str, pitch: int, velocity: int, time_s: float, source: str) -> NoteEvent:
        """Feed one note event at ``time_s`` (the lock held)."""
        if kind == "on" and velocity > 0:
            event = NoteEvent("on", pitch, velocity, time_s, source)
            self._generator.note_on(pitch, time_s)
        else:
            event = NoteEvent("off", pitch, 0, time_s, source)
            self._generator.note_off(pitch, time_s)
        self.notes.append(event)
        self._publish(
            {
                "type": "note",
                "kind": event.kind,
                "pitch": pitch,
                "velocity": event.velocity,
                "t": time_s,
                "frame": int(time_s * self.fps),
                "source": source,
            }
        )
        return event

    def restart(self) -> None:
        """Start again from frame 0: a fresh generator and clock, nothing played or made; a file
        source plays from its start. Watchers are told to clear."""
        with self._lock:
            self._started = self._clock()
            self._generator = OnlineGenerator(self.checkpoint, self._metric)
            self._clear_history()
            self.times = SessionTimes()
            self._next_beat = 0
            self.epoch += 1
            if self.file is not None:
                self.file.restart()
            self._publish({"type": "reset", "epoch": self.epoch})

    # -- output --------------------------------------------------------------------------------
    def tick(self) -> int:
        """Advance the generator to now and publish what it made; the number of new poses."""
        started = time.perf_counter()
        with self._lock:
            now = self.now()
            made = []
            if self.file is not None:  # the file's notes due, at their own times
                for time_s, kind, pitch, velocity in self.file.due(now):
                    made += self._generator.advance(time_s)  # the clock, then the note
                    self._feed(kind, pitch, velocity, time_s, "file")
            made += self._generator.advance(now)
            messages = []
            for pose in made:
                self.normalized.append(pose.normalized)
                self.pixels.append(pose.pixels)
                self.frames_made = pose.frame + 1
                ready_s = self.ready_s(pose.frame)
                messages.append(_pose_values(pose.frame, pose.normalized, pose.pixels, ready_s))
            if messages:
                self._publish({"type": "poses", "poses": messages, "t": now})
            if self.beats is not None:
                while (
                    self._next_beat < len(self.beats.times_s)
                    and self.beats.times_s[self._next_beat] <= now
                ):
                    k = self._next_beat
                    self._publish(
                        {
                            "type": "beat",
                            "t": float(self.beats.times_s[k]),
                            "downbeat": bool(self.beats.is_downbeat[k]),
                        }
                    )
                    self._next_beat += 1
            if made:
                self.times.frame_s.append((time.perf_counter() - started) / len(made))
        return len(made)

    def start(self) -> None:
        """Run the ticker: one tick at every frame boundary, until :meth:`stop`."""
        if self._ticker is not None:
            return

        def run() -> None:
            while not self._stop.is_set():
                next_frame = math.floor(self.now() * self.fps) + 1
                wait = next_frame / self.fps - self.now()
                if wait > 0 and self._stop.wait(wait):
                    break
                self.tick()

        self._ticker = threading.Thread(target=run, name="live-ticker", daemon=True)
        self._ticker.start()

    def stop(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=2)
        with self._lock:
            for watcher in self._watchers:
                watcher.put(None)

    # -- watchers ------------------------------------------------------------------------------
    def subscribe(self, first_frame: int | None = 0, epoch: int | None = None) -> queue.Queue:
        """A queue of every message from now on: first ``hello`` (the session's epoch, its
        frames so far and the pitches sounding), then a :class:`Replay` of the poses from
        ``first_frame`` (a reconnecting watcher's resume; from 0 when ``epoch`` is not the
        session's, for the session was restarted meanwhile), then the live messages.

        The replay is the latest ``max_replay_frames`` at most, and none when ``first_frame``
        is None (a watcher that asks for no frame gets the live poses only)."""
        watcher: queue.Queue = queue.Queue()
        with self._lock:
            first = self.frames_made if first_frame is None else max(0, int(first_frame))
            if first_frame is not None and epoch is not None and epoch != self.epoch:
                first = 0
            first = max(
                first, self.first_kept_frame, self.frames_made - self.limits.max_replay_frames
            )
            skip = min(first, self.frames_made) - self.first_kept_frame
            watcher.put(
                {
                    "type": "hello",
                    "epoch": self.epoch,
                    "frames": self.frames_made,
                    "sounding": sorted(self._generator.sounding),
                    "t": self.now(),
                }
            )
            # references only: the poses become messages outside the lock
            normalized = list(itertools.islice(self.normalized, skip, None))
            pixels = list(itertools.islice(self.pixels, skip, None))
            watcher.put(Replay(first, normalized, pixels, self))
            if self._stop.is_set():
                watcher.put(None)
            else:
                self._watchers.append(watcher)
        return watcher

    def unsubscribe(self, watcher: queue.Queue) -> None:
        with self._lock:
            if watcher in self._watchers:
                self._watchers.remove(watcher)

    def _publish(self, message: dict) -> None:
        for watcher in list(self._watchers):
            if watcher.qsize() > MAX_BACKLOG:  # a watcher that stopped reading: let it go
                self._watchers.remove(watcher)
                watcher.put(None)
            else:
                watcher.put(message)

    # -- what was played -----------------------------------------------------------------------
    def played_notes(self) -> np.ndarray:
        """The notes played so far as (n, 4) onset_s, offset_s, pitch, velocity, in onset order;
        a note still held ends now."""
        with self._lock:
            events = list(self.notes)
            end_s = self.now()
        return pair_notes(events, end_s)


@dataclass
class Replay:
    """Poses made before a watcher (re)joined, from ``first``; :meth:`messages` turns them into
    ``poses`` messages of at most REPLAY_CHUNK each (outside the session's lock)."""

    first: int
    normalized: list
    pixels: list
    session: LiveSession

    def messages(self) -> list[dict]:
        out = []
        for start in range(0, len(self.normalized), REPLAY_CHUNK):
            frames = range(start, min(start + REPLAY_CHUNK, len(self.normalized)))
            out.append(
                {
                    "type": "poses",
                    "poses": [
                        _pose_values(
                            self.first + k,
                            self.normalized[k],
                            self.pixels[k],
                            self.session.ready_s(self.first + k),
                        )
                        for k in frames
                    ],
                }
            )
        return out


def expand(message) -> list[dict]:
    """A queued message as the dicts it stands for (a :class:`Replay` becomes its chunks)."""
    return message.messages() if isinstance(message, Replay) else [message]


def pair_notes(events: list[NoteEvent], end_s: float) -> np.ndarray:
    """Note-ons matched with their note-offs (first on, first off, per pitch) as (n, 4) onset_s,
    offset_s, pitch, velocity; unmatched note-ons end at ``end_s``."""
    open_notes: dict[int, list[NoteEvent]] = {}
    rows = []
    for event in events:
        if event.kind == "on":
            open_notes.setdefault(event.pitch, []).append(event)
        elif open_notes.get(event.pitch):
            on = open_notes[event.pitch].pop(0)
            rows.append((on.time_s, event.time_s, on.pitch, on.velocity))
    for held in open_notes.values():
        rows += [(on.time_s, end_s, on.pitch, on.velocity) for on in held]
    rows.sort()
    return np.array(rows, dtype=np.float64).reshape(-1, 4)


def merge_overlaps(notes: np.ndarray) -> np.ndarray:
    """Notes of one pitch that overlap (two sources playing it at once) joined into one, as the
    piano roll and the generator hear them: (n, 4) onset_s, offset_s, pitch, velocity."""
    rows: list[list[float]] = []
    last: dict[int, list[float]] = {}
    for onset, offset, pitch, velocity in np.asarray(notes, float).reshape(-1, 4):
        held = last.get(int(pitch))
        if held is not None and onset <= held[1]:
            held[1] = max(held[1], offset)
            continue
        row = [onset, offset, pitch, velocity]
        rows.append(row)
        last[int(pitch)] = row
    return np.array(rows, dtype=np.float64).reshape(-1, 4)


def _pose_values(frame: int, normalized: np.ndarray, pixels: np.ndarray, ready_s: float) -> dict:
    return {
        "frame": int(frame),
        "ready": ready_s,
        "xy": [float(v) for v in np.asarray(pixels, np.float64).reshape(-1)],
        "normalized": [float(v) for v in np.asarray(normalized, np.float64)],
    }
