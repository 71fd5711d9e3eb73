"""A rendered clip plays to its end in Debian's Chromium (driven by Playwright)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from m2p_eval.stimuli.audio import render_excerpt
from m2p_eval.stimuli.clip import render_clip
from m2p_eval.stimuli.drawing import EXAMPLE_POSE_PX, default_background
from tests.helpers import CHROMIUM, CHROMIUM_FLAGS

FLAGS = [*CHROMIUM_FLAGS, "--autoplay-policy=no-user-gesture-required"]


@pytest.mark.slow
def test_a_clip_plays_to_the_end_in_chromium(tmp_path):
    playwright = pytest.importorskip("playwright.sync_api")
    if not shutil.which("chromium"):
        pytest.skip("Debian's chromium is not installed (make test installs it)")
    notes = np.array([[0.1 * k, 0.1 * k + 0.2, 60 + k % 12, 64] for k in range(15)])
    audio = render_excerpt(notes, np.zeros((0, 3)), 0.0, 1.5)
    poses = np.repeat(
        EXAMPLE_POSE_PX[None],
        45,
        axis=0,
    )
    render_clip(tmp_path / "clip.mp4", default_background(), poses, audio, fps=30)
    (tmp_path / "page.html").write_text('<video id=v src="clip.mp4" muted></video>')
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            page = browser.new_page()
            page.goto((tmp_path / "page.html").as_uri())
            result = page.evaluate(
                """() => new Promise((resolve) => {
                    const v = document.getElementById('v');
                    v.addEventListener('ended', () => resolve({ended: true, duration: v.duration,
                        width: v.videoWidth, height: v.videoHeight}));
                    v.addEventListener('error', () => resolve({ended: false, error: v.error && v.error.code}));
                    v.play().catch((e) => resolve({ended: false, error: String(e)}));
                    setTimeout(() => resolve({ended: false, error: 'timeout'}), 20000);
                })"""
            )
        finally:
            browser.close()
    assert result.get("ended"), result
    assert (result["width"], result["height"]) == (720, 480)
    assert abs(result["duration"] - 1.5) < 0.05
