"""Importers: OpenPose JSON folders, COCO-17 and MediaPipe-33 arrays, and read_pose's dispatch."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.pose.importers import (
    from_coco17,
    from_mediapipe33,
    read_keypoint_array,
    read_openpose_folder,
    read_pose,
)
from m2p_eval.pose.pose_file import write_pose_csv


def person(n_points: int, offset: float, confidence: float) -> list[float]:
    """A flat pose_keypoints_2d: point i at (offset + 10*i, offset + 10*i + 5), one confidence."""
    flat: list[float] = []
    for i in range(n_points):
        flat += [offset + 10 * i, offset + 10 * i + 5, confidence]
    return flat


def write_frame(folder: Path, number: int, people: list[list[float]], name: str = "take") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}_{number:012d}_keypoints.json"
    body = {"version": 1.3, "people": [{"person_id": [-1], "pose_keypoints_2d": p} for p in people]}
    path.write_text(json.dumps(body), encoding="utf-8")
    return path


# --- OpenPose -----------------------------------------------------------------------------


def test_openpose_body25_picks_the_most_confident_person_over_our_joints(tmp_path: Path) -> None:
    folder = tmp_path / "json"
    pianist = person(25, offset=100, confidence=0.8)
    page_turner = person(25, offset=500, confidence=0.3)
    # confident legs and feet (points 8..24) but weak upper body: must not be chosen
    legs_only = person(25, offset=900, confidence=0.99)
    for i in range(8):
        legs_only[3 * i + 2] = 0.1
    for k in range(3):
        write_frame(folder, k, [page_turner, legs_only, pianist])
    pose = read_openpose_folder(folder, fps=30)
    assert pose.n_frames == 3
    expected = np.array([[100 + 10 * i, 105 + 10 * i] for i in range(8)], dtype=float)
    for k in range(3):
        np.testing.assert_array_equal(pose.xy[k], expected)
    assert pose.confidence is not None
    np.testing.assert_allclose(pose.confidence, 0.8)
    assert pose.n_interpolated == 0
    assert pose.source.startswith("OpenPose BODY_25")
    assert pose.fps == 30.0


def test_openpose_missing_frames_and_weak_points_are_interpolated(tmp_path: Path) -> None:
    folder = tmp_path / "json"
    write_frame(folder, 0, [person(25, offset=0, confidence=0.9)])
    write_frame(folder, 1, [])  # nobody detected
    weak = person(25, offset=20, confidence=0.9)
    weak[3 * 4 + 2] = 0.01  # r_wrist below min_confidence
    weak[3 * 6 : 3 * 6 + 2] = [0, 0]  # l_elbow at (0, 0): OpenPose's "not found"
    write_frame(folder, 2, [weak])
    # no file for frame 3
    write_frame(folder, 4, [person(25, offset=40, confidence=0.9)])
    pose = read_openpose_folder(folder, fps=30)

    assert pose.n_frames == 5
    # every point moves +10 px a frame: frame k is offset 10*k, so all frames lie on one line
    for k in range(5):
        expected = np.array([[10 * k + 10 * i, 10 * k + 10 * i + 5] for i in range(8)], float)
        np.testing.assert_allclose(pose.xy[k], expected)
    assert pose.n_interpolated == 8 + 2 + 8
    assert pose.confidence is not None
    assert pose.confidence[1].tolist() == [0.0] * 8
    assert pose.confidence[2, 4] == pytest.approx(0.01)  # the detector's score is kept


def test_openpose_frames_sort_by_number_not_by_name(tmp_path: Path) -> None:
    folder = tmp_path / "json"
    for number in (2, 10, 3):
        path = folder / f"clip_{number}_keypoints.json"
        folder.mkdir(exist_ok=True)
        body = {"people": [{"pose_keypoints_2d": person(18, offset=number, confidence=1.0)}]}
        path.write_text(json.dumps(body))
    (folder / "notes.txt").write_text("not a frame")
    pose = read_openpose_folder(folder, fps=30)
    assert pose.n_frames == 9  # numbers 2..10; 4..9 have no file
    assert pose.source.startswith("OpenPose COCO-18")
    assert pose.xy[0, 0, 0] == 2.0
    assert pose.xy[1, 0, 0] == 3.0
    assert pose.xy[8, 0, 0] == 10.0
    np.testing.assert_allclose(pose.xy[2:8, 0, 0], np.arange(4.0, 10.0))  # 3 -> 10, linear
    assert pose.n_interpolated == 6 * 8


def test_openpose_min_confidence_is_honoured(tmp_path: Path) -> None:
    folder = tmp_path / "json"
    write_frame(folder, 0, [person(25, offset=0, confidence=0.9)])
    write_frame(folder, 1, [person(25, offset=77, confidence=0.4)])
    write_frame(folder, 2, [person(25, offset=20, confidence=0.9)])
    assert read_openpose_folder(folder, fps=30).xy[1, 0, 0] == 77.0
    strict = read_openpose_folder(folder, fps=30, min_confidence=0.5)
    assert strict.xy[1, 0, 0] == 10.0
    assert strict.n_interpolated == 8


def test_openpose_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is not a folder"):
        read_openpose_folder(tmp_path / "absent", fps=30)

    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="holds no OpenPose"):
        read_openpose_folder(empty, fps=30)

    broken = tmp_path / "broken"
    write_frame(broken, 0, [person(25, 0, 0.9)])
    bad = write_frame(broken, 1, [])
    bad.write_text('{"people": [')
    with pytest.raises(InputError, match="is not valid JSON") as error:
        read_openpose_folder(broken, fps=30)
    assert str(bad) in str(error.value)

    odd = tmp_path / "odd"
    bad = write_frame(odd, 0, [person(25, 0, 0.9), person(20, 0, 0.9)])
    with pytest.raises(
        InputError, match=r"person 1 has 60 numbers .* expected 75 \(BODY_25\) or 54"
    ):
        read_openpose_folder(odd, fps=30)

    shapeless = tmp_path / "shapeless"
    bad = write_frame(shapeless, 0, [])
    bad.write_text('{"persons": []}')
    with pytest.raises(InputError, match="has no 'people' list") as error:
        read_openpose_folder(shapeless, fps=30)
    assert str(bad) in str(error.value)


def test_openpose_mixed_models_duplicates_and_nobody_are_errors(tmp_path: Path) -> None:
    mixed = tmp_path / "mixed"
    write_frame(mixed, 0, [person(25, 0, 0.9)])
    write_frame(mixed, 1, [person(18, 0, 0.9)])
    with pytest.raises(InputError, match="mixes OpenPose models"):
        read_openpose_folder(mixed, fps=30)

    twice = tmp_path / "twice"
    write_frame(twice, 0, [person(25, 0, 0.9)], name="a")
    write_frame(twice, 0, [person(25, 0, 0.9)], name="b")
    with pytest.raises(InputError, match="same frame number 0"):
        read_openpose_folder(twice, fps=30)

    nobody = tmp_path / "nobody"
    write_frame(nobody, 0, [])
    write_frame(nobody, 1, [])
    with pytest.raises(InputError, match="are missing in all 2 frames") as error:
        read_openpose_folder(nobody, fps=30)
    assert str(nobody) in str(error.value)


# --- COCO-17 and MediaPipe-33 arrays ------------------------------------------------------


def coco17(n_frames: int, with_score: bool) -> np.ndarray:
    """Point i of frame k at (10*i + k, 500 + 10*i + k), score 0.9."""
    i = np.arange(17)[None, :]
    k = np.arange(n_frames)[:, None]
    x = 10.0 * i + k
    layers = [x, 500 + x] + ([np.full_like(x, 0.9)] if with_score else [])
    return np.stack(layers, axis=-1)


def test_coco17_maps_joints_and_derives_the_neck() -> None:
    pose = from_coco17(coco17(2, with_score=False), fps=25)
    # head 0, r_shoulder 6, r_elbow 8, r_wrist 10, l_shoulder 5, l_elbow 7, l_wrist 9
    np.testing.assert_array_equal(pose.xy[1, :, 0], [1, 56, 61, 81, 101, 51, 71, 91])
    np.testing.assert_array_equal(pose.xy[1, :, 1], [501, 556, 561, 581, 601, 551, 571, 591])
    assert pose.confidence is None
    assert pose.n_interpolated == 0
    assert pose.source == "COCO-17"


def test_coco17_scores_neck_confidence_and_weak_points() -> None:
    keypoints = coco17(3, with_score=True)
    keypoints[:, 5, 2] = 0.6  # left shoulder
    keypoints[1, 9, 2] = 0.01  # left wrist at frame 1: too weak
    keypoints[1, 9, :2] = [-1000, -1000]
    keypoints[2, 0, :2] = np.nan  # nose at frame 2: not found, edge held
    pose = from_coco17(keypoints, fps=25)
    assert pose.confidence is not None
    np.testing.assert_allclose(pose.confidence[:, 1], 0.6)  # min of the two shoulders
    assert pose.xy[1, 7].tolist() == [91.0, 591.0]  # interpolated between frames 0 and 2
    assert pose.xy[2, 0].tolist() == [1.0, 501.0]  # held from frame 1
    assert pose.n_interpolated == 2


def test_coco17_shoulder_missing_makes_the_neck_missing() -> None:
    keypoints = coco17(3, with_score=True)
    keypoints[1, 6, 2] = 0.0  # right shoulder at frame 1
    keypoints[1, 6, :2] = [0, 0]
    pose = from_coco17(keypoints, fps=25)
    assert pose.n_interpolated == 2  # the shoulder and the neck
    assert pose.xy[1, 2].tolist() == [61.0, 561.0]
    assert pose.xy[1, 1].tolist() == [56.0, 556.0]


def test_mediapipe33_converts_to_pixels() -> None:
    landmarks = np.zeros((2, 33, 4))
    for i in range(33):
        landmarks[:, i] = [i / 100, i / 50, -0.5, 0.95]
    landmarks[1, :, :2] += 0.5
    pose = from_mediapipe33(landmarks, fps=30, width=640, height=480)
    # head 0, r_shoulder 12, r_elbow 14, r_wrist 16, l_shoulder 11, l_elbow 13, l_wrist 15
    order = [0, None, 12, 14, 16, 11, 13, 15]
    for joint, i in enumerate(order):
        index = 11.5 if i is None else i
        assert pose.xy[0, joint, 0] == pytest.approx(index / 100 * 640)
        assert pose.xy[0, joint, 1] == pytest.approx(index / 50 * 480)
    assert pose.xy[1, 2].tolist() == pytest.approx([(0.12 + 0.5) * 640, (0.24 + 0.5) * 480])
    assert pose.confidence is not None
    np.testing.assert_allclose(pose.confidence, 0.95)
    no_visibility = from_mediapipe33(landmarks[:, :, :3], fps=30, width=640, height=480)
    np.testing.assert_allclose(no_visibility.xy, pose.xy)
    assert no_visibility.confidence is None


def test_array_shape_and_size_errors() -> None:
    with pytest.raises(InputError, match=r"shape \(4, 18, 2\); expected \(n_frames, 17, 2\)"):
        from_coco17(np.zeros((4, 18, 2)), fps=30)
    with pytest.raises(InputError, match="has no frames"):
        from_coco17(np.zeros((0, 17, 2)), fps=30)
    with pytest.raises(InputError, match="image width of 0"):
        from_mediapipe33(np.zeros((1, 33, 2)), fps=30, width=0, height=480)


# --- read_keypoint_array and read_pose --------------------------------------------------


def test_read_keypoint_array_npy_and_npz(tmp_path: Path) -> None:
    keypoints = coco17(3, with_score=True)
    np.save(tmp_path / "k.npy", keypoints)
    np.savez(tmp_path / "k.npz", keypoints=keypoints)
    from_npy = read_keypoint_array(tmp_path / "k.npy", "coco17", fps=30)
    from_npz = read_keypoint_array(tmp_path / "k.npz", "COCO-17", fps=30)
    np.testing.assert_array_equal(from_npy.xy, from_coco17(keypoints, fps=30).xy)
    np.testing.assert_array_equal(from_npz.xy, from_npy.xy)
    assert str(tmp_path / "k.npy") in from_npy.source

    landmarks = np.full((2, 33, 2), 0.25)
    np.save(tmp_path / "m.npy", landmarks)
    pose = read_keypoint_array(tmp_path / "m.npy", "mediapipe33", fps=30, width=400, height=200)
    np.testing.assert_allclose(pose.xy[..., 0], 100.0)
    np.testing.assert_allclose(pose.xy[..., 1], 50.0)


def test_read_keypoint_array_errors_name_the_file(tmp_path: Path) -> None:
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((5, 17)))
    with pytest.raises(InputError) as error:
        read_keypoint_array(wrong, "coco17", fps=30)
    assert str(wrong) in str(error.value)
    assert "shape (5, 17); expected (n_frames, 17, 2) or (n_frames, 17, 3)" in str(error.value)

    landmarks = tmp_path / "m.npy"
    np.save(landmarks, np.zeros((2, 33, 3)))
    with pytest.raises(InputError, match="width and height") as error:
        read_keypoint_array(landmarks, "mediapipe33", fps=30)
    assert str(landmarks) in str(error.value)
    with pytest.raises(InputError, match="layout 'halpe26'"):
        read_keypoint_array(landmarks, "halpe26", fps=30)

    two = tmp_path / "two.npz"
    np.savez(two, a=np.zeros((1, 17, 2)), b=np.zeros((1, 17, 2)))
    with pytest.raises(InputError, match=r"holds 2 arrays \(a, b\)"):
        read_keypoint_array(two, "coco17", fps=30)

    corrupt = tmp_path / "corrupt.npy"
    corrupt.write_bytes(b"not numpy")
    with pytest.raises(InputError, match="could not be read") as error:
        read_keypoint_array(corrupt, "coco17", fps=30)
    assert str(corrupt) in str(error.value)

    text = tmp_path / "text.npy"
    np.save(text, np.array([["a", "b"]]))
    with pytest.raises(InputError, match="expected numbers"):
        read_keypoint_array(text, "coco17", fps=30)


def test_read_pose_dispatches_on_what_the_path_is(tmp_path: Path) -> None:
    folder = tmp_path / "openpose"
    write_frame(folder, 0, [person(25, offset=3, confidence=0.9)])
    assert read_pose(folder, fps=30).xy[0, 0].tolist() == [3.0, 8.0]

    pixels = np.arange(32, dtype=float).reshape(2, 8, 2)
    csv_path = write_pose_csv(tmp_path / "p.csv", pixels, fps=30)
    np.testing.assert_array_equal(read_pose(csv_path, fps=30).xy, pixels)

    np.save(tmp_path / "k.npy", coco17(2, with_score=False))
    assert read_pose(tmp_path / "k.npy", 30, layout="coco17").xy[1, 0].tolist() == [1.0, 501.0]

    with pytest.raises(InputError, match="no layout was given"):
        read_pose(tmp_path / "k.npy", fps=30)
    (tmp_path / "p.txt").write_text("x")
    with pytest.raises(InputError, match="extension '.txt'"):
        read_pose(tmp_path / "p.txt", fps=30)
    with pytest.raises(InputError, match="does not exist"):
        read_pose(tmp_path / "absent.csv", fps=30)
