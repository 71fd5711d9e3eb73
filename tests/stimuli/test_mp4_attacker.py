"""The attacker's blinding test: every feature a script reads from a clip's boxes and NAL unit
lengths (see mp4_attacker.py), human against generated over a 32-stimulus study, system against
system in a several-systems study and arrangement against arrangement side by side, has an AUC
in 0.4-0.6. What a look into the slices' RBSP still reads is measured too, and stated.

The two conditions differ in motion as recorded and generated motion do (the recorded skeleton
moves about four times as far a frame, so its samples are larger), over the same background with
the same audio a piece, encoded as ``render`` encodes (x264's ``medium`` preset, AAC).
"""

from __future__ import annotations

import shutil
import subprocess
from itertools import combinations

import numpy as np
import pytest

from m2p_eval.stimuli.blinding import pad_clips
from m2p_eval.stimuli.clip import DIVIDER_PX, render_clip
from m2p_eval.stimuli.drawing import default_background, draw_frames
from m2p_eval.stimuli.encode import decode_audio, decode_frames, encode_mp4, ffmpeg_exe, probe
from tests.stimuli.mp4_attacker import at_level, feature_aucs, free_box_padded, telling

PIECES, FPS, FRAMES = 16, 30.0, 30
SKELETON_PX = np.array(
    [[48, 12], [48, 20], [36, 24], [60, 24], [30, 36], [66, 36], [33, 48], [63, 48]]
)
STEP_PX = {"human": 3.0, "generated": 0.8}  # how far a joint moves a frame (s.d.)


def _drawn(piece: int) -> dict[str, list[np.ndarray]]:
    """The frames of a piece's two clips (96 x 64 px), by condition, before encoding."""
    background = default_background(96, 64)
    rng = np.random.default_rng(piece)
    drawn = {}
    for condition, step in STEP_PX.items():
        poses = SKELETON_PX + rng.normal(0, step, (FRAMES, 8, 2)).cumsum(axis=0)
        drawn[condition] = list(draw_frames(background, poses))
    return drawn


def _study(folder, one_gop: bool) -> dict[str, list]:
    """16 pieces x 2 conditions of 1-second clips (96 x 64 px); the paths by condition."""
    paths: dict[str, list] = {"human": [], "generated": []}
    for piece in range(PIECES):
        tone = 0.1 * np.sin(2 * np.pi * (220 + 20 * piece) * np.arange(44100) / 44100)
        for condition, frames in _drawn(piece).items():
            path = folder / f"piece{piece:02d}-{condition}.mp4"
            encode_mp4(path, frames, FPS, np.stack([tone, tone], 1), one_gop=one_gop)
            paths[condition].append(path)
    return paths


@pytest.fixture(scope="module")
def encoded(tmp_path_factory) -> dict[bool, dict[str, list]]:
    """The study encoded with one GOP structure (True) and with x264's adaptive one (False)."""
    root = tmp_path_factory.mktemp("attacker")
    made = {}
    for one_gop in (True, False):
        (root / str(one_gop)).mkdir()
        made[one_gop] = _study(root / str(one_gop), one_gop)
    return made


def _copy(paths: dict[str, list], folder) -> dict[str, list]:
    folder.mkdir()
    return {c: [shutil.copy(p, folder / p.name) for p in ps] for c, ps in paths.items()}


@pytest.mark.slow
def test_the_free_box_padding_gives_the_condition_away(encoded, tmp_path):
    paths = _copy(encoded[False], tmp_path / "today")
    every = [p for ps in paths.values() for p in ps]
    length = -(-(max(p.stat().st_size for p in every) + 8) // 4096) * 4096
    for path in every:
        path.write_bytes(free_box_padded(path.read_bytes(), length))
    leaks = telling(feature_aucs(paths["human"], paths["generated"]))
    assert leaks["trailing_free_bytes"] == 0.0 and leaks["bytes_before_trailing_free"] == 1.0
    assert leaks["mdat_bytes"] == 1.0 and leaks["track0:vide/bytes"] == 1.0
    assert any("btrt" in name for name in leaks)  # the stated maximum bit rate
    assert any("bytes_in_second" in name for name in leaks)


@pytest.mark.slow
def test_padding_alone_leaves_the_adaptive_gop_in_ctts(encoded, tmp_path):
    paths = _copy(encoded[False], tmp_path / "adaptive")
    pad_clips([p for ps in paths.values() for p in ps])
    leaks = telling(feature_aucs(paths["human"], paths["generated"]))
    # fewer B-frames where the motion is larger: more ctts entries, so a larger moov, and
    # every chunk offset after it moves; the sample sizes themselves carry nothing
    assert "track0:vide/ctts_entries" in leaks and "box:moov[0]" in leaks
    assert not any("stsz" in name or "bytes_in_second" in name for name in leaks)


def _psnr_db(decoded: np.ndarray, drawn: list[np.ndarray]) -> float:
    """Peak signal-to-noise ratio of a clip's decoded frames against its drawn ones (dB)."""
    error = np.mean((decoded.astype(float) - np.stack(drawn).astype(float)) ** 2)
    return float(10 * np.log10(255**2 / error))


@pytest.mark.slow
def test_one_gop_shows_the_drawn_frames_as_faithfully_as_the_adaptive_gop(encoded):
    """One GOP structure changes which frames are B-frames, so the decoded pixels are not the
    adaptive encoder's; they are as close to what was drawn (within 0.5 dB, every clip)."""
    for piece in range(PIECES):
        for condition, drawn in _drawn(piece).items():
            one, adaptive = (
                _psnr_db(decode_frames(encoded[gop][condition][piece]), drawn)
                for gop in (True, False)
            )
            assert one >= adaptive - 0.5 and one > 25.0, (piece, condition, one, adaptive)


def _decoder_warnings(path) -> str:
    """What ffmpeg says, at warning level and above, while decoding the clip to nothing."""
    cmd = [ffmpeg_exe(), "-v", "warning", "-nostdin", "-i", str(path), "-f", "null", "-"]
    return subprocess.run(cmd, capture_output=True, text=True, check=True).stderr


def _boxes_and_nal_lengths(aucs: dict[str, float]) -> dict[str, float]:
    """What gives a condition away in the boxes, tables and NAL unit lengths."""
    return telling(at_level(aucs, "mp4") | at_level(aucs, "nal"))


@pytest.mark.slow
def test_one_gop_and_in_slice_padding_leave_nothing_in_boxes_or_nal_lengths(encoded, tmp_path):
    paths = _copy(encoded[True], tmp_path / "padded")
    every = [p for ps in paths.values() for p in ps]
    before = {p: (decode_frames(p), decode_audio(p), p.stat().st_size) for p in every}
    pad_clips(every)
    aucs = feature_aucs(paths["human"], paths["generated"])
    assert len(at_level(aucs, "mp4")) > 300 and len(at_level(aucs, "nal")) >= 3 * FRAMES
    assert _boxes_and_nal_lengths(aucs) == {}
    # one look further: the zeros after each slice's last one bit give its own size away
    rbsp = telling(at_level(aucs, "rbsp"))
    assert max(rbsp.values()) == 1.0 and any(".payload" in name for name in rbsp)
    for human, generated in zip(paths["human"], paths["generated"], strict=True):
        assert human.read_bytes()[:-1000] != generated.read_bytes()[:-1000]  # the motion differs
        assert len(human.read_bytes()) == len(generated.read_bytes())
    for path, (frames, audio, _) in before.items():
        np.testing.assert_array_equal(decode_frames(path), frames)
        np.testing.assert_array_equal(decode_audio(path), audio)
        assert _decoder_warnings(path) == ""
    info = probe(every[0])
    assert info["boxes"] == ["ftyp", "moov", "mdat"] and info["n_frames"] == FRAMES
    today = -(-(max(size for *_, size in before.values()) + 8) // 4096) * 4096
    assert max(p.stat().st_size for p in every) <= 2 * today


def _rendered(folder, halves: dict[str, tuple[float, float | None]]) -> dict[str, list]:
    """16 pieces of 1-second clips drawn and encoded as ``render_clip`` does, one clip a piece
    for each name of ``halves``: (the left or only skeleton's step, the right one's or None)."""
    folder.mkdir()
    background = default_background(96, 64)
    paths: dict[str, list] = {name: [] for name in halves}
    for piece in range(PIECES):
        rng = np.random.default_rng(100 + piece)
        tone = 0.1 * np.sin(2 * np.pi * (220 + 20 * piece) * np.arange(44100) / 44100)
        walks = {s: rng.normal(0, 1, (FRAMES, 8, 2)).cumsum(axis=0) for s in ("a", "b")}
        for name, (left, right) in halves.items():
            path = folder / f"piece{piece:02d}-{name}.mp4"
            poses = SKELETON_PX + left * walks["a"]
            other = None if right is None else SKELETON_PX + right * walks["b"]
            render_clip(path, background, poses, np.stack([tone, tone], 1), FPS,
                        right_poses_px=other)  # fmt: skip
            paths[name].append(path)
    return paths


@pytest.mark.slow
def test_several_systems_are_alike_in_boxes_and_nal_lengths(tmp_path):
    steps = {"human": (3.0, None), "system-a": (0.8, None), "system-b": (1.6, None)}
    paths = _rendered(tmp_path / "systems", steps)
    pad_clips([p for ps in paths.values() for p in ps])
    for a, b in combinations(steps, 2):
        aucs = feature_aucs(paths[a], paths[b])
        assert _boxes_and_nal_lengths(aucs) == {}, (a, b)
        assert telling(at_level(aucs, "rbsp")), (a, b)  # the zeros still tell, as above


@pytest.mark.slow
def test_side_by_side_arrangements_are_alike_in_boxes_and_nal_lengths(tmp_path):
    # a preference study: each piece's human and generated motion in both arrangements
    arrangements = {"human-left": (3.0, 0.8), "human-right": (0.8, 3.0)}
    paths = _rendered(tmp_path / "pairs", arrangements)
    every = [p for ps in paths.values() for p in ps]
    frames = {p: decode_frames(p) for p in every}
    pad_clips(every)
    aucs = feature_aucs(paths["human-left"], paths["human-right"])
    assert _boxes_and_nal_lengths(aucs) == {}
    assert probe(every[0])["width"] == 2 * 96 + DIVIDER_PX
    for path, before in frames.items():
        np.testing.assert_array_equal(decode_frames(path), before)
