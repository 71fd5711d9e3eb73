"""What the live page's views share, one typed object an app (``app.extensions``)."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

from flask import current_app

from m2p_eval.live.session import LiveSession
from m2p_eval.stimuli.drawing import SkeletonStyle

EXTENSION = "m2p_eval.live"


@dataclass
class LiveAppState:
    """The session, where its takes are saved, and the page's drawing and sound.

    ``width`` x ``height`` is the picture in px; ``background_png`` the still under the skeleton;
    ``samples`` the note samples (WAV bytes by MIDI pitch) rendered so far; ``file_started`` is
    set once a file source has been restarted for its first visitor.
    """

    session: LiveSession
    out_dir: Path
    checkpoint_name: str
    sources: dict
    width: int
    height: int
    background_png: bytes
    style: SkeletonStyle = field(default_factory=SkeletonStyle)
    samples: dict[int, bytes] = field(default_factory=dict)
    samples_lock: threading.Lock = field(default_factory=threading.Lock)
    save_lock: threading.Lock = field(default_factory=threading.Lock)
    file_started: threading.Event = field(default_factory=threading.Event)


def app_state() -> LiveAppState:
    """The state of the app handling the current request."""
    return current_app.extensions[EXTENSION]
