"""The attention checks' drawn instruction: in the frames it names only, legible, in Japanese
too; a missing font is one sentence naming the package."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.stimuli.banner import Banner, draw_banner, font_path


@pytest.mark.parametrize(
    ("language", "text"),
    [
        ("en", "Please answer: Probably generated"),
        ("ja", "「おそらく生成データ」と回答してください"),
    ],
)
def test_the_banner_is_drawn_in_its_frames_only(language, text):
    frames = [np.full((240, 360, 3), 200, np.uint8) for _ in range(10)]
    drawn = list(draw_banner(iter(frames), Banner(text, language, 3, 4)))
    changed = [not np.array_equal(a, b) for a, b in zip(frames, drawn, strict=True)]
    assert changed == [False] * 3 + [True] * 4 + [False] * 3
    shown = drawn[3]
    band = shown[30:75]  # the upper part: a dark box with white letters
    assert (band < 40).all(axis=2).mean() > 0.2 and (band > 240).all(axis=2).sum() > 100
    assert np.array_equal(shown[120:], frames[3][120:])  # the skeleton's part is untouched


def test_a_language_without_a_font_is_one_sentence():
    with pytest.raises(InputError, match="no font with xx letters .*generated_checks = 0"):
        font_path("xx")


def banner_text_rows(frame: np.ndarray) -> tuple[int, int]:
    """The first and last rows (pixels) of a frame's white letters."""
    rows = np.flatnonzero((frame > 200).all(axis=2).sum(axis=1) > 2)
    return int(rows[0]), int(rows[-1])


@pytest.mark.slow  # encodes a clip
def test_a_side_by_side_check_carries_its_instruction_over_each_half(tmp_path):
    """A phone held upright shows the halves stacked, each alone: each half has the whole
    instruction (the same letters at the same place), larger than a single clip's."""
    from m2p_eval.stimuli.clip import render_clip
    from m2p_eval.stimuli.drawing import EXAMPLE_POSE_PX, default_background
    from m2p_eval.stimuli.encode import decode_frames
    from m2p_eval.study.schema import DIVIDER_PX

    background = default_background()
    height, width = background.shape[:2]
    poses = np.repeat(EXAMPLE_POSE_PX[None], 12, axis=0)
    banner = Banner("Please answer: Left, clearly", "en", 4, 4)
    audio = np.zeros((round(12 / 30 * 44100), 2))
    path = render_clip(
        tmp_path / "c.mp4",
        background,
        poses,
        audio,
        30,
        banner=banner,
        right_poses_px=poses + [40.0, 0.0],
    )
    frames = decode_frames(path)
    assert frames.shape[1:3] == (height, 2 * width + DIVIDER_PX)
    shown = frames[5]
    left, right = shown[:, :width], shown[:, width + DIVIDER_PX :]
    assert banner_text_rows(left) == pytest.approx(banner_text_rows(right), abs=1)
    for half in (left, right):  # the instruction whole within the half: its box not cut
        dark = (half[: height // 2] < 40).all(axis=2)
        columns = np.flatnonzero(dark.sum(axis=0) > 10)
        assert columns[0] > 10 and columns[-1] < width - 10, (columns[0], columns[-1])
    single = next(draw_banner(iter([background]), banner))
    top, bottom = banner_text_rows(left)
    single_top, single_bottom = banner_text_rows(single)
    assert bottom - top > 1.15 * (single_bottom - single_top)  # larger than a single clip's
    assert (np.abs(frames[0].astype(int) - frames[5]) > 60).any()  # only while it is shown
