"""The live page's server: the page, its drawing and sound, a WebSocket for notes and poses, and
the saving of a session.

Routes: ``/`` the page; ``/config.json`` what the page draws with (frame size, the skeleton's
style and limbs, the keys' rectangles, the model's delay, the metronome); ``/background.png``
the still the clips are drawn over; ``/sample/PITCH.wav`` one piano note rendered by FluidSynth
from the SoundFont the clips use (the page plays it on note-on); ``/ws?from=FRAME`` the
WebSocket (flask-sock): the page sends ``{"type": "note", "kind": "on"|"off", "pitch",
"velocity", "id"}`` and gets lists of messages: ``hello``, ``ack`` (a note of its own, with the
session time and frame it was stamped with), ``note`` (every note, whoever played it),
``poses`` (each with its frame, ``ready`` time, pixels ``xy`` and ``normalized``), ``beat`` and
``reset``; ``/notes.json`` what was played; ``POST /save`` writes the session as a take;
``POST /restart`` starts again from frame 0. Every request is checked and every answer gets
the security headers by :mod:`~m2p_eval.live.guard`; the caps are
:class:`~m2p_eval.live.limits.LiveLimits`.

:func:`create_app` is the factory: the HTTP routes are the blueprint of :mod:`~m2p_eval.live.pages`,
the WebSocket that of :mod:`~m2p_eval.live.stream`, and the views share one
:class:`~m2p_eval.live.app_state.LiveAppState`.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import cv2
import numpy as np
from flask import Flask

from m2p_eval.live import guard, pages, stream
from m2p_eval.live.app_state import EXTENSION, LiveAppState
from m2p_eval.live.limits import LiveLimits
from m2p_eval.live.session import LiveSession
from m2p_eval.stimuli.drawing import default_background, keyboard_keys


def create_app(
    session: LiveSession,
    out_dir: str | Path,
    checkpoint_name: str,
    sources: dict | None = None,
    width: int = 720,
    height: int = 480,
    limits: LiveLimits | None = None,
    background: np.ndarray | None = None,
    keys: list[dict] | None = None,
) -> Flask:
    """The live page's Flask app over ``session``; saved sessions go to ``out_dir``; the caps
    of its sockets are ``limits`` (the history's and replay's are the session's own). The
    picture is ``background`` (RGB, ``height`` x ``width``) with its ``keys`` (where they are:
    :func:`~m2p_eval.stimuli.drawing.keyboard_polygons`), else the drawn keyboard of the clips'
    default background and its keys."""
    limits = limits or session.limits
    app = Flask(__name__)
    app.config["SOCK_SERVER_OPTIONS"] = {
        "ping_interval": 10,  # a page gone quiet is let go
        "max_message_size": limits.max_message_bytes,  # closed with 1009 past it
    }
    app.extensions[EXTENSION] = LiveAppState(
        session=session,
        out_dir=Path(out_dir),
        checkpoint_name=checkpoint_name,
        sources=sources or {},
        width=width,
        height=height,
        background_png=_png(
            default_background(width, height) if background is None else background
        ),
        keys=keyboard_keys(width, height) if background is None else list(keys or []),
        limits=limits,
    )
    guard.install(app)
    app.register_blueprint(pages.bp)
    app.register_blueprint(stream.bp)
    return app


def _png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("could not encode the background as PNG")
    return data.tobytes()


class LiveServer:
    """The app under Werkzeug's threaded server in a thread (one process: the session lives in
    memory), with the session's ticker; ``with LiveServer(...) as url:``. A port that cannot be
    listened on (another program's) raises OSError, as a socket does; Werkzeug's own binding
    would print its advice and exit instead."""

    def __init__(self, app: Flask, session: LiveSession, host: str = "127.0.0.1", port: int = 0):
        import logging

        from werkzeug.serving import make_server

        logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line a request
        self.session = session
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        with socket.create_server((host, port), family=family) as listening:
            self.server = make_server(
                host,
                port,
                app,
                threaded=True,
                request_handler=guard.RequestHandler,
                fd=listening.fileno(),
            )  # Werkzeug listens on a duplicate of the socket
        state = app.extensions[EXTENSION]
        state.allowed_hosts = guard.allowed_hosts(host, self.server.port)
        self.url = f"http://{host}:{self.server.port}"
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self) -> str:
        self.session.start()
        self._thread.start()
        return self.url

    def __exit__(self, *exc) -> None:
        self.server.shutdown()  # no new watcher after this
        self.session.stop()
        self._thread.join(timeout=5)
        time.sleep(0)
