"""``m2p-eval bench live``: the live page's delays in a loopback browser session (Chromium).

A headless Chromium opens the live page on 127.0.0.1 and plays notes through the page's own
input path (the function its keys, computer keys and Web MIDI call), a note every
``interval_s`` for ``seconds``. Measured: the server's processing per note event and per frame
(p50 and p99, from the session's own timers), and the page's extra delay of each note, key press
to its pose drawn less the model's own delay (see ``live.js``), p50 and p99; each is printed
beside the model's delay as a ratio, the baseline of the same run.
"""

from __future__ import annotations

import shutil
import time

import numpy as np

from m2p_eval.errors import InputError


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    raise InputError("bench live needs Chromium (apt install chromium) and Playwright.")


def run_live_bench(checkpoint_path: str | None, seconds: float, interval_s: float, seed: int):
    """Play the notes in a headless Chromium, print the delays; returns them (ms)."""
    from m2p_eval.live.server import LiveServer, create_app
    from m2p_eval.live.session import LiveSession
    from m2p_eval.model.bench import bench_checkpoint
    from m2p_eval.pose.normalization import Normalization

    try:
        import playwright.sync_api  # noqa: F401 - only whether it is installed
    except ImportError:
        raise InputError("bench live needs Playwright (pip install 'm2p-eval[test]').") from None
    checkpoint, label = bench_checkpoint(checkpoint_path, seed, Normalization(360.0, 260.0, 60.0))
    if checkpoint.config.use_beats:
        raise InputError("bench live times a checkpoint without beat features.")
    session = LiveSession(checkpoint)
    app = create_app(session, "live-bench-sessions", "bench")
    rng = np.random.default_rng(seed)
    n_notes = max(1, int(seconds / interval_s))
    pitches = rng.integers(48, 84, n_notes)
    chromium = _chromium()
    with LiveServer(app, session) as url:
        audio_ms, extras = _play(url, chromium, pitches, interval_s, session.delay_s)
    note_ms = 1000 * np.array(session.times.note_s)
    frame_ms = 1000 * np.array(session.times.frame_s)
    delay_ms = 1000 * session.delay_s
    print(f"bench live: {label}; {n_notes} notes, one every {interval_s:g} s, Chromium on loopback")
    print(f"model delay (tau + smoothing / 2): {delay_ms:.0f} ms = {session.delay_frames} frames")
    rows = [
        ("server, per note event", note_ms),
        ("server, per frame", frame_ms),
        ("extra delay, key to pose drawn", extras),
    ]
    print(f"{'':34s}{'p50 ms':>9s}{'p99 ms':>9s}{'p99 / model delay':>20s}")
    for name, values in rows:
        if not len(values):
            print(f"{name:34s}  (nothing measured)")
            continue
        p50, p99 = np.percentile(values, [50, 99])
        print(f"{name:34s}{p50:9.2f}{p99:9.2f}{p99 / delay_ms:20.4f}")
    print(f"extra delays measured: {len(extras)} of {n_notes} notes")
    print(
        f"sound: played in the browser from the SoundFont's samples, its output latency "
        f"{audio_ms:.1f} ms as the browser reports it (AudioContext base + output latency)"
    )
    return {
        "audio_ms": audio_ms,
        "note_ms": note_ms,
        "frame_ms": frame_ms,
        "extra_ms": extras,
        "delay_ms": delay_ms,
    }


def _play(
    url: str, chromium: str, pitches: np.ndarray, interval_s: float, delay_s: float
) -> tuple[float, np.ndarray]:
    """Open the live page at ``url`` and play ``pitches`` through its own input path, one every
    ``interval_s``; returns the browser's audio output latency (ms) and each note's extra
    delay (ms), measured by the page."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=chromium,
            args=["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run"],
        )
        try:
            page = browser.new_page(viewport={"width": 1366, "height": 768})
            page.goto(url + "/")
            page.wait_for_function(
                "() => live.config && live.socket && live.socket.readyState === 1"
            )
            page.click("#sound")  # the notes sound as a player hears them
            page.wait_for_function("() => live.sound.buffers.get(60) instanceof AudioBuffer")
            audio_ms = page.evaluate("() => live.audioLatencyMs")
            started = time.perf_counter()
            for k, pitch in enumerate(pitches):
                while time.perf_counter() < started + k * interval_s:
                    time.sleep(0.001)
                page.evaluate(f"live.noteOn({int(pitch)})")
                time.sleep(min(0.08, interval_s / 2))
                page.evaluate(f"live.noteOff({int(pitch)})")
            page.wait_for_timeout(1000 * (delay_s + 0.5))
            extras = np.array(page.evaluate("() => live.extras"), dtype=float)
        finally:
            browser.close()
    return audio_ms, extras
