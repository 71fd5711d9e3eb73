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
