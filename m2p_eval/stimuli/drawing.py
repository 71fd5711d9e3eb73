"""The stick figure drawn over a still background, one RGB frame per pose.

Every image here is RGB (not OpenCV's BGR) and uint8, shaped (height, width, 3). Poses are the
eight joints of :mod:`m2p_eval.pose.joints` in pixels, shaped (8, 2) as (x, y); a joint with a NaN
coordinate is left out together with its limbs. Lines and circles are anti-aliased and placed with
sub-pixel precision (OpenCV's ``shift``), so slow motion moves smoothly instead of in 1 px steps.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import cv2
import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.pose.joints import LIMBS, N_JOINTS

RGB = tuple[int, int, int]

# Fractional bits for cv2.line / cv2.circle coordinates: 1/16 px.
SHIFT_BITS = 4
_SCALE = 1 << SHIFT_BITS

# Joints coloured alike: head and neck, the pianist's right arm, the pianist's left arm.
_CENTRE_JOINTS = (0, 1)
_RIGHT_JOINTS = (2, 3, 4)
_LEFT_JOINTS = (5, 6, 7)

# The authors' hand mark: an ellipse beyond each wrist, (wrist, elbow) index pairs.
_HANDS = ((4, 3), (7, 6))
HAND_OFFSET = 0.45
HAND_MINOR_AXIS_PX = 18.0
HAND_ALPHA = 0.6


# A pianist at rest in the 720 x 480 frame (pixels, JOINT_NAMES order): for previews, benchmarks
# and tests.
EXAMPLE_POSE_PX = np.array(
    [
        [360, 150],
        [360, 200],
        [300, 210],
        [280, 290],
        [300, 370],
        [420, 210],
        [440, 290],
        [420, 370],
    ],
    dtype=np.float64,
)


@dataclass(frozen=True)
class SkeletonStyle:
    """How the stick figure looks; every colour is RGB (0..255), every size in pixels."""

    line_color: RGB = (40, 40, 40)
    line_thickness: int = 4
    joint_radius: int = 5
    center_color: RGB = (220, 40, 40)  # head and neck
    right_color: RGB = (40, 160, 40)  # the pianist's right shoulder, elbow, wrist
    left_color: RGB = (40, 80, 220)  # the pianist's left shoulder, elbow, wrist
    hand_color: RGB = (230, 180, 120)
    hand_marks: bool = False

    def joint_color(self, joint: int) -> RGB:
        """The colour of joint ``joint`` (an index into JOINT_NAMES)."""
        if joint in _CENTRE_JOINTS:
            return self.center_color
        if joint in _RIGHT_JOINTS:
            return self.right_color
        return self.left_color


def default_background(width: int = 720, height: int = 480) -> np.ndarray:
    """A plain wall above a piano keyboard seen from above, drawn by code; always the same image.
    Its keys are where :func:`keyboard_keys` says."""
    if width <= 0 or height <= 0:
        raise ValueError(f"background size must be positive, got {width}x{height}")
    image = np.empty((height, width, 3), np.uint8)
    image[:] = (214, 206, 190)  # wall
    top, bottom = _keyboard_rows(height)
    image[top - max(2, height // 60) : top] = (70, 45, 30)  # the case's fallboard rim
    image[bottom:] = (60, 38, 25)  # the case below the keys
    image[top:bottom] = (246, 246, 240)  # white keys
    keys = keyboard_keys(width, height)
    for key in keys[1:]:
        if not key["black"]:
            image[key["y0"] : key["y1"], key["x0"]] = (120, 120, 120)  # gap between white keys
    for key in keys:
        if key["black"]:
            image[key["y0"] : key["y1"], key["x0"] : key["x1"]] = (20, 20, 22)
    return image


#: The lowest pitch of :func:`default_background`'s four octaves of keys (C2; B5 is the highest).
LOWEST_DRAWN_PITCH = 36
_WHITE_KEYS = 28  # four octaves
_WHITE_STEPS = (0, 2, 4, 5, 7, 9, 11)  # C D E F G A B above the octave's C


def _keyboard_rows(height: int) -> tuple[int, int]:
    """The keyboard's far edge and the keys' near edge, pixel rows."""
    return int(round(height * 0.68)), int(round(height * 0.92))


def keyboard_keys(width: int = 720, height: int = 480) -> list[dict]:
    """Where :func:`default_background` draws each key: one dict a key, ``pitch`` (MIDI, C2 to
    B5), ``black``, and its rectangle ``x0``, ``x1``, ``y0``, ``y1`` in pixels, also as
    ``points`` (its corners, as :func:`keyboard_polygons` gives them; white keys first, in pitch
    order, as they are drawn under the black ones)."""
    top, bottom = _keyboard_rows(height)
    black_bottom = top + int(round((bottom - top) * 0.62))
    key_w = width / _WHITE_KEYS
    keys = []
    for k in range(_WHITE_KEYS):
        pitch = LOWEST_DRAWN_PITCH + 12 * (k // 7) + _WHITE_STEPS[k % 7]
        x0, x1 = int(round(k * key_w)), int(round((k + 1) * key_w))
        keys.append({"pitch": pitch, "black": False, "x0": x0, "x1": x1, "y0": top, "y1": bottom})
    for k in range(_WHITE_KEYS - 1):
        if k % 7 in (2, 6):  # no black key between E-F and B-C
            continue
        centre = (k + 1) * key_w
        pitch = LOWEST_DRAWN_PITCH + 12 * (k // 7) + _WHITE_STEPS[k % 7] + 1
        x0, x1 = int(round(centre - key_w * 0.3)), int(round(centre + key_w * 0.3))
        keys.append(
            {"pitch": pitch, "black": True, "x0": x0, "x1": x1, "y0": top, "y1": black_bottom}
        )
    for key in keys:
        x0, x1, y0, y1 = key["x0"], key["x1"], key["y0"], key["y1"]
        key["points"] = [[x0, y1], [x1, y1], [x1, y0], [x0, y0]]
    return keys


def _is_black(pitch: int) -> bool:
    return pitch % 12 in (1, 3, 6, 8, 10)


def keyboard_polygons(corners: np.ndarray, lowest: int = 21, highest: int = 108) -> list[dict]:
    """The keys of a keyboard seen in a picture: ``corners`` (4, 2) pixels are its key bed's
    front-left, front-right, back-right and back-left corners (front: the player's side; left:
    the lowest key ``lowest``, a white key, to the highest, ``highest``); each key's outline is
    the flat keyboard's rectangle mapped through the perspective these corners make. One dict a
    key, as :func:`keyboard_keys` (``pitch``, ``black``, its bounding ``x0, x1, y0, y1``) with
    ``points``, its four corners in pixels (white keys first, in pitch order)."""
    corners = np.asarray(corners, dtype=np.float32).reshape(4, 2)
    _check_quadrilateral(corners)
    whites = [p for p in range(lowest, highest + 1) if not _is_black(p)]
    if _is_black(lowest) or _is_black(highest) or len(whites) < 2:
        raise InputError(
            f"--keys {lowest}-{highest}: expected a range from a white key to a white key, "
            "such as 21-108 (88 keys) or 36-96 (61 keys)."
        )
    flat = np.float32([[0, 0], [len(whites), 0], [len(whites), 1], [0, 1]])
    mapping = cv2.getPerspectiveTransform(flat, corners)

    def outline(x0: float, x1: float, front: float) -> list[list[float]]:
        """The flat keyboard's rectangle from ``front`` (0: the keys' front edge) to the back."""
        square = np.float32([[[x0, front], [x1, front], [x1, 1], [x0, 1]]])
        return cv2.perspectiveTransform(square, mapping)[0].round(2).tolist()

    keys = [(pitch, False, outline(k, k + 1, 0.0)) for k, pitch in enumerate(whites)]
    for k, pitch in enumerate(whites[:-1]):
        if _is_black(pitch + 1) and pitch + 1 <= highest:  # the back 62% of the key bed
            keys.append((pitch + 1, True, outline(k + 0.7, k + 1.3, 0.38)))
    return [
        {
            "pitch": pitch,
            "black": black,
            "points": points,
            "x0": min(x for x, _ in points),
            "x1": max(x for x, _ in points),
            "y0": min(y for _, y in points),
            "y1": max(y for _, y in points),
        }
        for pitch, black, points in keys
    ]


def _check_quadrilateral(corners: np.ndarray) -> None:
    """A key bed's outline: four corners in order round a convex shape of some size."""
    edges = np.roll(corners, -1, axis=0) - corners
    turns = (
        edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
        - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    )
    area = 0.5 * abs(
        float(
            np.sum(
                corners[:, 0] * np.roll(corners[:, 1], -1)
                - np.roll(corners[:, 0], -1) * corners[:, 1]
            )
        )
    )
    if area < 100 or not (np.all(turns > 0) or np.all(turns < 0)):
        shown = " ".join(f"{x:g},{y:g}" for x, y in corners)
        raise InputError(
            f"--keyboard {shown}: expected the corners of the key bed in order round it "
            "(front-left, front-right, back-right, back-left), a convex shape of at least "
            "100 square pixels."
        )


def parse_corners(text: str) -> np.ndarray:
    """``--keyboard "x,y x,y x,y x,y"`` (front-left, front-right, back-right, back-left,
    pixels) -> (4, 2)."""
    try:
        corners = np.array(
            [[float(v) for v in pair.split(",")] for pair in text.replace(";", " ").split()]
        )
    except ValueError:
        corners = np.zeros(0)
    if corners.shape != (4, 2) or not np.isfinite(corners).all():
        raise InputError(
            f"--keyboard {text!r}: expected four corners x,y in pixels, front-left, "
            'front-right, back-right and back-left, such as "90,330 420,520 470,470 140,300".'
        )
    return corners


def load_background(path: str | PathLike[str], width: int, height: int) -> np.ndarray:
    """An image file as an RGB uint8 background of ``width`` x ``height`` (resized if needed)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"background image {path} does not exist.", path)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"background image {path} is not an image OpenCV can read.", path)
    image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    if image.shape[:2] != (height, width):
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(image)


def _fixed(point: np.ndarray) -> tuple[int, int]:
    return int(round(float(point[0]) * _SCALE)), int(round(float(point[1]) * _SCALE))


def _draw_hand_marks(frame: np.ndarray, xy: np.ndarray, style: SkeletonStyle) -> None:
    overlay = frame.copy()
    drawn = False
    for wrist, elbow in _HANDS:
        w, e = xy[wrist], xy[elbow]
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(e))):
            continue
        forearm = w - e
        length = float(np.hypot(forearm[0], forearm[1]))
        if length <= 0:
            continue
        centre = (1.0 + HAND_OFFSET) * w - HAND_OFFSET * e
        angle = float(np.degrees(np.arctan2(forearm[1], forearm[0])))
        axes = (int(round(length / 3 * _SCALE)), int(round(HAND_MINOR_AXIS_PX * _SCALE)))
        cv2.ellipse(
            overlay,
            _fixed(centre),
            axes,
            angle,
            0,
            360,
            style.hand_color,
            thickness=-1,
            lineType=cv2.LINE_AA,
            shift=SHIFT_BITS,
        )
        drawn = True
    if drawn:
        cv2.addWeighted(overlay, HAND_ALPHA, frame, 1.0 - HAND_ALPHA, 0.0, dst=frame)


def draw_skeleton(
    background: np.ndarray, xy: np.ndarray, style: SkeletonStyle | None = None
) -> np.ndarray:
    """A new RGB frame: ``background`` with the pose ``xy`` (8, 2) pixels drawn on it."""
    style = style or SkeletonStyle()
    xy = np.asarray(xy, dtype=np.float64)
    if xy.shape != (N_JOINTS, 2):
        raise ValueError(f"a pose must be shaped ({N_JOINTS}, 2), got {xy.shape}")
    if background.ndim != 3 or background.shape[2] != 3 or background.dtype != np.uint8:
        raise ValueError("the background must be an RGB uint8 image shaped (height, width, 3)")
    frame = np.ascontiguousarray(background).copy()
    valid = np.all(np.isfinite(xy), axis=1)
    if style.hand_marks:
        _draw_hand_marks(frame, xy, style)
    for a, b in LIMBS:
        if valid[a] and valid[b]:
            cv2.line(
                frame,
                _fixed(xy[a]),
                _fixed(xy[b]),
                style.line_color,
                thickness=style.line_thickness,
                lineType=cv2.LINE_AA,
                shift=SHIFT_BITS,
            )
    for j in range(N_JOINTS):
        if valid[j]:
            cv2.circle(
                frame,
                _fixed(xy[j]),
                style.joint_radius * _SCALE,
                style.joint_color(j),
                thickness=-1,
                lineType=cv2.LINE_AA,
                shift=SHIFT_BITS,
            )
    return frame


def draw_frames(
    background: np.ndarray,
    poses: np.ndarray | Iterable[np.ndarray],
    style: SkeletonStyle | None = None,
) -> Iterator[np.ndarray]:
    """One frame per pose of ``poses`` (n, 8, 2), drawn lazily."""
    for xy in poses:
        yield draw_skeleton(background, xy, style)


__all__ = [
    "SHIFT_BITS",
    "SkeletonStyle",
    "default_background",
    "draw_frames",
    "draw_skeleton",
    "load_background",
]
