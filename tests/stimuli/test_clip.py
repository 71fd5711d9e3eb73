"""A real clip end to end: FluidSynth audio, skeleton frames, H.264/AAC MP4, probed back."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.music.synthesis import render_excerpt
from m2p_eval.stimuli.clip import render_clip
from m2p_eval.stimuli.drawing import EXAMPLE_POSE_PX, default_background
from m2p_eval.stimuli.encode import decode_audio, decode_frames, probe


def swaying_skeleton(n: int, amplitude_px: float) -> np.ndarray:
    base = EXAMPLE_POSE_PX.copy()
    t = np.arange(n) / 30.0
    poses = np.repeat(base[None], n, axis=0)
    poses[:, :, 0] += amplitude_px * np.sin(2 * np.pi * 0.5 * t)[:, None]
    return poses


@pytest.mark.slow
def test_two_conditions_share_audio_and_differ_in_motion(tmp_path):
    notes = np.array([[0.2 * k, 0.2 * k + 0.3, 60 + (k % 8), 30 + 10 * k] for k in range(10)])
    audio = render_excerpt(notes, np.zeros((0, 3)), start_s=0.0, duration_s=2.0)
    background = default_background()
    human = render_clip(tmp_path / "a1.mp4", background, swaying_skeleton(60, 30.0), audio, fps=30)
    generated = render_clip(
        tmp_path / "b2.mp4", background, swaying_skeleton(60, 5.0), audio, fps=30
    )
    info = probe(human)
    assert (info["video_codec"], info["pix_fmt"], info["audio_codec"]) == ("h264", "yuv420p", "aac")
    assert (info["width"], info["height"], info["n_frames"]) == (720, 480, 60) and info["faststart"]
    assert abs(info["duration_s"] - 2.0) <= 1 / 30
    sound_a, sound_b = decode_audio(human), decode_audio(generated)
    assert np.array_equal(sound_a, sound_b)  # identical audio in both conditions
    assert np.sqrt(np.mean(sound_a**2)) > 1e-3  # and it is not silent
    frames_a, frames_b = decode_frames(human), decode_frames(generated)
    assert np.abs(frames_a.astype(int) - frames_b.astype(int)).mean() > 0.1  # the motion differs
    # the skeleton is drawn: the neck-to-head line differs from the background
    assert (
        np.abs(frames_a[0, 175, 355:366].astype(int) - background[175, 355:366].astype(int)).max()
        > 40
    )
