"""What the live page's views share, one typed object an app (``app.extensions``)."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

from flask import current_app

from m2p_eval.live.limits import LiveLimits
from m2p_eval.live.session import LiveSession
from m2p_eval.stimuli.drawing import SkeletonStyle

EXTENSION = "m2p_eval.live"


@dataclass
class LiveAppState:
    """The session, where its takes are saved, and the page's drawing and sound.

    ``width`` x ``height`` is the picture in px; ``background_png`` the still under the skeleton;
    ``keys`` where its keys are (:func:`~m2p_eval.stimuli.drawing.keyboard_keys`' dicts, with
    their ``points``; empty: a picture whose keys are not known, where none can light);
    ``samples`` the note samples (WAV bytes by MIDI pitch) rendered so far; ``file_started`` is
    set once a file source has been restarted for its first visitor; ``allowed_hosts`` the
    ``Host`` values answered (see :mod:`~m2p_eval.live.guard`; the server's address once bound);
    ``sockets`` counts the pages connected, at most ``limits.max_sockets``.
    """

    session: LiveSession
    out_dir: Path
    checkpoint_name: str
    sources: dict
    width: int
    height: int
    background_png: bytes
    keys: list[dict] = field(default_factory=list)
    style: SkeletonStyle = field(default_factory=SkeletonStyle)
    samples: dict[int, bytes] = field(default_factory=dict)
    samples_lock: threading.Lock = field(default_factory=threading.Lock)
    save_lock: threading.Lock = field(default_factory=threading.Lock)
    file_started: threading.Event = field(default_factory=threading.Event)
    limits: LiveLimits = field(default_factory=LiveLimits)
    allowed_hosts: frozenset[str] = frozenset({"localhost:*"})
    sockets: threading.Semaphore = field(init=False)

    def __post_init__(self) -> None:
        self.sockets = threading.BoundedSemaphore(self.limits.max_sockets)


def app_state() -> LiveAppState:
    """The state of the app handling the current request."""
    return current_app.extensions[EXTENSION]
