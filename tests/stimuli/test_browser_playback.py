"""Rendered clips, padded as render pads them (one size table, the padding inside the slices),
play to their end in Chromium, Firefox ESR and WebKitGTK (see tests/survey/browsers.py)."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.music.synthesis import render_excerpt
from m2p_eval.stimuli.blinding import pad_clips
from m2p_eval.stimuli.clip import render_clip
from m2p_eval.stimuli.drawing import EXAMPLE_POSE_PX, default_background
from m2p_eval.stimuli.mp4_boxes import read_tracks
from tests.survey.browsers import ENGINES, open_page

# Selenium's WebKitGTK driver still sets the deprecated remote_server_addr (as in test_engines)
pytestmark = pytest.mark.filterwarnings("ignore:setting remote_server_addr:DeprecationWarning")

PLAY = """
const v = document.getElementById(arguments[0]);
window.results = window.results || {};
v.addEventListener('ended', () => { window.results[v.id] = {ended: true, duration: v.duration,
    width: v.videoWidth, height: v.videoHeight, at: v.currentTime}; });
v.addEventListener('error', () => { window.results[v.id] = {ended: false,
    error: v.error && v.error.code}; });
v.play().catch((e) => { window.results[v.id] = {ended: false, error: String(e)}; });
return true;
"""


@pytest.fixture(scope="module")
def padded(tmp_path_factory):
    """Two 1.5-second clips of different motion, padded together; their folder."""
    folder = tmp_path_factory.mktemp("playback")
    notes = np.array([[0.1 * k, 0.1 * k + 0.2, 60 + k % 12, 64] for k in range(15)])
    audio = render_excerpt(notes, np.zeros((0, 3)), 0.0, 1.5)
    for k, step in enumerate((3.0, 0.8)):
        walk = np.random.default_rng(k).normal(0, step, (45, 8, 2)).cumsum(axis=0)
        render_clip(folder / f"clip{k}.mp4", default_background(), EXAMPLE_POSE_PX + walk,
                    audio, fps=30)  # fmt: skip
    pad_clips([folder / "clip0.mp4", folder / "clip1.mp4"])
    tables = {tuple(read_tracks((folder / f"clip{k}.mp4").read_bytes())[0].sizes) for k in (0, 1)}
    assert len(tables) == 1
    videos = "".join(f'<video id=clip{k} src="clip{k}.mp4" muted></video>' for k in (0, 1))
    (folder / "page.html").write_text(videos)
    return folder


@pytest.mark.slow
@pytest.mark.parametrize("engine", ENGINES)
def test_padded_clips_play_to_the_end(padded, engine):
    with open_page(engine) as page:
        page.goto((padded / "page.html").as_uri())
        page.wait_for("#clip1")
        for clip in ("clip0", "clip1"):
            page.js(PLAY, clip)
        results = page.wait("const r = window.results || {}; return r.clip0 && r.clip1 && r;", 30.0)
    for clip in ("clip0", "clip1"):
        assert results[clip].get("ended"), (engine, results)
        assert (results[clip]["width"], results[clip]["height"]) == (720, 480)
        assert abs(results[clip]["duration"] - 1.5) < 0.05
