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
``POST /restart`` starts again from frame 0.
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np
from flask import Flask, Response, jsonify, render_template, request
from flask_sock import Sock
from simple_websocket import ConnectionClosed

from m2p_eval.live.recording import save_session
from m2p_eval.live.session import LiveSession, expand
from m2p_eval.pose.joints import JOINT_NAMES, LIMBS
from m2p_eval.stimuli.drawing import SkeletonStyle, default_background, keyboard_keys

SAMPLE_RATE = 44100
SAMPLE_S = 1.6  # seconds of each rendered note (its release is in the page)
SAMPLE_GAIN = (
    12.0  # one note peaks at about 0.3 of full scale (the clips' mix peaks at 0.03 a note)
)


def create_app(
    session: LiveSession,
    out_dir: str | Path,
    checkpoint_name: str,
    sources: dict | None = None,
    width: int = 720,
    height: int = 480,
) -> Flask:
    """The live page's Flask app over ``session``; saved sessions go to ``out_dir``."""
    app = Flask(__name__)
    app.config["SOCK_SERVER_OPTIONS"] = {"ping_interval": 10}  # a page gone quiet is let go
    sock = Sock(app)
    out_dir = Path(out_dir)
    samples: dict[int, bytes] = {}
    samples_lock = threading.Lock()
    background = _png(default_background(width, height))
    style = SkeletonStyle()
    sources = sources or {}
    file_started = threading.Event()
    save_lock = threading.Lock()

    @app.get("/")
    def page():
        return render_template("live.html", checkpoint=checkpoint_name)

    @app.get("/config.json")
    def config():
        settings = session.checkpoint.settings
        metronome = session.metronome
        return jsonify(
            {
                "fps": session.fps,
                "width": width,
                "height": height,
                "delay_frames": session.delay_frames,
                "delay_s": session.delay_s,
                "tau_frames": session.checkpoint.config.window_half,
                "smoothing_frames": settings.smoothing_frames,
                "joints": list(JOINT_NAMES),
                "limbs": [list(limb) for limb in LIMBS],
                "style": asdict(style),
                "joint_colors": [style.joint_color(j) for j in range(len(JOINT_NAMES))],
                "keys": keyboard_keys(width, height),
                "metronome": None
                if metronome is None
                else {"bpm": metronome.bpm, "beats_per_bar": metronome.beats_per_bar},
                "uses_beats": session.checkpoint.config.use_beats,
                "checkpoint": checkpoint_name,
                "sources": sources,
            }
        )

    @app.get("/background.png")
    def background_png():
        return Response(background, mimetype="image/png")

    @app.get("/sample/<int:pitch>.wav")
    def sample(pitch: int):
        if not 21 <= pitch <= 108:
            return Response("a piano key is MIDI 21-108", status=404)
        with samples_lock:
            if pitch not in samples:
                samples[pitch] = _note_wav(pitch)
        response = Response(samples[pitch], mimetype="audio/wav")
        response.headers["Cache-Control"] = "max-age=86400"
        return response

    @app.get("/notes.json")
    def notes():
        played = session.played_notes()
        return jsonify(
            {
                "events": [asdict(e) for e in list(session.notes)],
                "notes": played.tolist(),
                "frames": len(session.normalized),
                "now": session.now(),
            }
        )

    @app.post("/save")
    def save():
        with save_lock:  # one save at a time: takes.csv is read, then written
            paths = save_session(session, out_dir, checkpoint_name)
        return jsonify({key: str(path) for key, path in paths.items()})

    @app.post("/restart")
    def restart():
        session.restart()
        return jsonify({"ok": True})

    @sock.route("/ws")
    def stream(ws):
        _no_delay(ws)
        first = _whole(request.args.get("from"), 0)
        epoch = _whole(request.args.get("epoch"), None)
        if session.file is not None and not file_started.is_set():
            file_started.set()  # the file plays from the first visit, so nobody misses its start
            session.restart()
            first = 0
        watcher = session.subscribe(first, epoch)
        closed = threading.Event()
        held: dict[int, int] = {}  # pitch -> notes this page holds down

        def read() -> None:
            try:
                while not closed.is_set():
                    data = ws.receive()
                    if data is None:
                        break
                    _handle(session, watcher, data, held)
            except ConnectionClosed:
                pass
            finally:
                closed.set()
                watcher.put(None)

        reader = threading.Thread(target=read, name="live-reader", daemon=True)
        reader.start()
        try:
            while not closed.is_set():
                message = watcher.get()
                if message is None:
                    break
                batch = expand(message)
                while not watcher.empty() and len(batch) < 64:
                    extra = watcher.get_nowait()
                    if extra is None:
                        closed.set()
                        break
                    batch += expand(extra)
                ws.send(json.dumps(batch))
        finally:
            closed.set()
            session.unsubscribe(watcher)
            for pitch, count in held.items():  # keys still down when the page went away
                for _ in range(count):
                    session.note("off", pitch, 0, source="page (disconnected)")

    return app


def _whole(text: str | None, default: int | None) -> int | None:
    """A query parameter as a whole number >= 0, else ``default``."""
    try:
        return max(0, int(text)) if text is not None else default
    except ValueError:
        return default


def _handle(session: LiveSession, watcher, data: str, held: dict[int, int]) -> None:
    """One message from a page: a note, acknowledged with its session time and frame; the
    pitches the page holds down are counted in ``held``."""
    try:
        message = json.loads(data)
        if not isinstance(message, dict) or message.get("type") != "note":
            return
        source = f"page:{str(message.get('client', ''))[:16]}"
        kind, pitch = str(message["kind"]), int(message["pitch"])
        velocity = int(message.get("velocity", 64))
        if kind == "on" and velocity <= 0:
            kind = "off"  # MIDI's note-on at velocity 0
        if kind == "off" and not held.get(pitch):
            return  # a key this page never pressed (or released already)
        event = session.note(kind, pitch, velocity, source)
    except (ValueError, KeyError, TypeError, OverflowError):
        watcher.put({"type": "error", "text": "a note needs kind on/off and a pitch 0-127"})
        return
    if event.kind == "on":
        held[pitch] = held.get(pitch, 0) + 1
    else:
        held[pitch] -= 1
        if not held[pitch]:
            del held[pitch]
    watcher.put(
        {
            "type": "ack",
            "id": message.get("id"),
            "t": event.time_s,
            "frame": int(event.time_s * session.fps),
            "server_ms": 1000 * event.processing_s,
        }
    )


def _no_delay(ws) -> None:
    """Send each message at once (no Nagle coalescing: it would add up to 40 ms)."""
    sock = getattr(ws, "sock", None)
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


def _png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("could not encode the background as PNG")
    return data.tobytes()


def _note_wav(pitch: int) -> bytes:
    """One note at the clips' fixed velocity, rendered by FluidSynth, as a mono 16-bit WAV."""
    from m2p_eval.stimuli.audio import render_excerpt, wav_bytes

    notes = np.array([[0.0, SAMPLE_S - 0.3, pitch, 64]])
    audio = render_excerpt(
        notes, np.zeros((0, 3)), 0.0, SAMPLE_S, sample_rate=SAMPLE_RATE, fade_s=0.0
    )
    mono = audio.mean(axis=1) * SAMPLE_GAIN
    fade = int(0.2 * SAMPLE_RATE)
    mono[-fade:] *= np.linspace(1.0, 0.0, fade, dtype=np.float32)
    return wav_bytes(mono, SAMPLE_RATE)


class LiveServer:
    """The app under Werkzeug's threaded server in a thread (one process: the session lives in
    memory), with the session's ticker; ``with LiveServer(...) as url:``."""

    def __init__(self, app: Flask, session: LiveSession, host: str = "127.0.0.1", port: int = 0):
        import logging

        from werkzeug.serving import make_server

        logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line a request
        self.session = session
        self.server = make_server(host, port, app, threaded=True)
        self.url = f"http://{host}:{self.server.server_port}"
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
