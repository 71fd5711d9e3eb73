"""The live server's routes without a browser, and the ``live`` command's refusals."""

from __future__ import annotations

import io
import json
import socket
import time
import wave

import cv2
import numpy as np
import pytest
from simple_websocket import Client

from m2p_eval.cli import main
from m2p_eval.live.commands import metronome_from
from m2p_eval.live.server import LiveServer, create_app
from m2p_eval.live.session import LiveSession
from m2p_eval.stimuli.drawing import default_background, keyboard_keys
from tests.live.helpers import small_checkpoint


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    session = LiveSession(small_checkpoint())
    app = create_app(session, tmp_path_factory.mktemp("sessions"), "small.pt")
    return app.test_client()


def test_the_page_and_what_it_draws_with(client):
    page = client.get("/")
    assert page.status_code == 200 and b"live.js" in page.data and b"small.pt" in page.data
    config = client.get("/config.json").get_json()
    assert config["fps"] == 30.0 and config["delay_frames"] == 13
    assert config["delay_s"] == pytest.approx(13 / 30)
    assert config["keys"] == keyboard_keys(720, 480) and config["metronome"] is None
    assert client.get("/background.png").data[:4] == b"\x89PNG"


def test_the_keys_are_where_the_background_draws_them():
    image = default_background()
    keys = keyboard_keys()
    assert sorted(k["pitch"] for k in keys) == list(range(36, 84))
    for key in keys:
        x = (key["x0"] + key["x1"]) // 2
        y = (key["y0"] + key["y1"]) // 2 if key["black"] else key["y1"] - 5
        shade = image[y, x].mean()
        assert shade < 60 if key["black"] else shade > 200, key


def test_a_note_sample_is_the_soundfonts_piano_at_its_pitch(client):
    response = client.get("/sample/69.wav")
    assert response.status_code == 200 and response.mimetype == "audio/wav"
    with wave.open(io.BytesIO(response.data)) as reader:
        rate = reader.getframerate()
        audio = np.frombuffer(reader.readframes(reader.getnframes()), "<i2").astype(float)
    assert reader.getnchannels() == 1 and 0.1 < np.abs(audio).max() / 32767 < 1.0
    spectrum = np.abs(np.fft.rfft(audio[: rate // 2] * np.hanning(rate // 2)))
    peak_hz = np.argmax(spectrum) * rate / (rate // 2)
    assert peak_hz == pytest.approx(440.0, rel=0.03)  # A4
    assert client.get("/sample/10.wav").status_code == 404


def test_the_metronome_options():
    assert metronome_from(None, "4/4") is None
    three = metronome_from(90, "3/4")
    assert (three.bpm, three.beats_per_bar) == (90.0, 3)
    assert metronome_from(60, "6/8").beats_per_bar == 2  # dotted quarters


@pytest.mark.parametrize(
    ("options", "said"),
    [
        (["--tempo", "500"], "--tempo 500: expected 20-300 beats a minute."),
        (["--tempo", "90", "--metre", "three"], "--metre 'three': expected beats/unit"),
        (["--smoothing", "4"], "--smoothing 4: expected a positive odd number of frames."),
        (["--port", "Nowhere"], "MIDI"),
        (["--background", "nowhere.png"], "--background nowhere.png does not exist"),
        (["--keyboard", "1,2 3,4 5,6 7,8"], "--keyboard says where a background's keys are"),
        (["--background", "STILL", "--keyboard", "1,2 3,4"], "expected four corners x,y"),
        (["--background", "STILL", "--keyboard", "0,0 100,0 200,0 300,0"], "a convex shape"),
        (["--background", "STILL", "--keyboard", "0,0 60,40 60,0 0,40"], "in order round it"),
        (
            ["--background", "STILL", "--keyboard", "0,40 60,40 60,20 0,20", "--keys", "22-60"],
            "--keys 22-60: expected a range from a white key to a white key",
        ),
        (
            ["--background", "STILL", "--keyboard", "0,40 60,40 60,20 0,20", "--keys", "9"],
            "--keys '9'",
        ),
    ],
)
def test_bad_options_are_one_sentence(tmp_path, capsys, options, said):
    small_checkpoint().save(tmp_path / "small.pt")
    cv2.imwrite(str(tmp_path / "still.png"), np.zeros((48, 64, 3), np.uint8))
    options = [str(tmp_path / "still.png") if o == "STILL" else o for o in options]
    assert main(["live", str(tmp_path / "small.pt"), *options]) == 2
    error = capsys.readouterr().err
    assert said in error and "Traceback" not in error


def test_a_beat_model_needs_a_metronome(tmp_path, capsys):
    small_checkpoint(use_beats=True).save(tmp_path / "beats.pt")
    assert main(["live", str(tmp_path / "beats.pt")]) == 2
    assert "uses beat features" in capsys.readouterr().err


def test_the_websocket_greets_acknowledges_a_note_and_answers_a_bad_message(tmp_path):
    """Without a browser: /ws says hello, acknowledges a note with its frame, sends poses, and
    answers a note without a pitch with an error."""
    session = LiveSession(small_checkpoint())
    app = create_app(session, tmp_path / "sessions", "small.pt")
    received: list[dict] = []
    with LiveServer(app, session) as url:
        ws = Client.connect(url.replace("http://", "ws://") + "/ws?from=0", headers={"Origin": url})
        try:
            ws.send(
                json.dumps({"type": "note", "kind": "on", "pitch": 60, "velocity": 80, "id": 7})
            )
            ws.send(json.dumps({"type": "note", "kind": "on"}))
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and not {"ack", "error", "poses"} <= {
                m["type"] for m in received
            }:
                data = ws.receive(timeout=0.5)
                if data:
                    received += json.loads(data)
        finally:
            ws.close()
    assert received[0]["type"] == "hello"
    (ack,) = [m for m in received if m["type"] == "ack"]
    assert ack["id"] == 7 and 0 <= ack["t"] * 30.0 - ack["frame"] < 1  # the frame it fell in
    (error,) = [m for m in received if m["type"] == "error"]
    assert "pitch" in error["text"]
    assert any(m["type"] == "poses" for m in received)


def test_a_busy_page_port_names_the_option(tmp_path, capsys):
    """Another program on the page's port: one sentence naming --http-port, exit code 2."""
    small_checkpoint().save(tmp_path / "small.pt")
    with socket.create_server(("127.0.0.1", 0)) as busy:
        port = busy.getsockname()[1]
        code = main(["live", str(tmp_path / "small.pt"), "--http-port", str(port)])
    error = capsys.readouterr().err
    assert code == 2, error
    assert f"--http-port {port}: cannot listen on 127.0.0.1:{port}" in error
    assert "choose another with --http-port" in error and "Traceback" not in error
