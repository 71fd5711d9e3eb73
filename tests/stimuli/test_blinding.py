"""Padding to one byte length: valid boxes, the same decoded frames, idempotent, and a re-render
of one clip re-pads them all."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.stimuli.blinding import (
    common_length,
    pad_clips,
    pad_to,
    top_level_boxes,
    unpadded_length,
)
from m2p_eval.stimuli.encode import decode_frames, encode_mp4, probe


def clip(path, frames: int, seed: int):
    rng = np.random.default_rng(seed)
    video = [rng.integers(0, 255, (32, 48, 3), dtype=np.uint8) for _ in range(frames)]
    tone = np.zeros((frames * 44100 // 30, 2))
    encode_mp4(path, video, 30.0, tone, preset="ultrafast")
    return path


def test_padding_keeps_the_clip_and_makes_one_length(tmp_path):
    paths = [clip(tmp_path / f"c{k}.mp4", 10 + 10 * k, k) for k in range(3)]
    before = [decode_frames(p.read_bytes()) for p in paths]
    raw = [p.stat().st_size for p in paths]
    length = pad_clips(paths)
    assert length == common_length(raw) and length % 4096 == 0 and length >= max(raw) + 8
    for path, frames, size in zip(paths, before, raw, strict=True):
        data = path.read_bytes()
        assert len(data) == length and unpadded_length(path) == size
        kinds = [kind for kind, _, _ in top_level_boxes(data)]
        assert kinds[0] == b"ftyp" and kinds[1] == b"moov" and kinds[-1] == b"free"
        np.testing.assert_array_equal(decode_frames(data), frames)
        assert probe(path)["video_codec"] == "h264"
    assert not pad_to(paths[0], length)  # padding again changes nothing
    bigger = clip(tmp_path / "c0.mp4", 90, 9)  # one clip rendered again, larger
    grown = pad_clips(paths)
    assert grown == common_length([unpadded_length(bigger), *raw[1:]])
    assert {p.stat().st_size for p in paths} == {grown}


def test_a_broken_file_is_named(tmp_path):
    path = tmp_path / "broken.mp4"
    path.write_bytes(b"\x00\x00\x01\x00ftypisom")
    with pytest.raises(InputError, match="broken.mp4: a b'ftyp' box at byte 0 overruns"):
        unpadded_length(path)
