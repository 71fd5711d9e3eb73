"""The live page is its user's alone, tested against a real server on 127.0.0.1 without a
browser: a wrong Host (DNS rebinding) and another origin's POST or WebSocket are refused, a
message too big and a flood (the script tests/live/flood.py, in its own process) close the
socket while the server keeps answering, sockets are capped, a replay is capped and only from
a requested frame, the history is bounded; and the headers agree with the survey's."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import requests
from flask import Flask, Response
from simple_websocket import Client, ConnectionClosed

from m2p_eval.live import guard
from m2p_eval.live.limits import LiveLimits, TokenBucket
from m2p_eval.live.server import LiveServer, create_app
from m2p_eval.live.session import LiveSession
from tests.live.helpers import small_checkpoint

ROOT = Path(__file__).resolve().parents[2]
EVIL = "http://attacker.example:8000"


def serve(tmp_path, **limits):
    session = LiveSession(small_checkpoint(), limits=LiveLimits(**limits))
    app = create_app(session, tmp_path / "sessions", "small.pt")
    return session, LiveServer(app, session)


def raw(url: str, request: str, whole: bool = True) -> bytes:
    """``request`` sent as it is to the server of ``url``; the answer's bytes (until the
    server closes, or the first that come when not ``whole``)."""
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=5) as connection:
        connection.sendall(request.encode())
        answer = connection.recv(65536)
        while whole and (chunk := connection.recv(65536)):
            answer += chunk
    return answer


def upgrade(url: str, origin: str) -> str:
    """A WebSocket upgrade of ``/ws?from=0`` for the host of ``url``, with the ``origin`` line."""
    return (
        f"GET /ws?from=0 HTTP/1.1\r\nHost: {url.removeprefix('http://')}\r\n"
        "Upgrade: websocket\r\nConnection: Upgrade\r\n"
        "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
        f"{origin}\r\n"
    )


def ws_url(url: str, query: str = "?from=0") -> str:
    return url.replace("http://", "ws://") + "/ws" + query


def test_a_request_for_another_host_is_refused(tmp_path):
    """DNS rebinding: a page of attacker.example resolved to 127.0.0.1 sends its own Host."""
    _, server = serve(tmp_path)
    with server as url:
        port = url.rsplit(":", 1)[1]
        close = "Connection: close\r\n\r\n"
        wrong = raw(url, f"GET /notes.json HTTP/1.1\r\nHost: attacker.example:{port}\r\n{close}")
        other_port = raw(url, f"GET /notes.json HTTP/1.1\r\nHost: 127.0.0.1:1\r\n{close}")
        rebound = f"http://attacker.example:{port}"
        upgrade_answer = raw(url, upgrade(rebound, f"Origin: {rebound}\r\n"))
        own = raw(url, f"GET /notes.json HTTP/1.1\r\nHost: localhost:{port}\r\n{close}")
    for answer in (wrong, other_port, upgrade_answer):
        assert answer.startswith(b"HTTP/1.1 400") and b"address it was started on" in answer
        assert b'"events"' not in answer
    assert own.startswith(b"HTTP/1.1 200") and b'"events"' in own


def test_a_post_from_another_origin_is_refused(tmp_path):
    session, server = serve(tmp_path)
    with server as url:
        for origin in (EVIL, "null", None):
            headers = {} if origin is None else {"Origin": origin}
            for path in ("/save", "/restart"):
                answer = requests.post(url + path, headers=headers, timeout=5)
                assert answer.status_code == 403 and "only the live page" in answer.text
        assert session.epoch == 0 and not (tmp_path / "sessions").exists()
        assert requests.post(url + "/restart", headers={"Origin": url}, timeout=5).ok
        assert requests.post(url + "/save", headers={"Origin": url}, timeout=5).ok
    assert session.epoch == 1 and (tmp_path / "sessions" / "takes.csv").exists()


def test_a_websocket_from_another_origin_is_refused(tmp_path):
    session, server = serve(tmp_path)
    with server as url:
        for origin in (f"Origin: {EVIL}\r\n", "Origin: null\r\n", ""):
            answer = raw(url, upgrade(url, origin))
            assert answer.startswith(b"HTTP/1.1 403") and b"only the live page" in answer
        accepted = raw(url, upgrade(url, f"Origin: {url}\r\n"), whole=False)
        assert accepted.startswith(b"HTTP/1.1 101")
        ws = Client.connect(ws_url(url), headers={"Origin": url})
        assert json.loads(ws.receive(timeout=5))[0]["type"] == "hello"
        ws.close()
    assert not session.notes


def test_the_live_pages_headers_and_no_version(tmp_path):
    _, server = serve(tmp_path)
    with server as url:
        answers = [requests.get(url + path, timeout=5) for path in ("/", "/config.json")]
        answers.append(requests.post(url + "/save", timeout=5))  # a refusal has them too
        head = raw(url, "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
    for answer in answers:
        assert answer.headers["Server"] == "m2p-eval"
        assert answer.headers["Permissions-Policy"] == guard.PERMISSIONS_POLICY
        assert "midi=(self)" in answer.headers["Permissions-Policy"]
        csp = answer.headers["Content-Security-Policy"]
        assert f"connect-src 'self' {url.replace('http', 'ws')};" in csp
        for name, value in guard.SAME_AS_SURVEY.items():
            assert answer.headers[name] == value
        assert "Strict-Transport-Security" not in answer.headers  # plain HTTP
    assert b"Werkzeug" not in head and b"Python" not in head


def test_the_headers_agree_with_the_surveys():
    from m2p_eval.survey import web

    app = Flask(__name__)
    with app.test_request_context("/", base_url="https://localhost"):
        survey = web._headers(Response())
    for name, value in guard.SAME_AS_SURVEY.items():
        assert survey.headers[name] == value
    assert guard.HSTS == web.HSTS == survey.headers["Strict-Transport-Security"]

    def directives(policy: str, sep: str) -> dict[str, str]:
        return dict(d.strip().partition(" " if sep == ";" else "=")[::2] for d in policy.split(sep))

    ours, theirs = (
        directives(guard.PERMISSIONS_POLICY, ","),
        directives(web.PERMISSIONS_POLICY, ","),
    )
    assert ours == {**theirs, "midi": "(self)"}  # Web MIDI, the one difference
    ours, theirs = directives(guard.CSP, ";"), directives(web.CSP, ";")
    assert ours == {**theirs, "connect-src": "'self' {ws}"}  # the page's WebSocket


def close_of(ws: Client, seconds: float = 5.0) -> tuple[int | None, str | None]:
    """Read ``ws`` until the server closes it; its close code and reason."""
    deadline = time.monotonic() + seconds
    try:
        while ws.connected and time.monotonic() < deadline:
            ws.receive(timeout=0.2)
    except ConnectionClosed:
        pass
    return ws.close_reason, ws.close_message


def flood(url: str, *options: str) -> list[dict]:
    """The flood script in its own process; what it reports."""
    done = subprocess.run(
        [sys.executable, "-m", "tests.live.flood", ws_url(url), *options],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout)


def test_a_message_too_big_closes_the_socket(tmp_path):
    session, server = serve(tmp_path)
    with server as url:
        (one,) = flood(url, "--bytes", str(64 * 1024 * 1024))  # 64 MB, cut off at 4 KB
        assert requests.get(url + "/config.json", timeout=5).ok
    assert one["code"] == 1009 and one["seconds"] < 10
    assert not session.notes  # the message was never read whole


def test_a_flood_is_limited_and_the_server_keeps_answering(tmp_path):
    session, server = serve(tmp_path, messages_per_s=100.0, burst=200)
    latencies: list[float] = []
    with server as url:
        stop = threading.Event()

        def watch() -> None:
            while not stop.is_set():
                started = time.perf_counter()
                requests.get(url + "/config.json", timeout=5).raise_for_status()
                latencies.append(time.perf_counter() - started)
                time.sleep(0.05)

        watcher = threading.Thread(target=watch)
        watcher.start()
        started = time.perf_counter()
        try:
            report = flood(url, "--sockets", "3", "--messages", "20000")
        finally:
            stop.set()
            watcher.join()
        elapsed = time.perf_counter() - started
    for one in report:
        assert one["code"] == 1008 and "too many messages" in one["reason"]
        assert one["sent"] < 40000  # cut off, not every message taken
    # each socket: its burst and the rate while it lasted, no more
    allowed = sum(205 + 100 * one["seconds"] for one in report)
    assert 3 * 200 <= len(session.notes) <= allowed
    assert latencies and max(latencies) < 1.0, (max(latencies), elapsed)


def test_sockets_are_capped(tmp_path):
    _, server = serve(tmp_path, max_sockets=4)
    with server as url:
        threads_before = threading.active_count()
        held = []
        for _ in range(4):  # each counted once its hello comes (the handshake comes first)
            held.append(Client.connect(ws_url(url), headers={"Origin": url}))
            assert json.loads(held[-1].receive(timeout=5))[0]["type"] == "hello"
        turned_away = [raw(url, upgrade(url, f"Origin: {url}\r\n")) for _ in range(20)]
        threads = threading.active_count() - threads_before
        held.pop().close()
        deadline = time.monotonic() + 5
        while not raw(url, upgrade(url, f"Origin: {url}\r\n"), whole=False).startswith(
            b"HTTP/1.1 101"
        ):  # the server lets the closed socket go, and a page may join again
            assert time.monotonic() < deadline, "a closed socket still counted after 5 s"
            time.sleep(0.1)
        for ws in held:
            ws.close()
    for answer in turned_away:
        assert answer.startswith(b"HTTP/1.1 503") and b"at most 4 pages at once" in answer
    assert threads < 30  # none kept for the turned away (each held socket: 2 threads a side)


@pytest.mark.slow  # waits for 40 poses made in real time
def test_a_replay_only_from_a_requested_frame_and_capped(tmp_path):
    session, server = serve(tmp_path, max_replay_frames=20)
    with server as url:
        while session.frames_made < 40:  # 1.3 s of poses
            time.sleep(0.05)
        received = {}
        for query in ("", "?from=0", "?from=30"):
            ws = Client.connect(ws_url(url, query), headers={"Origin": url})
            messages = json.loads(ws.receive(timeout=5))
            while len(messages) < 2:
                messages += json.loads(ws.receive(timeout=5))
            ws.close()
            received[query] = messages
    for query, messages in received.items():
        hello, first = messages[0], messages[1]
        assert hello["type"] == "hello" and first["type"] == "poses"
        frames = [p["frame"] for p in first["poses"]]
        if query == "":  # no replay: the live poses, from the first one made after joining
            assert frames[0] >= hello["frames"]
        elif query == "?from=0":  # the latest 20 only
            assert frames[0] == hello["frames"] - 20 and len(frames) == 20
        else:
            assert frames[0] == 30


def test_the_token_bucket():
    now = [0.0]
    bucket = TokenBucket(10.0, 3, clock=lambda: now[0])
    assert [bucket.take() for _ in range(4)] == [True, True, True, False]
    now[0] = 0.25  # 2.5 tokens
    assert [bucket.take() for _ in range(3)] == [True, True, False]
    now[0] = 100.0
    assert sum(bucket.take() for _ in range(10)) == 3  # no more than the burst
