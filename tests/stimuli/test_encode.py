"""MP4 clips: codecs, frame count, duration, faststart, audio, no metadata, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.stimuli.encode import decode_audio, decode_frames, encode_mp4, probe

FPS = 30.0
SR = 44100
N = 30  # one second
W, H = 320, 240


def _smooth_frames(n: int = N) -> np.ndarray:
    y, x = np.mgrid[0:H, 0:W]
    frames = np.empty((n, H, W, 3), np.uint8)
    for i in range(n):
        frames[i, ..., 0] = (x * 255 // (W - 1) + i) % 256 // 2 + 40
        frames[i, ..., 1] = y * 200 // (H - 1) + 20
        frames[i, ..., 2] = 128
    return frames


def _tone(seconds: float, freq: float = 440.0) -> np.ndarray:
    t = np.arange(int(round(seconds * SR))) / SR
    mono = (0.5 * np.sin(2 * np.pi * freq * t)).astype(np.float32)
    return np.stack([mono, mono], axis=1)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    frames = _smooth_frames()
    path = tmp_path_factory.mktemp("clip") / "clip.mp4"
    encode_mp4(path, frames, FPS, _tone(N / FPS), sample_rate=SR)
    return path, frames


def test_probe_reports_browser_friendly_streams(clip):
    path, _ = clip
    info = probe(path)
    assert info["video_codec"] == "h264"
    assert info["pix_fmt"] == "yuv420p"
    assert (info["width"], info["height"]) == (W, H)
    assert info["fps"] == pytest.approx(FPS)
    assert info["audio_codec"] == "aac"
    assert info["sample_rate"] == SR
    assert info["channels"] == 2
    assert info["n_frames"] == N
    assert abs(info["duration_s"] - N / FPS) <= 1 / FPS
    assert info["faststart"] and info["boxes"][0] == "ftyp"


def test_audio_round_trip_keeps_the_tone_and_length(clip):
    path, _ = clip
    tone = _tone(N / FPS)
    audio = decode_audio(path, SR)
    assert audio.dtype == np.float32 and audio.shape[1] == 2
    # The MP4 edit list hides the AAC priming: ffmpeg gives back exactly the input's length.
    assert abs(len(audio) - len(tone)) <= 2112
    n = min(len(audio), len(tone))
    corr = np.corrcoef(audio[:n, 0], tone[:n, 0])[0, 1]
    assert corr > 0.99
    rms = float(np.sqrt(np.mean(audio[:n] ** 2)))
    assert rms == pytest.approx(0.5 / np.sqrt(2), rel=0.05)


def test_audio_is_fitted_to_the_video_duration(tmp_path):
    path = tmp_path / "long.mp4"
    encode_mp4(path, _smooth_frames(15), FPS, _tone(3.0))  # 0.5 s of video, 3 s of audio
    audio = decode_audio(path, SR)
    assert abs(len(audio) - SR // 2) <= 2112
    info = probe(path)
    assert info["n_frames"] == 15 and abs(info["duration_s"] - 0.5) <= 1 / FPS


def test_frames_decode_close_to_the_input(clip):
    path, frames = clip
    decoded = decode_frames(path)
    assert decoded.shape == frames.shape
    assert np.abs(decoded.astype(int) - frames.astype(int)).mean() < 3.0


def test_frames_decode_from_bytes_scaled_and_grey(clip):
    path, frames = clip
    whole = decode_frames(path.read_bytes())
    assert np.array_equal(whole, decode_frames(path))  # bytes and file give the same frames
    h, w = frames.shape[1:3]
    small = decode_frames(path.read_bytes(), size=(w // 2, h // 2), gray=True)
    assert small.shape == (len(frames), h // 2, w // 2)
    luma = frames.astype(float) @ [0.299, 0.587, 0.114]
    assert abs(small.mean() - luma.mean()) < 6.0


def test_no_metadata_or_encoder_strings(clip):
    path, _ = clip
    data = path.read_bytes()
    for needle in (b"Lavf", b"Lavc", b"encoder", b"x264", b"libx264", b"clip.mp4", b".partial"):
        assert needle not in data, needle
    assert not [p.name for p in path.parent.iterdir() if p.name != "clip.mp4"]


def test_same_input_gives_identical_bytes(tmp_path):
    frames = _smooth_frames(10)
    audio = _tone(10 / FPS)
    a = encode_mp4(tmp_path / "a.mp4", frames, FPS, audio)
    b = encode_mp4(tmp_path / "b.mp4", iter(list(frames)), FPS, audio)
    assert a.read_bytes() == b.read_bytes()


def test_video_only_clip(tmp_path):
    path = encode_mp4(tmp_path / "silent.mp4", _smooth_frames(5), FPS, None)
    info = probe(path)
    assert info["video_codec"] == "h264" and info["audio_codec"] is None
    assert info["n_frames"] == 5


def test_odd_size_raises_value_error(tmp_path):
    frames = np.zeros((3, 241, 320, 3), np.uint8)
    with pytest.raises(ValueError, match="even"):
        encode_mp4(tmp_path / "odd.mp4", frames, FPS)
    assert not list(tmp_path.iterdir())


def test_ffmpeg_failure_raises_and_leaves_no_file(tmp_path):
    path = tmp_path / "bad.mp4"
    with pytest.raises(RuntimeError, match="ffmpeg"):
        encode_mp4(path, _smooth_frames(3), FPS, preset="no-such-preset")
    assert not list(tmp_path.iterdir())
