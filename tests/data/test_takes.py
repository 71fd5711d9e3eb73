"""Data sets of takes: takes.csv checked row by row, takes loaded onto the pose's frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from m2p_eval.data.takes import fingerprint, load_take, read_takes, select_takes
from m2p_eval.errors import InputError
from m2p_eval.pose.pose_file import write_pose_csv
from tests.helpers import write_notes_midi

HEADER = "take_id,performer,piece,midi,pose,beats,fps\n"


def make_take(
    root: Path,
    name: str,
    seconds: float = 4.0,
    fps: float = 30.0,
    pose_fps_comment: float | None = None,
):
    """A MIDI, a beat file and a pose following the notes, written under root."""
    notes = [(0.5 * k, 0.5 * k + 0.4, 60 + k % 12, 64) for k in range(int(seconds * 2) - 1)]
    write_notes_midi(root / f"{name}.mid", notes)
    beats = "".join(
        f"{0.5 * k}\t{0.5 * k}\t{'db' if k % 3 == 0 else 'b'}\n" for k in range(int(seconds * 2))
    )
    (root / f"{name}_beats.txt").write_text(beats)
    n = int(seconds * fps)
    t = np.arange(n) / fps
    xy = np.stack(
        [
            np.stack([300 + 10 * j + 5 * np.sin(t + j), 200 + 8 * j + 3 * np.cos(t)], -1)
            for j in range(8)
        ],
        1,
    )
    write_pose_csv(root / f"{name}.csv", xy, pose_fps_comment or fps, {"made_by": "test"})
    return f"{name},A,P1,{name}.mid,{name}.csv,{name}_beats.txt,{fps:g}\n"


def test_reads_takes_and_loads_them_on_the_pose_frames(tmp_path):
    rows = make_take(tmp_path, "t1") + make_take(tmp_path, "t2")
    (tmp_path / "takes.csv").write_text(HEADER + rows)
    takes = read_takes(tmp_path)
    assert [t.take_id for t in takes] == ["t1", "t2"]
    item = load_take(takes[0], 30.0)
    assert (
        item.n_frames == 120
        and item.piano_roll.shape == (128, 120)
        and item.metric.shape == (3, 120)
    )
    assert np.allclose(item.target.reshape(-1, 2).mean(0), 0, atol=1e-6)
    assert np.isclose(item.target.std(), 1.0, atol=1e-5)
    assert item.metric[0, 0] == 1  # the first beat is a downbeat
    assert select_takes(takes, pieces=["P1"], exclude_pieces=["P1"]) == []
    assert len(fingerprint(takes)) == 64 and fingerprint(takes) != fingerprint(takes[:1])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("take_id,performer,piece,midi,pose\n", "lacks the column"),
        (HEADER, "lists no takes"),
        (
            HEADER + "t1,A,P1,missing.mid,t1.csv,,30\n",
            "row 2: the midi file missing.mid does not exist",
        ),
        (HEADER + "t1,A,P1,t1.mid,t1.csv,,thirty\n", "row 2: fps 'thirty'"),
        (
            HEADER + "t1,A,P1,t1.mid,t1.csv,,30\nt1,A,P1,t1.mid,t1.csv,,30\n",
            "row 3: take_id 't1' appears twice",
        ),
        (HEADER + "t1,A,P1,t1.mid,t1.csv,,30\nt2,A,P1,t1.mid,t1.csv,,25\n", "mixes frame rates"),
    ],
)
def test_bad_takes_csv(tmp_path, content, message):
    make_take(tmp_path, "t1")
    (tmp_path / "takes.csv").write_text(content)
    with pytest.raises(InputError, match=message):
        read_takes(tmp_path)


def test_a_pose_at_another_frame_rate_is_caught(tmp_path):
    # the pose holds 15 frames a second but is labelled 30: it covers half the performance
    rows = make_take(tmp_path, "t1", seconds=8.0, fps=15.0, pose_fps_comment=30.0).replace(
        ",15\n", ",30\n"
    )
    (tmp_path / "takes.csv").write_text(HEADER + rows)
    with pytest.raises(InputError, match="is the fps right"):
        load_take(read_takes(tmp_path)[0], 30.0)
    # and a pose file whose own '# fps:' disagrees with takes.csv
    rows = make_take(tmp_path, "t2", fps=15.0).replace(",15\n", ",30\n")
    (tmp_path / "takes.csv").write_text(HEADER + rows)
    with pytest.raises(InputError, match="says '# fps: 15.0' but is being read at 30.0"):
        load_take(read_takes(tmp_path)[0], 30.0)


def test_a_take_at_another_rate_than_the_model(tmp_path):
    (tmp_path / "takes.csv").write_text(HEADER + make_take(tmp_path, "t1", fps=25.0))
    with pytest.raises(InputError, match="the model runs at 30 fps"):
        load_take(read_takes(tmp_path)[0], 30.0)


def test_takes_are_appended_whatever_their_ids_hold_and_the_header_is_kept(tmp_path):
    """A ``#`` in a take id is the id's, not a comment; the file's own ``#`` lines stay."""
    from m2p_eval.data.takes import append_take, listed_takes, takes_table

    row = {"performer": "me", "piece": "etude", "midi": "a.mid", "pose": "a.csv", "beats": "",
           "fps": "30", "source": "test"}  # fmt: skip
    append_take(tmp_path, {"take_id": "etude #4", **row}, "# made_by: first\n")
    append_take(tmp_path, {"take_id": "second", **row, "offset_s": "1.5"}, "# made_by: second\n")
    assert listed_takes(tmp_path) == {"etude #4", "second"}
    header, table = takes_table(tmp_path / "takes.csv")
    assert header == "# made_by: first\n# made_by: second\n"
    assert list(table["piece"]) == ["etude", "etude"] and list(table["offset_s"]) == ["", "1.5"]
    with pytest.raises(InputError, match="already lists the take second"):
        append_take(tmp_path, {"take_id": "second", **row}, "")
