"""The live page's WebSocket, ``/ws?from=FRAME&epoch=N``: notes in, poses, beats and notes out
(the messages are listed in :mod:`m2p_eval.live.server`).

A page is sent the poses from ``FRAME`` on (the latest ``max_replay_frames`` at most; none
without ``from``). Past the caps of :class:`~m2p_eval.live.limits.LiveLimits`: a socket is
refused before its handshake (503, with a sentence) while ``max_sockets`` pages are connected,
and closed with a code and reason for messages faster than ``messages_per_s`` beyond a
``burst`` (1008) or one over ``max_message_bytes`` (1009).
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading

from flask import Blueprint, Response, g, request
from flask_sock import Sock
from simple_websocket import ConnectionClosed

from m2p_eval.live.app_state import app_state
from m2p_eval.live.limits import CLOSE_POLICY, TokenBucket
from m2p_eval.live.session import LiveSession, expand

bp = Blueprint("stream", __name__)
sock = Sock()  # its routes go on the blueprint; the app reads SOCK_SERVER_OPTIONS


@bp.before_request
def _take_a_place() -> Response | None:
    """A place for one more socket, or 503 (before the handshake: no thread is kept)."""
    state = app_state()
    if not state.sockets.acquire(blocking=False):
        sentence = f"at most {state.limits.max_sockets} pages at once; close one and reload\n"
        refusal = Response(sentence, status=503, mimetype="text/plain")
        refusal.headers["Retry-After"] = "5"
        return refusal
    g.live_socket = True
    return None


@bp.teardown_request
def _give_back(_error: BaseException | None) -> None:
    if g.pop("live_socket", False):  # however the socket ended, or its handshake failed
        app_state().sockets.release()


@sock.route("/ws", bp=bp)
def stream(ws):
    """One page's socket: its notes in (at the limited rate), the session's messages out."""
    state = app_state()
    session, file_started, limits = state.session, state.file_started, state.limits
    _no_delay(ws)
    first = _whole(request.args.get("from"), None)
    epoch = _whole(request.args.get("epoch"), None)
    if session.file is not None and not file_started.is_set():
        file_started.set()  # the file plays from the first visit, so nobody misses its start
        session.restart()
        first = 0
    watcher = session.subscribe(first, epoch)
    closed = threading.Event()
    held: dict[int, int] = {}  # pitch -> notes this page holds down
    bucket = TokenBucket(limits.messages_per_s, limits.burst)
    ending: list[tuple[int, str]] = []  # the close code and reason, when the server ends it

    def read() -> None:
        try:
            while not closed.is_set():
                data = ws.receive()
                if data is None:
                    break
                if not bucket.take():
                    rate = f"{limits.messages_per_s:g}"
                    ending.append((CLOSE_POLICY, f"too many messages: at most {rate} a second"))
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
        if ending:  # sent from this thread, the only one that sends
            with contextlib.suppress(ConnectionClosed, OSError):
                ws.close(*ending[0])
        for pitch, count in held.items():  # keys still down when the page went away
            for _ in range(count):
                session.note("off", pitch, 0, source="page (disconnected)")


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
        note_id = message.get("id")
        if not isinstance(note_id, int | str) or len(str(note_id)) > 32:
            note_id = None  # echoed back as it came: a number or a short text only
        kind, pitch = str(message["kind"]), int(message["pitch"])
        velocity = int(message.get("velocity", 64))
        if kind == "on" and velocity <= 0:
            kind = "off"  # MIDI's note-on at velocity 0
        if kind == "off" and not held.get(pitch):
            return  # a key this page never pressed (or released already)
        event = session.note(kind, pitch, velocity, source)
    except (ValueError, KeyError, TypeError, OverflowError, RecursionError):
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
            "id": note_id,
            "t": event.time_s,
            "frame": int(event.time_s * session.fps),
            "server_ms": 1000 * event.processing_s,
        }
    )


def _no_delay(ws) -> None:
    """Send each message at once (no Nagle coalescing: it would add up to 40 ms)."""
    connection = getattr(ws, "sock", None)
    if connection is not None:
        with contextlib.suppress(OSError):
            connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
