"""The live page in Chromium: notes played on its keys (real pointer input) come back as poses
equal to offline generation of the same notes, a dropped connection loses none, the skeleton is
drawn and the keys light, a saved session reads back; a file played in real time equals
``generate --online``."""

from __future__ import annotations

import time

import numpy as np
import pytest
import requests

from m2p_eval.live.server import LiveServer, create_app
from m2p_eval.live.session import LiveSession
from m2p_eval.live.sources import FileSource
from m2p_eval.model.online import OnlineGenerator, collect, stream_notes
from m2p_eval.music.midi import read_midi
from m2p_eval.pose.pose_file import read_pose_csv
from m2p_eval.stimuli.drawing import SkeletonStyle
from tests.helpers import CHROMIUM, CHROMIUM_FLAGS, random_notes, write_notes_midi
from tests.live.helpers import offline, small_checkpoint

pytestmark = pytest.mark.slow


def open_chromium(playwright, width: int = 1366, height: int = 768):
    browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
    page = browser.new_context(viewport={"width": width, "height": height}).new_page()
    return browser, page


def key_point(page, pitch: int) -> tuple[float, float]:
    """Where on the screen the page draws the key of ``pitch`` (a point well inside it)."""
    return page.evaluate(
        """(pitch) => {
            const key = live.config.keys.find((k) => k.pitch === pitch);
            const rect = document.getElementById('view').getBoundingClientRect();
            const sx = rect.width / live.config.width, sy = rect.height / live.config.height;
            const y = key.black ? key.y0 + 0.5 * (key.y1 - key.y0) : key.y1 - 6;
            return [rect.left + sx * (key.x0 + key.x1) / 2, rect.top + sy * y];
        }""",
        pitch,
    )


def wait_live(page) -> None:
    page.wait_for_function("() => live.config && live.socket && live.socket.readyState === 1")


def test_keys_played_on_the_page_come_back_as_offline_generation(tmp_path):
    from playwright.sync_api import sync_playwright

    checkpoint = small_checkpoint()
    session = LiveSession(checkpoint)
    app = create_app(session, tmp_path / "sessions", "small.pt")
    pitches = [60, 64, 67, 72, 61, 66, 55, 70, 62, 48]
    with LiveServer(app, session) as url, sync_playwright() as playwright:
        browser, page = open_chromium(playwright)
        try:
            page.goto(url + "/")
            wait_live(page)
            page.get_by_role("button", name="Sound on").click()  # a gesture lets audio start
            page.wait_for_function("() => live.sound.buffers.get(60) instanceof AudioBuffer")
            for k, pitch in enumerate(pitches):
                x, y = key_point(page, pitch)
                page.mouse.move(x, y)
                page.mouse.down()
                if k == 2:  # the key is lit while it sounds, over the drawn keyboard
                    page.wait_for_function(f"() => live.lit.get({pitch}) === 1")
                    time.sleep(0.1)
                    lit = page.evaluate(
                        """(pitch) => {
                            const key = live.config.keys.find((k) => k.pitch === pitch);
                            const c = document.getElementById('view').getContext('2d');
                            return Array.from(c.getImageData((key.x0 + key.x1) >> 1,
                                key.y1 - 6, 1, 1).data);
                        }""",
                        pitch,
                    )
                    assert lit[0] > 200 and lit[2] < 150  # amber, not the white key
                time.sleep(0.12 + 0.05 * (k % 3))
                page.mouse.up()
                time.sleep(0.15)
                if k == 4:  # the connection drops in mid-stream, and the page reconnects
                    page.evaluate("live.socket.close()")
                    time.sleep(0.3)
            time.sleep(session.delay_s + 0.4)
            page.wait_for_function("() => live.connections >= 2")
            poses = page.evaluate(  # at one moment: the poses keep coming
                "() => Array.from(live.received.values()).map((p) => [p.frame, p.normalized])"
            )
            frames = [frame for frame, _ in poses]
            received = np.array([normalized for _, normalized in poses])
            extras = page.evaluate("() => live.extras")
            last_joint = page.evaluate(  # drawn last, so on top of the others
                """() => {
                    const xy = live.latest.xy;
                    const c = document.getElementById('view').getContext('2d');
                    return Array.from(c.getImageData(Math.round(xy[14]), Math.round(xy[15]),
                        1, 1).data);
                }"""
            )
            page.get_by_role("button", name="Save session").click()
            page.wait_for_function(
                "() => document.getElementById('saved').textContent.startsWith('Saved')"
            )
            saved = page.evaluate("() => live.saved")
            sounding = page.evaluate("() => live.sound.context.state")
        finally:
            browser.close()
        played = requests.get(url + "/notes.json", timeout=5).json()
    assert frames == list(range(len(frames))) and len(frames) > 60  # none lost in the reconnect
    notes = np.array(played["notes"])
    assert list(notes[:, 2].astype(int)) == pitches
    expected, _ = offline(checkpoint, notes, len(frames) + session.delay_frames)
    np.testing.assert_allclose(received, expected[: len(frames)], atol=1e-4)
    # every key press was measured once its pose was drawn; a negative extra delay would mean
    # the pose was drawn before the model could have made it
    assert len(extras) == len(pitches) and min(extras) > -2.0
    assert tuple(last_joint[:3]) == SkeletonStyle().joint_color(7)  # the left wrist, drawn
    assert sounding == "running"
    midi = read_midi(saved["midi"])
    np.testing.assert_array_equal(midi.notes[:, 2].astype(int), pitches)
    pose = read_pose_csv(saved["pose"], 30.0)
    assert pose.n_frames >= len(frames)


def test_a_file_played_in_real_time_equals_generate_online(tmp_path):
    from playwright.sync_api import sync_playwright

    checkpoint = small_checkpoint()
    notes = random_notes(3.0, seed=8)
    midi = write_notes_midi(tmp_path / "take.mid", [(a, b, int(p), 64) for a, b, p, _ in notes])
    source = FileSource(midi)
    session = LiveSession(checkpoint, file=source)
    app = create_app(session, tmp_path / "sessions", "small.pt", {"file": "take.mid"})
    with LiveServer(app, session) as url, sync_playwright() as playwright:
        browser, page = open_chromium(playwright)
        try:
            page.goto(url + "/")  # the file starts with the first visit
            wait_live(page)
            time.sleep(source.end_s + session.delay_s + 0.5)
            received = np.array(
                page.evaluate("() => Array.from(live.received.values()).map((p) => p.normalized)")
            )
            sources = page.locator("#sources").inner_text()
        finally:
            browser.close()
    online, _ = collect(
        stream_notes(OnlineGenerator(checkpoint), read_midi(midi).notes, end_s=source.end_s)
    )
    usable = len(online) - checkpoint.settings.smoothing_frames  # the end is finish()'s own
    assert len(received) >= usable > 50
    np.testing.assert_allclose(received[:usable], online[:usable], atol=1e-4)
    assert "the file take.mid plays in real time" in sources


WEB_MIDI_SHIM = """
// A MIDI keyboard plugged into this computer, as the Web MIDI API shows one: the page's own
// code lists it, attaches to it and hears its messages; the test plays it through press().
(() => {
  const input = { id: "test-keyboard", name: "Test keyboard", onmidimessage: null };
  const access = { inputs: new Map([[input.id, input]]), onstatechange: null };
  navigator.requestMIDIAccess = () => Promise.resolve(access);
  window.__keyboard = {
    press: (status, pitch, velocity) => {
      if (input.onmidimessage) input.onmidimessage({ data: new Uint8Array([status, pitch, velocity]) });
    },
  };
})();
"""


def test_a_web_midi_keyboard_plays_and_a_second_page_watches_the_same_session(tmp_path):
    from playwright.sync_api import sync_playwright

    checkpoint = small_checkpoint()
    session = LiveSession(checkpoint)
    app = create_app(session, tmp_path / "sessions", "small.pt")
    with LiveServer(app, session) as url, sync_playwright() as playwright:
        browser, player = open_chromium(playwright)
        try:
            player.context.add_init_script(WEB_MIDI_SHIM)
            player.goto(url + "/")
            wait_live(player)
            watcher = browser.new_context(viewport={"width": 390, "height": 844}).new_page()
            watcher.goto(url + "/")
            wait_live(watcher)
            assert player.locator("#midi-input").input_value() == "test-keyboard"
            assert "MIDI keyboard: Test keyboard" in player.locator("#midi-input").inner_text()
            for pitch in (60, 62, 64, 65, 67):
                player.evaluate(f"__keyboard.press(0x90, {pitch}, 90)")
                if pitch == 64:  # the watching page lights the key too
                    watcher.wait_for_function("() => live.lit.get(64) === 1")
                time.sleep(0.2)
                player.evaluate(f"__keyboard.press(0x80, {pitch}, 0)")
                time.sleep(0.1)
            time.sleep(session.delay_s + 0.3)
            mine = player.evaluate(
                "() => Array.from(live.received.values()).map((p) => [p.frame, p.normalized])"
            )
            theirs = dict(
                watcher.evaluate(
                    "() => Array.from(live.received.values()).map((p) => [p.frame, p.normalized])"
                )
            )
            played = requests.get(url + "/notes.json", timeout=5).json()
            # Start again on one page starts every page again, from frame 0
            player.get_by_role("button", name="Start again").click()
            watcher.wait_for_function("() => live.epoch === 1 && live.nextFrame < 30")
        finally:
            browser.close()
    events = played["events"]
    assert [(e["kind"], e["pitch"]) for e in events] == [
        (kind, pitch) for pitch in (60, 62, 64, 65, 67) for kind in ("on", "off")
    ]
    assert all(e["source"].startswith("page:") for e in events)
    assert events[0]["velocity"] == 90
    common = [frame for frame, _ in mine if frame in theirs]
    assert len(common) > 30
    for frame, normalized in mine:
        if frame in theirs:
            assert theirs[frame] == normalized  # one session, the same poses to every watcher


def test_a_cameras_still_lights_the_keys_under_the_notes_played(tmp_path, reference_dir):
    """``live --background STILL --keyboard CORNERS``: the page draws the still (the authors'
    camera, as the study's clips have it) and lights each key where the still shows it (a slanted
    key bed, mapped in perspective); a click on a key there plays that key."""
    import argparse

    from playwright.sync_api import sync_playwright

    from m2p_eval.live.commands import live_picture

    canvas = reference_dir / "canvas.png"
    args = argparse.Namespace(
        background=str(canvas), study=None, keyboard="380,480 75,322 40,338 330,495", keys="72-96"
    )
    picture = live_picture(args)
    assert (picture["width"], picture["height"]) == (720, 480) and len(picture["keys"]) == 25
    session = LiveSession(small_checkpoint())
    app = create_app(session, tmp_path / "sessions", "small.pt", **picture)
    pixel = """([x, y]) => Array.from(document.getElementById('view').getContext('2d')
        .getImageData(Math.round(x), Math.round(y), 1, 1).data)"""
    with LiveServer(app, session) as url, sync_playwright() as playwright:
        browser, page = open_chromium(playwright)
        try:
            page.goto(url + "/")
            wait_live(page)
            spots = {}  # a point inside each key, near its front: (x, y) picture pixels
            for key in picture["keys"]:
                points = np.array(key["points"])
                spots[key["pitch"]] = 0.75 * points[:2].mean(axis=0) + 0.25 * points[2:].mean(
                    axis=0
                )
            before = {p: page.evaluate(pixel, list(spots[p])) for p in (74, 75, 88)}
            rect = page.evaluate(
                "() => { const r = document.getElementById('view').getBoundingClientRect();"
                " return [r.left, r.top, r.width / live.config.width]; }"
            )
            for pitch in (
                74,
                75,
            ):  # a white key and a black one, clicked where the still shows them
                x, y = spots[pitch]
                page.mouse.move(rect[0] + rect[2] * x, rect[1] + rect[2] * y)
                page.mouse.down()
                page.wait_for_function(f"() => live.lit.get({pitch}) === 1")
                time.sleep(0.1)
                lit = page.evaluate(pixel, list(spots[pitch]))
                unlit = page.evaluate(pixel, list(spots[88]))
                page.mouse.up()
                assert lit[0] > 180 and lit[2] < 120 and lit != before[pitch], (pitch, lit)
                assert unlit == before[88]  # a key not played stays as the still shows it
            played = requests.get(url + "/notes.json", timeout=5).json()["notes"]
            assert page.is_visible("#picture-keys") and not page.is_visible("#no-picture-keys")
        finally:
            browser.close()
    assert [int(note[2]) for note in played] == [74, 75]
    # without --keyboard the still's keys are not known: the page says to use the computer's
    unknown = create_app(session, tmp_path / "s2", "small.pt", **(picture | {"keys": []}))
    with LiveServer(unknown, session) as url, sync_playwright() as playwright:
        browser, page = open_chromium(playwright)
        try:
            page.goto(url + "/")
            wait_live(page)
            assert page.is_visible("#no-picture-keys") and not page.is_visible("#picture-keys")
        finally:
            browser.close()
    # the still is the picture drawn: far from the keys, the page shows the canvas's pixels
    import cv2

    still = cv2.cvtColor(cv2.imread(str(canvas)), cv2.COLOR_BGR2RGB)
    assert np.abs(np.array(before[88][:3]) - still[int(spots[88][1]), int(spots[88][0])]).max() < 40
