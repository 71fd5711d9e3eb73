"""The ``# key: value`` header every output carries: written and read by one module, and every
CSV with it is still a table to ``pandas.read_csv(path, comment="#")``."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd

from m2p_eval.cli import main
from m2p_eval.pose.joints import POSE_COLUMNS
from m2p_eval.pose.pose_file import read_pose_csv, write_pose_csv
from m2p_eval.provenance import file_sha256, header_text, parse_header, read_header, strip_header
from m2p_eval.study import ManifestRow, write_manifest
from m2p_eval.study.manifest import COLUMNS, SIDE_COLUMNS
from tests.analysis.test_analyze import paper_sized


def test_header_round_trip_keeps_each_value_on_one_line(tmp_path):
    provenance = {"made_by": "m2p-eval test", "note": "two\nlines  and\tspaces", "empty": ""}
    text = header_text(provenance) + "a,b\n1,2\n"
    assert text.splitlines()[1] == "# note: two lines and spaces"
    path = tmp_path / "t.csv"
    path.write_text(text)
    assert read_header(path) == {
        "made_by": "m2p-eval test",
        "note": "two lines and spaces",
        "empty": "",
    }
    assert strip_header(text) == (read_header(path), "a,b\n1,2\n")
    assert parse_header(["# free text", "# k: v: w", "x,y"]) == {"k": "v: w"}
    assert pd.read_csv(path, comment="#").to_dict("list") == {"a": [1], "b": [2]}


def test_file_sha256_is_the_sha256_of_the_bytes(tmp_path):
    data = np.random.default_rng(0).bytes(3 << 20)  # more than one 1 MiB block
    (tmp_path / "blob").write_bytes(data)
    assert file_sha256(tmp_path / "blob") == hashlib.sha256(data).hexdigest()


def test_pose_csv_manifest_and_per_piece_read_as_tables(tmp_path):
    xy = np.arange(3 * 16, dtype=float).reshape(3, 8, 2)
    pose = write_pose_csv(tmp_path / "pose.csv", xy, 30.0, {"made_by": "m2p-eval test"})
    table = pd.read_csv(pose, comment="#")
    assert list(table.columns) == ["frame", *POSE_COLUMNS] and len(table) == 3
    assert read_header(pose) == {"made_by": "m2p-eval test", "fps": "30.0"}
    np.testing.assert_array_equal(read_pose_csv(pose, 30.0).xy, xy)

    row = ManifestRow("abc123", "P1", "human", "A", "t", 1.5, 15.0, "abc123.mp4", "0" * 64, "")
    manifest = write_manifest(tmp_path / "manifest.csv", [row], {"made_by": "m2p-eval render"})
    table = pd.read_csv(manifest, comment="#", dtype=str, keep_default_na=False)
    assert list(table.columns) == list(COLUMNS[: -len(SIDE_COLUMNS)])  # a rating study: no sides
    assert table.stimulus_id.tolist() == ["abc123"]
    assert read_header(manifest) == {"made_by": "m2p-eval render"}

    paper_sized(tmp_path / "results.csv", pieces=6)
    assert (
        main(
            ["analyze", str(tmp_path / "results.csv"), "-o", str(tmp_path / "a"), "--format", "md"]
        )
        == 0
    )
    per_piece = pd.read_csv(tmp_path / "a" / "per_piece.csv", comment="#")
    assert len(per_piece) == 6 and {"piece", "p_value", "statistic"} <= set(per_piece.columns)
    assert read_header(tmp_path / "a" / "per_piece.csv")["made_by"].startswith("m2p-eval ")
