"""Pose importers: OpenPose JSON folders, COCO-17 and MediaPipe-33 keypoint arrays, pose CSVs.

Every importer returns a :class:`PoseSequence` of our eight joints (``JOINT_NAMES``) in pixels of
the camera frame, one row per video frame. Conventions shared by all of them:

- A point is missing when a coordinate is NaN, when its detector score is below
  ``min_confidence``, or (OpenPose only) when it is at (0, 0), OpenPose's "not found".
  Missing points are filled by :func:`interpolate_missing` and counted in ``n_interpolated``.
- Where a layout has no neck (COCO-17, MediaPipe-33) it is the midpoint of the two shoulders,
  with the lower of their two scores; it is missing where either shoulder is.
- Layout indices: OpenPose BODY_25 and COCO-18 hold our joints at 0..7; COCO-17 has nose 0,
  shoulders 5 (left) and 6 (right), elbows 7/8, wrists 9/10; MediaPipe-33 has nose 0,
  shoulders 11 (left) and 12 (right), elbows 13/14, wrists 15/16.
"""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.pose.joints import N_JOINTS
from m2p_eval.pose.pose_file import (
    PoseSequence,
    StrPath,
    _check_fps,
    interpolate_missing,
    read_pose_csv,
)

DEFAULT_MIN_CONFIDENCE = 0.05

# Lengths of OpenPose's pose_keypoints_2d (x, y, c per point) and the model each means.
OPENPOSE_MODELS: dict[int, str] = {75: "BODY_25", 54: "COCO-18"}

# Index in each layout of our joints, in JOINT_NAMES order; None where the neck is derived.
COCO17_INDICES: tuple[int | None, ...] = (0, None, 6, 8, 10, 5, 7, 9)
MEDIAPIPE33_INDICES: tuple[int | None, ...] = (0, None, 12, 14, 16, 11, 13, 15)

LAYOUTS = ("coco17", "mediapipe33")

_FRAME_NUMBER = re.compile(r"(\d+)_keypoints\.json$")
_NECK, _R_SHOULDER, _L_SHOULDER = 1, 2, 5


def read_openpose_folder(
    folder: StrPath, fps: float, min_confidence: float = DEFAULT_MIN_CONFIDENCE
) -> PoseSequence:
    """Read a folder of OpenPose ``*_keypoints.json`` files, one per video frame, into pixels.

    Files are ordered by the frame number before ``_keypoints.json``; frame 0 of the result is
    the lowest number, and a number with no file is a frame with every point missing. Where
    several people are detected, the one with the highest summed confidence over our eight
    joints is taken. BODY_25 (75 numbers) and COCO-18 (54 numbers) both hold our joints first.
    """
    folder = Path(folder)
    _check_fps(fps, folder)
    if not folder.is_dir():
        raise InputError(
            "is not a folder; expected a folder of OpenPose '*_keypoints.json' files", folder
        )
    numbered: dict[int, Path] = {}
    for file in sorted(folder.glob("*_keypoints.json")):
        if not file.is_file():
            continue
        match = _FRAME_NUMBER.search(file.name)
        if match is None:
            raise InputError(
                "has no frame number before '_keypoints.json'; expected a name such as "
                "'video_000000000000_keypoints.json'",
                file,
            )
        number = int(match.group(1))
        if number in numbered:
            raise InputError(
                f"has the same frame number {number} as {numbered[number].name}; expected one "
                "file per frame (are two videos' outputs in one folder?)",
                file,
            )
        numbered[number] = file
    if not numbered:
        raise InputError(
            "holds no OpenPose '*_keypoints.json' files; expected one per video frame", folder
        )

    first = min(numbered)
    n_frames = max(numbered) - first + 1
    xy = np.full((n_frames, N_JOINTS, 2), np.nan)
    confidence = np.zeros((n_frames, N_JOINTS))
    missing = np.ones((n_frames, N_JOINTS), dtype=bool)
    models: dict[str, Path] = {}
    for number, file in sorted(numbered.items()):
        people = _read_openpose_people(file)
        for person in people:
            models.setdefault(OPENPOSE_MODELS[person.size], file)
        if not people:
            continue
        ours = [person.reshape(-1, 3)[:N_JOINTS] for person in people]
        best = max(ours, key=lambda points: float(np.nansum(points[:, 2])))
        row = number - first
        xy[row] = best[:, :2]
        confidence[row] = np.nan_to_num(best[:, 2], nan=0.0)
        found = (
            np.isfinite(best[:, :2]).all(axis=1)
            & (best[:, 2] >= min_confidence)
            & ~((best[:, 0] == 0) & (best[:, 1] == 0))
        )
        missing[row] = ~found
    if len(models) > 1:
        (model_a, file_a), (model_b, file_b) = list(models.items())[:2]
        raise InputError(
            f"mixes OpenPose models: {file_a.name} is {model_a} but {file_b.name} is {model_b}; "
            "expected one model throughout",
            folder,
        )
    filled, n_filled = interpolate_missing(xy, missing, folder)
    model = next(iter(models))
    return PoseSequence(
        xy=filled,
        fps=fps,
        confidence=confidence,
        n_interpolated=n_filled,
        source=f"OpenPose {model} {folder}",
    )


def from_coco17(
    keypoints: np.ndarray,
    fps: float,
    source: str = "COCO-17",
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
) -> PoseSequence:
    """Convert COCO-17 keypoints, (n_frames, 17, 2) pixels or (n_frames, 17, 3) with scores."""
    return _from_coco17(keypoints, fps, source, min_confidence, path=None)


def from_mediapipe33(
    landmarks: np.ndarray,
    fps: float,
    width: int,
    height: int,
    source: str = "MediaPipe-33",
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
) -> PoseSequence:
    """Convert MediaPipe-33 landmarks (x, y as fractions of the image) to pixels.

    ``width`` and ``height`` are the video frame's size in pixels. ``landmarks`` is
    (n_frames, 33, 2), (n_frames, 33, 3) with z (ignored), or (n_frames, 33, 4) with visibility
    last, used as the confidence.
    """
    return _from_mediapipe33(landmarks, fps, width, height, source, min_confidence, path=None)


def read_keypoint_array(
    path: StrPath,
    layout: str,
    fps: float,
    width: int | None = None,
    height: int | None = None,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
) -> PoseSequence:
    """Read a ``.npy`` (or one-array ``.npz``) of keypoints; ``layout`` "coco17" or "mediapipe33".

    COCO-17 arrays are pixels; MediaPipe-33 arrays are normalised and need the video frame's
    ``width`` and ``height`` in pixels.
    """
    path = Path(path)
    _check_fps(fps, path)
    key = _layout_key(layout)
    if key not in LAYOUTS:
        raise InputError(
            f"was to be read with the layout {layout!r}; expected 'coco17' or 'mediapipe33'", path
        )
    array = _load_array(path)
    if key == "coco17":
        return _from_coco17(array, fps, f"COCO-17 {path}", min_confidence, path)
    if width is None or height is None:
        raise InputError(
            "holds MediaPipe-33 landmarks normalised to 0..1; expected the video frame's width "
            "and height in pixels to be given to convert them",
            path,
        )
    source = f"MediaPipe-33 {path}"
    return _from_mediapipe33(array, fps, width, height, source, min_confidence, path)


def read_pose(
    path: StrPath,
    fps: float,
    *,
    layout: str | None = None,
    width: int | None = None,
    height: int | None = None,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
) -> PoseSequence:
    """Read any pose input by what ``path`` is: an OpenPose folder, a ``.csv``, a ``.npy``/``.npz``.

    ``layout`` (and ``width``/``height`` for MediaPipe) are needed for keypoint arrays only;
    ``min_confidence`` applies to OpenPose folders and keypoint arrays with scores.
    """
    path = Path(path)
    if path.is_dir():
        return read_openpose_folder(path, fps, min_confidence)
    if not path.exists():
        raise InputError(
            "does not exist; expected a pose CSV, a .npy/.npz keypoint array or a folder of "
            "OpenPose JSON files",
            path,
        )
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_pose_csv(path, fps)
    if suffix in (".npy", ".npz"):
        if layout is None:
            raise InputError(
                "is a keypoint array but no layout was given; expected 'coco17' or 'mediapipe33'",
                path,
            )
        return read_keypoint_array(path, layout, fps, width, height, min_confidence)
    raise InputError(
        f"has the extension {suffix!r}; expected a .csv pose file, a .npy/.npz keypoint array "
        "or a folder of OpenPose JSON files",
        path,
    )


# --- helpers ---------------------------------------------------------------------------------


def _read_openpose_people(file: Path) -> list[np.ndarray]:
    """The flat pose_keypoints_2d of each person in one OpenPose JSON file (float64 arrays)."""
    expected = 'expected OpenPose output {"people": [{"pose_keypoints_2d": [x, y, c, ...]}]}'
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"is not valid JSON ({error}); {expected}", file) from None
    people = data.get("people") if isinstance(data, dict) else None
    if not isinstance(people, list):
        raise InputError(f"has no 'people' list; {expected}", file)
    result = []
    for index, person in enumerate(people):
        values = person.get("pose_keypoints_2d") if isinstance(person, dict) else None
        if not isinstance(values, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
        ):
            raise InputError(
                f"person {index} has no list of numbers under 'pose_keypoints_2d'; {expected}",
                file,
            )
        if len(values) not in OPENPOSE_MODELS:
            raise InputError(
                f"person {index} has {len(values)} numbers in 'pose_keypoints_2d'; expected 75 "
                "(BODY_25) or 54 (COCO-18)",
                file,
            )
        result.append(np.asarray(values, dtype=np.float64))
    return result


def _layout_key(layout: str) -> str:
    return str(layout).lower().replace("-", "").replace("_", "")


def _load_array(path: Path) -> np.ndarray:
    suffix = path.suffix.lower()
    if suffix not in (".npy", ".npz"):
        raise InputError(
            f"has the extension {suffix!r}; expected a .npy or .npz keypoint array", path
        )
    try:
        if suffix == ".npy":
            array = np.load(path, allow_pickle=False)
        else:
            with np.load(path, allow_pickle=False) as archive:
                names = list(archive.files)
                if len(names) != 1:
                    raise InputError(
                        f"holds {len(names)} arrays ({', '.join(names) or 'none'}); "
                        "expected a single keypoint array",
                        path,
                    )
                array = archive[names[0]]
    except FileNotFoundError:
        raise InputError("does not exist; expected a .npy or .npz keypoint array", path) from None
    except InputError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile):
        saved_by = "numpy.save" if suffix == ".npy" else "numpy.savez"
        raise InputError(
            f"could not be read as a NumPy {suffix} file; expected a keypoint array saved "
            f"with {saved_by}",
            path,
        ) from None
    if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise InputError(f"holds values of type {array.dtype}; expected numbers", path)
    return array


def _fail(message: str, source: str, path: Path | None) -> InputError:
    return InputError(message, path) if path is not None else InputError(f"{source}: {message}")


def _check_shape(
    array: np.ndarray, n_points: int, widths: tuple[int, ...], source: str, path: Path | None
) -> np.ndarray:
    array = np.asarray(array)
    if array.ndim != 3 or array.shape[1] != n_points or array.shape[2] not in widths:
        shapes = " or ".join(f"(n_frames, {n_points}, {w})" for w in widths)
        raise _fail(f"has keypoints of shape {array.shape}; expected {shapes}", source, path)
    if array.shape[0] == 0:
        raise _fail("has no frames; expected one row of keypoints per video frame", source, path)
    return array.astype(np.float64)


def _from_coco17(
    keypoints: np.ndarray, fps: float, source: str, min_confidence: float, path: Path | None
) -> PoseSequence:
    array = _check_shape(keypoints, 17, (2, 3), source, path)
    score = array[:, :, 2] if array.shape[2] == 3 else None
    return _to_pose(array[:, :, :2], score, COCO17_INDICES, fps, source, min_confidence, path)


def _from_mediapipe33(
    landmarks: np.ndarray,
    fps: float,
    width: int,
    height: int,
    source: str,
    min_confidence: float,
    path: Path | None,
) -> PoseSequence:
    array = _check_shape(landmarks, 33, (2, 3, 4), source, path)
    for name, size in (("width", width), ("height", height)):
        if not (isinstance(size, (int, np.integer)) and size > 0):
            raise _fail(
                f"was given an image {name} of {size!r}; expected a positive whole number of "
                "pixels",
                source,
                path,
            )
    pixels = array[:, :, :2] * np.array([width, height], dtype=np.float64)
    score = array[:, :, 3] if array.shape[2] == 4 else None
    return _to_pose(pixels, score, MEDIAPIPE33_INDICES, fps, source, min_confidence, path)


def _to_pose(
    points: np.ndarray,
    score: np.ndarray | None,
    indices: tuple[int | None, ...],
    fps: float,
    source: str,
    min_confidence: float,
    path: Path | None,
) -> PoseSequence:
    """Pick our joints from a layout's points (pixels), derive the neck, fill missing points."""
    _check_fps(fps, path if path is not None else source)
    n_frames = len(points)
    xy = np.full((n_frames, N_JOINTS, 2), np.nan)
    confidence = None if score is None else np.zeros((n_frames, N_JOINTS))
    for joint, index in enumerate(indices):
        if index is None:
            continue
        xy[:, joint] = points[:, index]
        if confidence is not None and score is not None:
            confidence[:, joint] = score[:, index]
    missing = ~np.isfinite(xy).all(axis=-1)
    if confidence is not None:
        missing |= ~(confidence >= min_confidence)  # a NaN score counts as missing
    xy[:, _NECK] = (xy[:, _R_SHOULDER] + xy[:, _L_SHOULDER]) / 2
    missing[:, _NECK] = missing[:, _R_SHOULDER] | missing[:, _L_SHOULDER]
    if confidence is not None:
        confidence[:, _NECK] = np.minimum(confidence[:, _R_SHOULDER], confidence[:, _L_SHOULDER])
        confidence = np.nan_to_num(confidence, nan=0.0)
    filled, n_filled = interpolate_missing(xy, missing, path if path is not None else source)
    return PoseSequence(
        xy=filled, fps=fps, confidence=confidence, n_interpolated=n_filled, source=source
    )


__all__ = [
    "COCO17_INDICES",
    "DEFAULT_MIN_CONFIDENCE",
    "LAYOUTS",
    "MEDIAPIPE33_INDICES",
    "OPENPOSE_MODELS",
    "from_coco17",
    "from_mediapipe33",
    "interpolate_missing",
    "read_keypoint_array",
    "read_openpose_folder",
    "read_pose",
    "PoseSequence",
]
