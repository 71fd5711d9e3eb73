"""Where live notes come from besides the page: a MIDI file played in real time and a server-side
MIDI input port (python-rtmidi through mido).

The page's own sources (the on-screen piano, the computer keyboard, a Web MIDI keyboard plugged
into the computer that runs the browser) send their notes over the page's WebSocket.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from m2p_eval.model.midi_port import pending_notes
from m2p_eval.music.midi import read_midi


class FileSource:
    """A MIDI file's notes as events (time_s, kind, pitch, velocity), fed by the session at
    their own times: every tick first takes the events due, so a note sounds in exactly the
    frame the file puts it in (as ``generate --online`` feeds them)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        performance = read_midi(self.path)
        events: list[tuple[float, int, int, int]] = []  # (time, 0 = off before 1 = on, ...)
        for onset, offset, pitch, velocity in np.asarray(performance.notes):
            if offset <= onset:
                continue  # sounds for no frame, offline too
            events.append((float(onset), 1, int(pitch), int(velocity)))
            events.append((float(offset), 0, int(pitch), 0))
        events.sort()
        self.events = events
        self.end_s = max((e[0] for e in events), default=0.0)
        self._next = 0

    def restart(self) -> None:
        self._next = 0

    def due(self, now_s: float) -> list[tuple[float, str, int, int]]:
        """The events before ``now_s`` not yet taken: (time_s, "on"/"off", pitch, velocity)."""
        out = []
        while self._next < len(self.events) and self.events[self._next][0] < now_s:
            time_s, kind, pitch, velocity = self.events[self._next]
            out.append((time_s, "on" if kind else "off", pitch, velocity))
            self._next += 1
        return out

    @property
    def finished(self) -> bool:
        return self._next >= len(self.events)


def read_port(port, session, stop: threading.Event) -> None:
    """Feed a mido input port's note messages to ``session`` until ``stop`` is set."""
    while not stop.is_set():
        for kind, pitch, velocity in pending_notes(port):
            session.note(kind, pitch, velocity, source="port")
        stop.wait(0.001)
