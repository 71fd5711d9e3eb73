"""One stimulus clip: a skeleton over a background, an excerpt's fixed-velocity audio, one MP4.

Both conditions of a piece are drawn with the same style, over the same background, with the
same audio, so that only the motion differs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from m2p_eval.stimuli.banner import Banner, draw_banner
from m2p_eval.stimuli.drawing import SkeletonStyle, draw_frames
from m2p_eval.stimuli.encode import encode_mp4

# the divider's width is the study contract's: render draws it, the survey sizes the box by it
from m2p_eval.study.schema import DIVIDER_PX

DIVIDER_RGB = (40, 40, 40)
#: A side-by-side check's letters: 1/13 of a half's height (a single clip's 1/16), 14 CSS px and
#: more on a phone held upright, where a half is shown about 316 px wide.
HALF_BANNER_SHARE = 13


def side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """One frame of two (each height x width x 3) with the divider between them."""
    bar = np.empty((left.shape[0], DIVIDER_PX, 3), np.uint8)
    bar[:] = DIVIDER_RGB
    return np.concatenate([left, bar, right], axis=1)


def _with_banner(frames: Iterable[np.ndarray], banner: Banner | None) -> Iterable[np.ndarray]:
    return frames if banner is None else draw_banner(frames, banner)


def render_clip(
    path: str | Path,
    background: np.ndarray,
    poses_px: np.ndarray | None,
    audio: np.ndarray,
    fps: float,
    sample_rate: int = 44100,
    style: SkeletonStyle | None = None,
    banner: Banner | None = None,
    right_poses_px: np.ndarray | None = None,
) -> Path:
    """Draw ``poses_px`` (frames, 8, 2; None: no skeleton) over ``background`` and encode with
    ``audio`` (n, 2); with ``right_poses_px`` two skeletons side by side, each over its own copy
    of the background (the clip 2 x width + DIVIDER_PX wide); an attention check's ``banner`` is
    drawn over the frames it names (over each half of a side-by-side clip)."""
    style = style or SkeletonStyle()
    if poses_px is None:  # sound only: the still background for as long as the audio
        n_frames = round(len(audio) / sample_rate * fps)
        frames = (background for _ in range(n_frames))
    elif right_poses_px is not None:
        # a check's banner over each half, larger: a phone held upright shows the halves
        # stacked, each alone and the screen's width, and each must carry the instruction legibly
        if banner is not None:
            banner = dataclasses.replace(banner, height_share=HALF_BANNER_SHARE)
        left, right = (
            _with_banner(draw_frames(background, poses, style), banner)
            for poses in (poses_px, right_poses_px)
        )
        frames = (side_by_side(a, b) for a, b in zip(left, right, strict=True))
        banner = None
    else:
        frames = draw_frames(background, poses_px, style)
    frames = _with_banner(frames, banner)
    encode_mp4(path, frames, fps, audio, sample_rate=sample_rate)
    return Path(path)
