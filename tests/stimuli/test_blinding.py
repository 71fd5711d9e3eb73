"""Padding to one size table and one length: valid boxes, the same decoded frames and audio,
idempotent, and a re-render of one clip re-pads them all."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.stimuli.blinding import (
    MIN_FILLER,
    filler_nal,
    media_bytes,
    pad_clips,
    strip_filler,
)
from m2p_eval.stimuli.encode import decode_audio, decode_frames, encode_mp4, probe
from m2p_eval.stimuli.mp4_boxes import box_tree, read_tracks


def clip(path, frames: int, seed: int):
    rng = np.random.default_rng(seed)
    video = [rng.integers(0, 255, (32, 48, 3), dtype=np.uint8) for _ in range(frames)]
    tone = np.zeros((frames * 44100 // 30, 2))
    encode_mp4(path, video, 30.0, tone, preset="ultrafast")
    return path


def test_a_filler_nal_unit_is_stripped_and_nothing_else():
    slice_nal = b"\x00\x00\x00\x03\x65\x88\x84"
    padded = slice_nal + filler_nal(MIN_FILLER) + filler_nal(40)
    assert len(filler_nal(40)) == 40 and filler_nal(40)[4] == 12 and filler_nal(40)[-1] == 0x80
    assert strip_filler(padded) == slice_nal and strip_filler(slice_nal) == slice_nal
    with pytest.raises(ValueError):
        filler_nal(MIN_FILLER - 1)
    with pytest.raises(InputError, match="overruns its sample"):
        strip_filler(b"\x00\x00\x00\x09\x65")


def test_padding_keeps_the_clip_and_makes_one_table_and_length(tmp_path):
    paths = [clip(tmp_path / f"c{k}.mp4", 20, k) for k in range(3)]
    before = [(decode_frames(p), decode_audio(p)) for p in paths]
    media = [media_bytes(p) for p in paths]
    assert len(set(media)) == 3  # the clips differ
    length = pad_clips(paths)
    assert length % 4096 == 0 and [media_bytes(p) for p in paths] == media
    tables = set()
    for path, (frames, audio) in zip(paths, before, strict=True):
        data = path.read_bytes()
        assert len(data) == length
        assert [b.kind for b in box_tree(data) if "/" not in b.path] == [b"ftyp", b"moov", b"mdat"]
        np.testing.assert_array_equal(decode_frames(data), frames)
        np.testing.assert_array_equal(decode_audio(data), audio)
        assert probe(path)["video_codec"] == "h264" and probe(path)["faststart"]
        video = read_tracks(data)[0]
        tables.add((tuple(video.sizes), tuple(video.chunk_offsets)))
    assert len(tables) == 1
    padded = [p.read_bytes() for p in paths]
    assert pad_clips(paths) == length  # padding again changes nothing
    assert [p.read_bytes() for p in paths] == padded
    clip(tmp_path / "c0.mp4", 20, 9)  # one clip rendered again
    grown = pad_clips(paths)
    assert {p.stat().st_size for p in paths} == {grown}
    assert len({tuple(read_tracks(p.read_bytes())[0].sizes) for p in paths}) == 1


def test_a_broken_file_is_named(tmp_path):
    path = tmp_path / "broken.mp4"
    path.write_bytes(b"\x00\x00\x01\x00ftypisom")
    with pytest.raises(InputError, match="broken.mp4: a b'ftyp' box at byte 0 overruns"):
        media_bytes(path)
