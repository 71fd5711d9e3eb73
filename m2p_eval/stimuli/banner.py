"""The attention checks' drawn instruction: a line of text over a clip for a few seconds.

A check is a normal-looking clip in which, at a random moment, a banner asks for a given answer
("Please answer: probably generated"), in the participant's language (the GENEA challenges'
attention checks). Text is drawn with Pillow in a font that has the language's glyphs.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from m2p_eval.errors import InputError

#: Fonts tried first, by language (Debian's packages); else fontconfig is asked.
FONTS = {
    "en": ("/usr/share/fonts/truetype/dejavu/DejaVuSans-Bold.ttf",),
    "ja": (
        "/usr/share/fonts/opentype/ipafont-gothic/ipag.ttf",
        "/usr/share/fonts/opentype/noto/NotoSansCJK-Bold.ttc",
        "/usr/share/fonts/truetype/fonts-japanese-gothic.ttf",
    ),
}
PACKAGES = {"en": "fonts-dejavu-core", "ja": "fonts-ipafont-gothic"}


@dataclass(frozen=True)
class Banner:
    """``text`` shown from frame ``first_frame`` for ``n_frames`` frames, in ``language``, its
    letters about 1/``height_share`` of the frame's height."""

    text: str
    language: str
    first_frame: int
    n_frames: int
    height_share: int = 16


@cache
def font_path(language: str) -> str:
    """A font file with the glyphs of ``language``; InputError says which package to install."""
    candidates = list(FONTS.get(language, ()))
    if language == "en":  # matplotlib, a dependency, ships DejaVu Sans
        spec = importlib.util.find_spec("matplotlib")
        if spec and spec.origin:
            candidates.append(
                str(Path(spec.origin).parent / "mpl-data/fonts/ttf/DejaVuSans-Bold.ttf")
            )
    for candidate in candidates:
        if Path(candidate).is_file():
            return candidate
    if shutil.which("fc-match"):
        found = subprocess.run(
            ["fc-match", "-f", "%{file}", f":lang={language}"],
            capture_output=True,
            text=True,
            check=False,
        ).stdout.strip()
        if found and Path(found).is_file() and (language == "en" or "dejavu" not in found.lower()):
            return found
    raise InputError(
        f"no font with {language} letters is installed for the attention checks' text; install "
        f"{PACKAGES.get(language, 'a font for it')} (or set [survey] generated_checks = 0)."
    )


def draw_banner(frames: Iterable[np.ndarray], banner: Banner) -> Iterator[np.ndarray]:
    """The frames (RGB uint8), ``banner`` drawn across the upper part where it is shown."""
    font, layout = None, None
    for index, frame in enumerate(frames):
        if not banner.first_frame <= index < banner.first_frame + banner.n_frames:
            yield frame
            continue
        image = Image.fromarray(frame)
        draw = ImageDraw.Draw(image)
        if layout is None:
            font, layout = _layout(draw, banner, frame.shape[1], frame.shape[0])
        box, at = layout
        draw.rectangle(box, fill=(20, 20, 20))
        draw.text(at, banner.text, font=font, fill=(255, 255, 255))
        yield np.asarray(image)


def _layout(draw: ImageDraw.ImageDraw, banner: Banner, width: int, height: int):
    """The font (about 1/height_share of the height, smaller for long text) and where the box
    and text go."""
    size = max(12, round(height / banner.height_share))
    while True:
        font = ImageFont.truetype(font_path(banner.language), size)
        left, top, right, bottom = draw.textbbox((0, 0), banner.text, font=font)
        if right - left <= 0.92 * width or size <= 8:
            break
        size -= 1
    pad = size // 2
    x, y = (width - (right - left)) // 2, height // 6
    box = (x - pad, y - pad, x + right - left + pad, y + bottom - top + pad)
    return font, (box, (x - left, y - top))
