"""The pose file: one CSV row per video frame, the eight joints' x and y in pixels.

Format (``docs/formats.md``)::

    # made_by: m2p-eval 0.1.0          <- comment lines: provenance, "# key: value"
    # fps: 30.0
    frame,head_x,head_y,neck_x,neck_y,...,l_wrist_x,l_wrist_y[,head_conf,...,l_wrist_conf]
    0,350.1,120.4,...

Coordinates are pixels of the camera frame (x to the right, y down); frame ``k`` is at ``k / fps``
seconds and frames run 0, 1, 2, ... without gaps. An empty cell is a missing point: it is filled
by linear interpolation along time, per joint (the first and last known positions are held at
the ends), and the number of joint-frames filled is reported as ``n_interpolated``. The text
``nan`` or ``inf`` in a cell is an error, not a missing point, so that a broken export is not
silently smoothed over.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically
from m2p_eval.pose.joints import CONF_COLUMNS, JOINT_NAMES, N_JOINTS, POSE_COLUMNS
from m2p_eval.provenance import header_lines, parse_header

StrPath = str | PathLike[str]


@dataclass
class PoseSequence:
    """A take's upper-body motion: eight joints in pixels, one row per video frame.

    ``xy`` has shape (n_frames, 8, 2), float64 pixels, joints in ``JOINT_NAMES`` order;
    ``confidence`` (n_frames, 8), 0..1, is the detector's score where one was given;
    ``n_interpolated`` counts the joint-frames that were missing and filled by interpolation.
    """

    xy: np.ndarray
    fps: float
    confidence: np.ndarray | None = None
    n_interpolated: int = 0
    source: str = ""
    provenance: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.xy = np.asarray(self.xy, dtype=np.float64)
        if self.xy.ndim != 3 or self.xy.shape[1:] != (N_JOINTS, 2):
            raise ValueError(f"xy must have shape (n_frames, 8, 2), got {self.xy.shape}")
        if self.confidence is not None:
            self.confidence = np.asarray(self.confidence, dtype=np.float64)
            if self.confidence.shape != self.xy.shape[:2]:
                raise ValueError(
                    f"confidence must have shape {self.xy.shape[:2]}, got {self.confidence.shape}"
                )
        self.fps = float(self.fps)
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be a positive number of frames per second, got {self.fps}")
        self.n_interpolated = int(self.n_interpolated)

    @property
    def n_frames(self) -> int:
        """Number of video frames."""
        return int(self.xy.shape[0])

    @property
    def duration_s(self) -> float:
        """Length in seconds (n_frames / fps)."""
        return self.n_frames / self.fps

    def flat(self) -> np.ndarray:
        """Pixels as (n_frames, 16): x0, y0, x1, y1, ... (the network's output layout)."""
        return self.xy.reshape(self.n_frames, 2 * N_JOINTS).copy()


def interpolate_missing(
    xy: np.ndarray, missing_mask: np.ndarray, path: StrPath | None = None
) -> tuple[np.ndarray, int]:
    """Fill missing points linearly along time, per joint; hold the first/last known ends.

    ``xy`` is (n_frames, 8, 2) pixels; ``missing_mask`` (n_frames, 8) is True where a point is
    missing. A point with a NaN coordinate counts as missing too. Returns the filled copy and the
    number of joint-frames filled. Every reader uses this one function, so missing points are
    treated alike whatever the source. A joint missing in every frame cannot be filled: that is
    an :class:`InputError` naming ``path`` (the file the points came from) and the joint.
    """
    filled = np.array(xy, dtype=np.float64, copy=True)
    mask = np.asarray(missing_mask, dtype=bool)
    if filled.ndim != 3 or filled.shape[1:] != (N_JOINTS, 2) or mask.shape != filled.shape[:2]:
        raise ValueError(
            f"expected xy (n_frames, 8, 2) and mask (n_frames, 8), got {filled.shape} "
            f"and {mask.shape}"
        )
    mask = mask | ~np.isfinite(filled).all(axis=-1)
    n_frames = filled.shape[0]
    if n_frames == 0:
        return filled, 0
    never_found = [JOINT_NAMES[j] for j in np.flatnonzero(mask.all(axis=0))]
    if never_found:
        names = ", ".join(repr(name) for name in never_found)
        joints = f"the joints {names} are" if len(never_found) > 1 else f"the joint {names} is"
        frames = f"all {n_frames} frames" if n_frames > 1 else "its only frame"
        raise InputError(
            f"{joints} missing in {frames}; expected each joint to be found, with enough "
            "confidence, in at least one frame",
            path,
        )
    frames = np.arange(n_frames, dtype=np.float64)
    for joint in np.flatnonzero(mask.any(axis=0)):
        gone = mask[:, joint]
        for axis in range(2):
            filled[gone, joint, axis] = np.interp(
                frames[gone], frames[~gone], filled[~gone, joint, axis]
            )
    return filled, int(mask.sum())


def read_pose_csv(path: StrPath, fps: float) -> PoseSequence:
    """Read a pose CSV (pixels, one row per frame at ``fps`` frames per second).

    Empty cells are missing points, interpolated (see :func:`interpolate_missing`). Raises
    :class:`InputError` naming the file, and the line and column where there is one, for a
    missing or misspelt column, a value that is not a finite number, frames that are not
    0, 1, 2, ..., a ``# fps:`` comment that disagrees with ``fps``, or a file without frames.
    """
    path = Path(path)
    _check_fps(fps, path)
    provenance, header, rows = _split_lines(_read_text(path))
    if header is None:
        raise InputError(
            "is empty; expected a header line 'frame,head_x,head_y,...' and one row per frame",
            path,
        )
    column = _check_header(header, path)
    if not rows:
        raise InputError("has a header but no frames; expected one row per frame", path)
    _check_fps_comment(provenance, fps, path)
    xy, confidence = _read_frames(rows, header, column, path)
    missing = np.isnan(xy).any(axis=-1)
    xy, n_filled = interpolate_missing(xy, missing, path)
    return PoseSequence(
        xy=xy,
        fps=fps,
        confidence=confidence,
        n_interpolated=n_filled,
        source=str(path),
        provenance=provenance,
    )


def _split_lines(
    text: str,
) -> tuple[dict[str, str], list[str] | None, list[tuple[int, list[str]]]]:
    """A pose CSV's ``# key: value`` lines, its header's cells (None: no header) and its rows,
    each with its line number; blank lines skipped."""
    provenance: dict[str, str] = {}
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    for line_no, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            provenance.update(parse_header([stripped]))
            continue
        cells = [cell.strip() for cell in next(csv.reader([line]))]
        if header is None:
            header = cells
        else:
            rows.append((line_no, cells))
    return provenance, header, rows


def _read_frames(
    rows: list[tuple[int, list[str]]], header: list[str], column: dict[str, int], path: Path
) -> tuple[np.ndarray, np.ndarray | None]:
    """The rows' points, (frames, joints, 2) pixels (NaN where missing), and their confidences
    (frames, joints; None without confidence columns; 0 where missing)."""
    n_frames = len(rows)
    xy = np.empty((n_frames, N_JOINTS, 2), dtype=np.float64)
    has_conf = CONF_COLUMNS[0] in column
    confidence = np.zeros((n_frames, N_JOINTS), dtype=np.float64) if has_conf else None
    for index, (line_no, cells) in enumerate(rows):
        if len(cells) != len(header):
            raise InputError(
                f"line {line_no} has {len(cells)} cells; expected {len(header)}, "
                "one per header column",
                path,
            )
        frame = _frame_number(cells[column["frame"]], index, line_no, path)
        for joint in range(N_JOINTS):
            for axis in range(2):
                name = POSE_COLUMNS[2 * joint + axis]
                xy[index, joint, axis] = _cell(cells[column[name]], name, line_no, frame, path)
            if confidence is not None:
                name = CONF_COLUMNS[joint]
                value = _cell(cells[column[name]], name, line_no, frame, path)
                confidence[index, joint] = 0.0 if math.isnan(value) else value
    return xy, confidence


def _frame_number(text: str, index: int, line_no: int, path: Path) -> int:
    """The frame column's number, which must be ``index`` (frames run 0, 1, 2, ...)."""
    try:
        frame = int(text)
    except ValueError:
        raise InputError(
            f"line {line_no}, column 'frame' holds {text!r}; expected a whole frame number",
            path,
        ) from None
    if frame != index:
        raise InputError(
            f"line {line_no} holds frame {frame} where frame {index} was expected; "
            "frames must run 0, 1, 2, ... without gaps or repeats",
            path,
        )
    return frame


def write_pose_csv(
    path: StrPath,
    pose: PoseSequence | np.ndarray,
    fps: float,
    provenance: Mapping[str, str] | None = None,
    decimals: int | None = 3,
) -> Path:
    """Write a pose CSV atomically: provenance comments, the header, one row per frame.

    ``pose`` is a :class:`PoseSequence` or pixels of shape (n_frames, 8, 2) or (n_frames, 16)
    (x0, y0, x1, y1, ...). Values are written with ``decimals`` places; with ``decimals=None``
    integral values are written as integers and others in full precision. NaN is written as an
    empty cell (a missing point). ``provenance`` says what made the file (command, config,
    seed, version); ``# fps:`` is always written. The text goes to a temporary file in the same
    folder, then replaces ``path``, so a failure never leaves a half-written file. Returns ``path``.
    """
    path = Path(path)
    if isinstance(pose, PoseSequence):
        if not math.isclose(pose.fps, fps, rel_tol=1e-9):
            raise ValueError(f"fps {fps} differs from the pose's own fps {pose.fps}")
        xy, confidence = pose.xy, pose.confidence
    else:
        xy, confidence = _as_pixels(pose), None
    if len(xy) == 0:
        raise ValueError("a pose file needs at least one frame")
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number of frames per second, got {fps}")
    if np.isinf(xy).any() or (confidence is not None and np.isinf(confidence).any()):
        raise ValueError("pose values must be finite (NaN is written as a missing point)")

    lines = header_lines({k: v for k, v in (provenance or {}).items() if str(k).strip() != "fps"})
    lines.append(f"# fps: {fps!r}")
    header = ["frame", *POSE_COLUMNS]
    cells = _format_cells(xy.reshape(len(xy), 2 * N_JOINTS), decimals)
    if confidence is not None:
        header += CONF_COLUMNS
        cells = np.concatenate([cells, _format_cells(confidence, decimals)], axis=1)
    lines.append(",".join(header))
    lines.extend(f"{frame}," + ",".join(row) for frame, row in enumerate(cells.tolist()))
    write_atomically(path, "\n".join(lines) + "\n")
    return path


# --- helpers ---------------------------------------------------------------------------------


def _check_fps(fps: float, path: StrPath | None) -> None:
    """InputError unless fps is a positive, finite number of frames per second."""
    try:
        value = float(fps)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise InputError(
            f"was given a frame rate of {fps!r}; expected a positive number of frames per second",
            path,
        )


def _check_fps_comment(provenance: Mapping[str, str], fps: float, path: Path) -> None:
    written = provenance.get("fps")
    if written is None:
        return
    try:
        value = float(written)
    except ValueError:
        return  # a free-text comment, not ours: nothing to compare against
    if not math.isclose(value, fps, rel_tol=1e-6):
        raise InputError(
            f"says '# fps: {written}' but is being read at {fps} frames per second; "
            "expected the take's fps to match the file's",
            path,
        )


def _read_text(path: Path) -> str:
    try:
        # utf-8-sig: spreadsheets often save CSV with a byte-order mark.
        return path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("does not exist; expected a pose CSV file", path) from None
    except IsADirectoryError:
        raise InputError("is a folder; expected a pose CSV file", path) from None
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text; expected a pose CSV file", path) from None


def _check_header(header: list[str], path: Path) -> dict[str, int]:
    """Map each column name to its position; InputError for missing or repeated columns."""
    repeated = sorted({name for name in header if header.count(name) > 1})
    if repeated:
        raise InputError(
            f"has the column(s) {_quoted(repeated)} more than once in its header; "
            "expected each column once",
            path,
        )
    expected = ("frame", *POSE_COLUMNS)
    missing = [name for name in expected if name not in header]
    if missing:
        unknown = [name for name in header if name not in expected and name not in CONF_COLUMNS]
        hint = f" (it has {_quoted(unknown)} instead, not pose columns)" if unknown else ""
        raise InputError(
            f"lacks the column(s) {_quoted(missing)}{hint}; expected 'frame' then "
            f"{', '.join(POSE_COLUMNS)}",
            path,
        )
    conf_present = [name for name in CONF_COLUMNS if name in header]
    if conf_present and len(conf_present) < N_JOINTS:
        absent = [name for name in CONF_COLUMNS if name not in header]
        raise InputError(
            f"has confidence columns but lacks {_quoted(absent)}; expected all eight "
            "'*_conf' columns or none",
            path,
        )
    return {name: position for position, name in enumerate(header)}


def _cell(text: str, column: str, line_no: int, frame: int, path: Path) -> float:
    """One numeric cell; NaN for an empty cell (a missing point)."""
    if text == "":
        return math.nan
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value):
        raise InputError(
            f"line {line_no} (frame {frame}), column {column!r} holds {text!r}; expected a "
            "finite number (leave the cell empty for a missing point)",
            path,
        )
    return value


def _as_pixels(pose: np.ndarray) -> np.ndarray:
    xy = np.asarray(pose, dtype=np.float64)
    if xy.ndim == 2 and xy.shape[1] == 2 * N_JOINTS:
        return xy.reshape(len(xy), N_JOINTS, 2)
    if xy.ndim == 3 and xy.shape[1:] == (N_JOINTS, 2):
        return xy
    raise ValueError(f"pose must have shape (n_frames, 8, 2) or (n_frames, 16), got {xy.shape}")


def _format_cells(values: np.ndarray, decimals: int | None) -> np.ndarray:
    """Format a 2-D float array as strings; NaN becomes an empty cell."""
    missing = np.isnan(values)
    safe = np.where(missing, 0.0, values)
    if decimals is not None:
        out = np.char.mod(f"%.{int(decimals)}f", safe)
    elif np.array_equal(safe, np.rint(safe)) and np.all(np.abs(safe) < 2.0**53):
        out = np.char.mod("%d", safe.astype(np.int64))
    else:
        # repr gives the shortest text that reads back as the same float.
        out = np.array([[repr(float(v)) for v in row] for row in safe], dtype=object)
    out = np.asarray(out, dtype=object)
    out[missing] = ""
    return out


def _quoted(names: list[str]) -> str:
    return ", ".join(repr(name) for name in names)


__all__ = ["PoseSequence", "interpolate_missing", "read_pose_csv", "write_pose_csv"]
