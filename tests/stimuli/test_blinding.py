"""Padding to one size table and one length: valid boxes, the same decoded frames and audio,
idempotent, and a re-render of one clip re-pads them all; the slice padding's pieces."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.stimuli.blinding import media_bytes, pad_clips
from m2p_eval.stimuli.encode import decode_audio, decode_frames, encode_mp4, probe
from m2p_eval.stimuli.h264_padding import (
    CABAC_ZERO_WORD,
    PPS_IDS,
    escape,
    padded_slice,
    plain_sample,
    plain_slice,
    read_ue,
    slice_pps_bit,
    slice_sizes,
    ue_code,
    unescape,
)
from m2p_eval.stimuli.mp4_boxes import box_tree, read_tracks


def clip(path, frames: int, seed: int, preset: str = "superfast"):
    rng = np.random.default_rng(seed)
    video = [rng.integers(0, 255, (32, 48, 3), dtype=np.uint8) for _ in range(frames)]
    tone = np.zeros((frames * 44100 // 30, 2))
    encode_mp4(path, video, 30.0, tone, preset=preset)
    return path


def test_escaping_follows_the_standard():
    # 7.4.1: 00 00 then 00-03 gets a 03; a final zero byte gets a 03 after it
    assert escape(b"\x65\x00\x00\x01\x00\x00\x04") == b"\x65\x00\x00\x03\x01\x00\x00\x04"
    assert escape(b"\x65\x80\x00\x00\x00\x00") == b"\x65\x80" + CABAC_ZERO_WORD * 2
    assert unescape(escape(b"\x65\x00\x00\x00\x00\x00\x03")) == b"\x65" + bytes(5) + b"\x03"
    assert [ue_code(v) for v in PPS_IDS] == [(1, 1), (16, 9), (256, 17)]


def test_a_slice_reaches_every_size_from_its_own_and_comes_back():
    # an IDR slice's header as x264 writes it: first_mb 0, slice_type 7 (I), PPS 0
    plain = b"\x65\x88\x84\x00\x7f\xfe\x12\x80"
    assert read_ue(unescape(plain)[1:], slice_pps_bit(unescape(plain))) == (0, 9)
    sizes = slice_sizes(plain)
    assert sizes == {0: 8, 15: 9, 255: 10}
    for target in range(len(plain), len(plain) + 8):
        grown = padded_slice(plain, target)
        assert len(grown) == target and plain_slice(grown) == plain
    with pytest.raises(InputError, match="cannot grow"):
        padded_slice(plain, len(plain) - 1)
    sample = b"\x00\x00\x00\x0a" + padded_slice(plain, 10) + b"\x00\x00\x00\x02\x0c\x80"
    assert plain_sample(sample) == b"\x00\x00\x00\x08" + plain  # and an old filler NAL goes
    with pytest.raises(InputError, match="overruns its sample"):
        plain_sample(b"\x00\x00\x00\x09\x65")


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


def test_cavlc_clips_are_refused(tmp_path):
    paths = [clip(tmp_path / f"c{k}.mp4", 3, k, preset="ultrafast") for k in range(2)]
    with pytest.raises(InputError, match="CAVLC slices"):
        pad_clips(paths)


def test_a_broken_file_is_named(tmp_path):
    path = tmp_path / "broken.mp4"
    path.write_bytes(b"\x00\x00\x01\x00ftypisom")
    with pytest.raises(InputError, match="broken.mp4: a b'ftyp' box at byte 0 overruns"):
        media_bytes(path)
