"""The stick figure: visible limbs, untouched background elsewhere, NaN joints, backgrounds."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.pose.joints import LIMBS
from m2p_eval.stimuli.drawing import (
    SkeletonStyle,
    default_background,
    draw_frames,
    draw_skeleton,
    load_background,
)

W, H = 320, 240

# A pianist seen from the front: head above neck, arms reaching down to the keys.
POSE = np.array(
    [
        [160.0, 50.0],  # head
        [160.0, 90.0],  # neck
        [125.0, 95.0],  # r_shoulder
        [110.0, 135.0],  # r_elbow
        [120.0, 170.0],  # r_wrist
        [195.0, 95.0],  # l_shoulder
        [210.0, 135.0],  # l_elbow
        [200.0, 170.0],  # l_wrist
    ]
)


def _plain(value: int = 200) -> np.ndarray:
    return np.full((H, W, 3), value, np.uint8)


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.any(a != b, axis=2)


def test_each_limb_is_drawn_and_far_pixels_untouched():
    bg = _plain()
    frame = draw_skeleton(bg, POSE, SkeletonStyle())
    assert frame.shape == bg.shape and frame.dtype == np.uint8
    assert frame is not bg and np.all(bg == 200)  # a new frame; the background is kept
    changed = _changed(frame, bg)
    for a, b in LIMBS:
        mx, my = np.round((POSE[a] + POSE[b]) / 2).astype(int)
        assert changed[my, mx], f"limb {a}-{b} not drawn at its midpoint"
    far = np.ones((H, W), bool)
    far[30:190, 90:230] = False
    assert not changed[far].any()


def test_joint_colours_are_rgb():
    style = SkeletonStyle(right_color=(255, 0, 0), left_color=(0, 0, 255), joint_radius=6)
    frame = draw_skeleton(_plain(0), POSE, style)
    rx, ry = POSE[4].astype(int)
    lx, ly = POSE[7].astype(int)
    assert tuple(frame[ry, rx]) == (255, 0, 0)
    assert tuple(frame[ly, lx]) == (0, 0, 255)


def test_subpixel_motion_changes_the_frame():
    bg = _plain()
    a = draw_skeleton(bg, POSE)
    b = draw_skeleton(bg, POSE + 0.25)
    assert _changed(a, b).any()


def test_nan_joint_is_skipped():
    bg = _plain()
    pose = POSE.copy()
    pose[7] = np.nan  # left wrist missing
    frame = draw_skeleton(bg, pose)
    changed = _changed(frame, bg)
    x, y = POSE[7].astype(int)
    assert not changed[y - 3 : y + 4, x - 3 : x + 4].any()
    mx, my = np.round((POSE[5] + POSE[6]) / 2).astype(int)
    assert changed[my, mx]  # the upper arm is still drawn


def test_hand_marks_change_pixels_beyond_the_wrist():
    bg = _plain()
    plain = draw_skeleton(bg, POSE, SkeletonStyle())
    marked = draw_skeleton(bg, POSE, SkeletonStyle(hand_marks=True))
    for wrist, elbow in ((4, 3), (7, 6)):
        cx, cy = np.round(1.45 * POSE[wrist] - 0.45 * POSE[elbow]).astype(int)
        assert np.all(plain[cy, cx] == 200)
        assert np.any(marked[cy, cx] != 200)


def test_draw_frames_yields_one_frame_per_pose():
    poses = np.stack([POSE, POSE + 1.0, POSE + 2.0])
    frames = list(draw_frames(_plain(), poses, SkeletonStyle()))
    assert len(frames) == 3
    assert _changed(frames[0], frames[2]).any()


def test_bad_pose_shape_raises():
    with pytest.raises(ValueError):
        draw_skeleton(_plain(), POSE[:5])


def test_default_background_is_deterministic_with_black_and_white_keys():
    a = default_background()
    b = default_background()
    assert a.shape == (480, 720, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    lower = a[300:].reshape(-1, 3).mean(axis=1)
    assert (lower < 40).mean() > 0.02  # black keys
    assert (lower > 230).mean() > 0.1  # white keys
    assert default_background(320, 240).shape == (240, 320, 3)


def test_load_background_converts_and_resizes(tmp_path):
    rgb = np.zeros((60, 80, 3), np.uint8)
    rgb[..., 0] = 255  # red
    path = tmp_path / "bg.png"
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    same = load_background(path, 80, 60)
    assert np.array_equal(same, rgb)
    big = load_background(path, 160, 120)
    assert big.shape == (120, 160, 3) and tuple(big[60, 80]) == (255, 0, 0)


def test_load_background_errors_name_the_file(tmp_path):
    missing = tmp_path / "missing.png"
    with pytest.raises(InputError, match="missing.png"):
        load_background(missing, 80, 60)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    with pytest.raises(InputError, match="junk.png"):
        load_background(junk, 80, 60)


def test_a_keyboard_in_perspective_maps_the_flat_keys_through_its_corners():
    """An axis-aligned key bed gives equal white keys and black keys over their gaps, in the
    back 62%; a slanted one keeps each key's front corners on the front edge, in order."""
    from m2p_eval.stimuli.drawing import keyboard_polygons

    flat = keyboard_polygons(np.array([[0, 100], [150, 100], [150, 0], [0, 0]]), 60, 72)  # C4-C5
    whites = [k for k in flat if not k["black"]]
    blacks = [k for k in flat if k["black"]]
    assert [k["pitch"] for k in whites] == [60, 62, 64, 65, 67, 69, 71, 72]
    assert [k["pitch"] for k in blacks] == [61, 63, 66, 68, 70]
    widths = [k["x1"] - k["x0"] for k in whites]
    np.testing.assert_allclose(widths, 150 / 8, atol=0.01)
    c_sharp = blacks[0]
    assert c_sharp["x0"] == pytest.approx(0.7 * 150 / 8, abs=0.01)
    assert (c_sharp["y0"], c_sharp["y1"]) == (pytest.approx(0), pytest.approx(62))
    slanted = np.array([[380, 480], [75, 322], [40, 338], [330, 495]], float)
    keys = keyboard_polygons(slanted, 72, 96)
    front = slanted[1] - slanted[0]
    fronts = []
    for key in (k for k in keys if not k["black"]):
        for point in key["points"][:2]:  # its front corners: on the front edge
            offset = np.asarray(point) - slanted[0]
            cross = front[0] * offset[1] - front[1] * offset[0]  # its distance from the edge
            assert abs(cross) / np.linalg.norm(front) < 0.05
            fronts.append(np.dot(offset, front) / np.dot(front, front))
    assert (
        fronts == sorted(fronts)
        and fronts[0] == pytest.approx(0)
        and fronts[-1] == pytest.approx(1)
    )
