"""`m2p-eval import-pose`: an OpenPose folder becomes a pose CSV that reads back the same."""

from __future__ import annotations

import numpy as np

from m2p_eval.cli import main
from m2p_eval.pose.pose_file import read_pose_csv
from tests.pose.test_importers import person, write_frame


def test_an_openpose_folder_becomes_a_pose_csv(tmp_path, capsys):
    folder = tmp_path / "json"
    for k in range(4):
        weak = person(25, offset=100 + k, confidence=0.8)
        if k == 2:
            weak[2] = 0.01  # the nose (head) is missed in frame 2
        write_frame(folder, k, [weak])
    out = tmp_path / "poses" / "take1.csv"
    assert main(["import-pose", str(folder), "--fps", "30", "-o", str(out)]) == 0
    assert "4 frames" in capsys.readouterr().out
    pose = read_pose_csv(out, 30)
    assert pose.xy.shape == (4, 8, 2)
    np.testing.assert_allclose(pose.xy[[0, 1, 3], 1], [[110, 115], [111, 116], [113, 118]])  # neck
    np.testing.assert_allclose(
        pose.xy[2, 0], [102, 107]
    )  # head interpolated between frames 1 and 3
    text = out.read_text()
    assert "# made_by: m2p-eval" in text and "interpolated_joint_frames: 1" in text


def test_import_pose_errors(tmp_path, capsys):
    assert (
        main(["import-pose", str(tmp_path / "none"), "--fps", "30", "-o", str(tmp_path / "x.csv")])
        == 2
    )
    assert "does not exist" in capsys.readouterr().err and not (tmp_path / "x.csv").exists()
