"""The pose CSV: reading, missing points, bad input, writing and the round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.pose.joints import CONF_COLUMNS, POSE_COLUMNS
from m2p_eval.pose.pose_file import (
    PoseSequence,
    interpolate_missing,
    read_pose_csv,
    write_pose_csv,
)

HEADER = ",".join(["frame", *POSE_COLUMNS])


def known_xy(n_frames: int) -> np.ndarray:
    """Pixels where every value tells its place: x = 100*joint + frame, y = 1000 + x."""
    frames = np.arange(n_frames)[:, None]
    joints = np.arange(8)[None, :]
    x = 100.0 * joints + frames
    return np.stack([x, 1000.0 + x], axis=-1)


def csv_rows(xy: np.ndarray) -> list[str]:
    return [",".join([str(k), *(f"{v:g}" for v in xy[k].reshape(-1))]) for k in range(len(xy))]


def write_text(tmp_path: Path, text: str, name: str = "take.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_reads_pixels_in_column_order_with_provenance(tmp_path: Path) -> None:
    xy = known_xy(3)
    text = "# made_by: hand\n# fps: 30\n" + HEADER + "\n" + "\n".join(csv_rows(xy)) + "\n"
    pose = read_pose_csv(write_text(tmp_path, text), fps=30)
    assert pose.n_frames == 3
    assert pose.fps == 30.0
    assert pose.xy.dtype == np.float64
    np.testing.assert_array_equal(pose.xy, xy)
    assert pose.xy[2, 4].tolist() == [402.0, 1402.0]  # r_wrist at frame 2
    assert pose.confidence is None
    assert pose.n_interpolated == 0
    assert pose.provenance == {"made_by": "hand", "fps": "30"}
    assert pose.source.endswith("take.csv")


def test_flat_is_the_networks_interleaved_layout(tmp_path: Path) -> None:
    xy = known_xy(2)
    pose = PoseSequence(xy=xy, fps=25)
    flat = pose.flat()
    assert flat.shape == (2, 16)
    # x0, y0, x1, y1, ...: the same order as the CSV's columns after 'frame'
    assert flat[1].tolist() == [float(v) for v in csv_rows(xy)[1].split(",")[1:]]
    assert flat[0, :4].tolist() == [0.0, 1000.0, 100.0, 1100.0]
    assert pose.duration_s == pytest.approx(2 / 25)


def test_columns_may_come_in_any_order_and_crlf_and_bom_are_fine(tmp_path: Path) -> None:
    xy = known_xy(2)
    columns = ["frame", *POSE_COLUMNS][::-1]
    rows = []
    for k in range(2):
        values = dict(zip(POSE_COLUMNS, xy[k].reshape(-1), strict=True)) | {"frame": k}
        rows.append(",".join(f"{values[c]:g}" for c in columns))
    text = "\ufeff" + "\r\n".join([",".join(columns), *rows]) + "\r\n"
    pose = read_pose_csv(write_text(tmp_path, text), fps=30)
    np.testing.assert_array_equal(pose.xy, xy)


def test_empty_cells_are_interpolated_linearly_and_counted(tmp_path: Path) -> None:
    xy = known_xy(5)
    xy[:, 0, 0] = [10, 0, 0, 40, 50]  # head x; frames 1 and 2 will be empty
    xy[2, 0, 1] = 5000  # head y at frame 2: kept in the file, but its x is missing
    lines = [row.split(",") for row in csv_rows(xy)]
    lines[1][1] = lines[1][2] = ""  # head at frame 1
    lines[2][1] = ""  # only head_x at frame 2: the whole point counts as missing
    lines[0][15] = lines[0][16] = ""  # l_wrist at frame 0 (start edge)
    lines[4][15] = lines[4][16] = ""  # l_wrist at frame 4 (end edge)
    text = HEADER + "\n" + "\n".join(",".join(line) for line in lines) + "\n"
    pose = read_pose_csv(write_text(tmp_path, text), fps=30)

    np.testing.assert_allclose(pose.xy[:, 0, 0], [10, 20, 30, 40, 50])
    # head y is 1000 + frame where known; frame 2's y (5000) is re-estimated with its x
    np.testing.assert_allclose(pose.xy[:, 0, 1], [1000, 1001, 1002, 1003, 1004])
    # edges held: l_wrist (joint 7) x is 700 + frame where known (frames 1..3)
    np.testing.assert_allclose(pose.xy[:, 7, 0], [701, 701, 702, 703, 703])
    np.testing.assert_allclose(pose.xy[:, 7, 1], [1701, 1701, 1702, 1703, 1703])
    assert pose.n_interpolated == 4
    np.testing.assert_array_equal(pose.xy[:, 1:7], known_xy(5)[:, 1:7])


def test_a_joint_missing_in_every_frame_is_an_error(tmp_path: Path) -> None:
    lines = [row.split(",") for row in csv_rows(known_xy(3))]
    for line in lines:
        line[9] = line[10] = ""  # r_wrist
    path = write_text(tmp_path, HEADER + "\n" + "\n".join(",".join(x) for x in lines) + "\n")
    with pytest.raises(InputError, match="the joint 'r_wrist' is missing in all 3 frames") as e:
        read_pose_csv(path, fps=30)
    assert str(path) in str(e.value)


def test_confidence_columns_are_read(tmp_path: Path) -> None:
    xy = known_xy(2)
    header = HEADER + "," + ",".join(CONF_COLUMNS)
    rows = [row + "," + ",".join(f"0.{j + 1}" for j in range(8)) for row in csv_rows(xy)]
    rows[1] = rows[1].rsplit(",", 1)[0] + ","  # an empty confidence reads as 0
    pose = read_pose_csv(write_text(tmp_path, header + "\n" + "\n".join(rows)), fps=30)
    assert pose.confidence is not None
    np.testing.assert_allclose(pose.confidence[0], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
    assert pose.confidence[1, 7] == 0.0


@pytest.mark.parametrize(
    ("header", "fragment"),
    [
        (HEADER.replace("head_x", "hed_x"), "lacks the column(s) 'head_x' (it has 'hed_x'"),
        (
            HEADER.replace(",l_wrist_x,l_wrist_y", ""),
            "lacks the column(s) 'l_wrist_x', 'l_wrist_y'",
        ),
        (HEADER.replace("frame,", ""), "lacks the column(s) 'frame'"),
        (HEADER + ",head_x", "'head_x' more than once"),
        (HEADER + ",head_conf,neck_conf", "lacks 'r_shoulder_conf'"),
    ],
)
def test_bad_headers_name_the_file_and_the_columns(
    tmp_path: Path, header: str, fragment: str
) -> None:
    n_cells = len(header.split(","))
    path = write_text(tmp_path, header + "\n" + ",".join(["0"] * n_cells) + "\n")
    with pytest.raises(InputError) as error:
        read_pose_csv(path, fps=30)
    assert str(path) in str(error.value)
    assert fragment in str(error.value)


@pytest.mark.parametrize("bad", ["nan", "NaN", "inf", "-inf", "abc", "1,5"])
def test_non_numbers_are_an_error_naming_line_and_column(tmp_path: Path, bad: str) -> None:
    lines = [row.split(",") for row in csv_rows(known_xy(3))]
    lines[1][4] = f'"{bad}"'  # neck_y at frame 1, line 3 of the file
    path = write_text(tmp_path, HEADER + "\n" + "\n".join(",".join(x) for x in lines) + "\n")
    with pytest.raises(InputError) as error:
        read_pose_csv(path, fps=30)
    message = str(error.value)
    assert str(path) in message
    assert f"line 3 (frame 1), column 'neck_y' holds {bad!r}" in message


@pytest.mark.parametrize(
    ("frames", "fragment"),
    [
        ([0, 1, 3], "line 4 holds frame 3 where frame 2 was expected"),
        ([1, 2, 3], "line 2 holds frame 1 where frame 0 was expected"),
        ([0, 1, 1], "line 4 holds frame 1 where frame 2 was expected"),
    ],
)
def test_frames_must_be_consecutive_from_zero(
    tmp_path: Path, frames: list[int], fragment: str
) -> None:
    rows = [
        str(f) + row[row.index(",") :] for f, row in zip(frames, csv_rows(known_xy(3)), strict=True)
    ]
    path = write_text(tmp_path, HEADER + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(InputError, match=fragment):
        read_pose_csv(path, fps=30)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("", "is empty"),
        ("# only: a comment\n\n", "is empty"),
        (HEADER + "\n", "has a header but no frames"),
        (HEADER + "\n0,1,2\n", "line 2 has 3 cells; expected 17"),
        (HEADER + "\n0.5" + ",1" * 16 + "\n", "column 'frame' holds '0.5'"),
        ("# fps: 25\n" + HEADER + "\n0" + ",1" * 16 + "\n", "says '# fps: 25'"),
    ],
)
def test_other_bad_files_are_clear_errors(tmp_path: Path, text: str, fragment: str) -> None:
    path = write_text(tmp_path, text)
    with pytest.raises(InputError) as error:
        read_pose_csv(path, fps=30)
    assert fragment in str(error.value)
    assert str(path) in str(error.value)


def test_missing_file_and_bad_fps_are_input_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        read_pose_csv(tmp_path / "absent.csv", fps=30)
    path = write_text(tmp_path, HEADER + "\n0" + ",1" * 16 + "\n")
    with pytest.raises(InputError, match="frame rate of 0"):
        read_pose_csv(path, fps=0)


def test_round_trip_to_the_decimals(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    xy = rng.uniform(0, 720, size=(50, 8, 2))
    confidence = rng.uniform(0, 1, size=(50, 8))
    pose = PoseSequence(xy=xy, fps=29.97, confidence=confidence)
    path = write_pose_csv(tmp_path / "out.csv", pose, fps=29.97, provenance={"seed": "7"})
    back = read_pose_csv(path, fps=29.97)
    np.testing.assert_allclose(back.xy, np.round(xy, 3), rtol=0, atol=1e-9)
    assert not np.array_equal(back.xy, xy)  # it really was rounded to 3 decimals
    assert back.confidence is not None
    np.testing.assert_allclose(back.confidence, np.round(confidence, 3), rtol=0, atol=1e-9)
    assert back.provenance["seed"] == "7"
    assert back.n_interpolated == 0


def test_full_precision_round_trip_and_integers(tmp_path: Path) -> None:
    xy = np.random.default_rng(1).uniform(0, 720, size=(4, 16))
    path = write_pose_csv(tmp_path / "exact.csv", xy, fps=30, decimals=None)
    np.testing.assert_array_equal(read_pose_csv(path, fps=30).flat(), xy)

    pixels = known_xy(2)
    path = write_pose_csv(tmp_path / "ints.csv", pixels, fps=30, decimals=None)
    rows = [line for line in path.read_text().splitlines() if not line.startswith("#")]
    assert rows[0] == HEADER
    assert rows[2].startswith("1,1,1001,101,1101,")
    np.testing.assert_array_equal(read_pose_csv(path, fps=30).xy, pixels)


def test_provenance_comes_first_and_nan_is_written_as_a_missing_point(tmp_path: Path) -> None:
    xy = known_xy(3)
    xy[1, 3] = np.nan
    path = write_pose_csv(
        tmp_path / "sub" / "p.csv",
        xy,
        fps=30,
        provenance={"command": "m2p-eval generate\nx.mid", "version": "0.1.0"},
        decimals=1,
    )
    lines = path.read_text().splitlines()
    assert lines[:3] == ["# command: m2p-eval generate x.mid", "# version: 0.1.0", "# fps: 30.0"]
    assert lines[3] == HEADER
    assert lines[5].split(",")[7:9] == ["", ""]  # r_elbow at frame 1
    assert lines[4].split(",")[1] == "0.0"
    back = read_pose_csv(path, fps=30)
    assert back.n_interpolated == 1
    np.testing.assert_allclose(back.xy, known_xy(3))  # r_elbow is linear in frame


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    path = write_pose_csv(tmp_path / "p.csv", known_xy(2), fps=30)
    before = path.read_text()
    bad = known_xy(2)
    bad[0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="finite"):
        write_pose_csv(path, bad, fps=30)
    with pytest.raises(ValueError, match="fps"):
        write_pose_csv(path, PoseSequence(known_xy(2), fps=25), fps=30)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv"]


def test_pose_sequence_checks_its_shapes() -> None:
    with pytest.raises(ValueError, match=r"\(n_frames, 8, 2\)"):
        PoseSequence(xy=np.zeros((3, 16)), fps=30)
    with pytest.raises(ValueError, match="confidence"):
        PoseSequence(xy=np.zeros((3, 8, 2)), fps=30, confidence=np.zeros((3, 7)))
    with pytest.raises(ValueError, match="fps"):
        PoseSequence(xy=np.zeros((3, 8, 2)), fps=-1)


def test_interpolate_missing_treats_nan_as_missing_and_does_not_touch_its_input() -> None:
    xy = known_xy(4)
    xy[1, 2] = np.nan  # r_shoulder at frame 1, not in the mask
    mask = np.zeros((4, 8), dtype=bool)
    mask[2, 5] = True  # l_shoulder at frame 2
    xy[2, 5] = [-1, -1]  # a wrong value that the mask says to replace
    filled, n_filled = interpolate_missing(xy, mask)
    assert n_filled == 2
    np.testing.assert_allclose(filled, known_xy(4))
    assert np.isnan(xy[1, 2]).all()
    everywhere = np.zeros((4, 8), dtype=bool)
    everywhere[:, 0] = True
    with pytest.raises(InputError, match="the joint 'head' is missing in all 4 frames"):
        interpolate_missing(known_xy(4), everywhere)
