"""The manifest: ids that reveal nothing, a round trip, clear errors."""

from __future__ import annotations

import pytest

from m2p_eval.errors import InputError
from m2p_eval.study import ManifestRow, read_manifest, stimulus_id, write_manifest


def test_ids_are_reproducible_distinct_and_keyed_by_the_seed():
    ids = {
        stimulus_id("study", 0, f"P{i:02d}", c) for i in range(16) for c in ("human", "generated")
    }
    assert len(ids) == 32 and all(len(i) == 12 and int(i, 16) >= 0 for i in ids)
    assert stimulus_id("study", 0, "P01", "human") == stimulus_id("study", 0, "P01", "human")
    assert stimulus_id("study", 1, "P01", "human") != stimulus_id("study", 0, "P01", "human")
    assert "P01" not in stimulus_id("study", 0, "P01", "human")


def rows():
    return [
        ManifestRow(
            stimulus_id("s", 0, "P01", c),
            "P01",
            c,
            "A",
            "A_P01_t1",
            12.5,
            15.0,
            f"{stimulus_id('s', 0, 'P01', c)}.mp4",
            "ab" * 32,
            "cd" * 32,
        )
        for c in ("human", "generated")
    ]


def test_round_trip_sorted_by_id_with_provenance(tmp_path):
    path = write_manifest(
        tmp_path / "manifest.csv", rows(), {"made_by": "m2p-eval test", "seed": "0"}
    )
    text = path.read_text()
    assert text.startswith(
        "# made_by: m2p-eval test\n# seed: 0\nstimulus_id,piece,condition,performer,take,start_s"
    )
    back = read_manifest(path)
    assert back == sorted(rows(), key=lambda r: r.stimulus_id)


def test_bad_manifests(tmp_path):
    path = tmp_path / "manifest.csv"
    with pytest.raises(InputError, match="render the study first"):
        read_manifest(path)
    path.write_text("stimulus_id,piece\nx,P01\n")
    with pytest.raises(InputError, match="lacks the column"):
        read_manifest(path)
    write_manifest(path, rows(), {})
    path.write_text(path.read_text().replace(",generated,", ",no beats!,"))
    with pytest.raises(InputError, match="row [23]: condition 'no beats!'; expected a condition"):
        read_manifest(path)
    path.write_text(path.read_text().replace(",no beats!,", ",nobeats,"))
    assert {row.condition for row in read_manifest(path)} == {"human", "nobeats"}  # any system
