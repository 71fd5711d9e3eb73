"""The command line: every subcommand documented with an example; bad input is one sentence, exit 2."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import mido
import pytest

from m2p_eval.cli import build_parser, main
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import MIDI2Pose, ModelConfig
from m2p_eval.pose.joints import POSE_COLUMNS
from m2p_eval.pose.normalization import Normalization
from tests.helpers import write_notes_midi

COMMANDS = [
    "import-weights",
    "generate",
    "synth-data",
    "train",
    "experiment",
    "evaluate",
    "inspect",
    "bench",
]


def test_help_lists_every_command_and_each_has_an_example(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    listing = capsys.readouterr().out
    for command in COMMANDS:
        assert command in listing
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        assert "example:" in text and f"m2p-eval {command}" in text


def test_generate_help_states_the_online_delay():
    text = " ".join(
        build_parser()._subparsers._group_actions[0].choices["generate"].format_help().split()
    )
    assert "33 frames = 1.1 s" in text


@pytest.fixture()
def beat_checkpoint(tmp_path) -> Path:
    path = tmp_path / "beats.pt"
    Checkpoint(MIDI2Pose(ModelConfig()).eval(), Normalization(300, 250, 80)).save(path)
    return path


@pytest.fixture()
def good_midi(tmp_path) -> Path:
    return write_notes_midi(tmp_path / "good.mid", [(0.0, 1.0, 60, 70), (1.0, 2.5, 64, 70)])


def run_bad(capsys, argv: list[str]) -> str:
    """Run the CLI expecting exit 2 and one sentence on stderr; return it."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("m2p-eval: error: ")
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def bad_midi_files(tmp_path: Path, good_midi: Path) -> dict[str, Path]:
    text = tmp_path / "text.mid"
    text.write_text("this is not MIDI\n")
    truncated = tmp_path / "truncated.mid"
    truncated.write_bytes(good_midi.read_bytes()[:30])
    silent = tmp_path / "silent.mid"
    midi = mido.MidiFile(type=0)
    midi.tracks.append(
        mido.MidiTrack(
            [
                mido.MetaMessage("set_tempo", tempo=500000),
                mido.Message("control_change", control=64, value=127),
            ]
        )
    )
    midi.save(silent)
    return {"not MIDI": text, "truncated": truncated, "no notes": silent}


@pytest.mark.parametrize("case", ["not MIDI", "truncated", "no notes"])
def test_bad_midi_is_one_sentence_and_leaves_no_output(
    capsys, tmp_path, good_midi, beat_checkpoint, case
):
    path = bad_midi_files(tmp_path, good_midi)[case]
    out = tmp_path / "pose.csv"
    err = run_bad(capsys, ["generate", str(beat_checkpoint), str(path), "-o", str(out)])
    assert path.name in err
    assert not out.exists()
    assert path.name in run_bad(capsys, ["inspect", str(path)])


def write_pose_csv_text(path: Path, header: list[str], rows: list[list[str]], comments=()) -> Path:
    lines = [f"# {c}" for c in comments] + [",".join(header)] + [",".join(r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_pose_file_errors(capsys, tmp_path):
    good_row = [str(v) for v in range(16)]
    wrong = write_pose_csv_text(
        tmp_path / "wrong.csv",
        ["frame", *POSE_COLUMNS[:-1], "l_wrist_z"],
        [["0", *good_row], ["1", *good_row]],
    )
    assert "l_wrist_y" in run_bad(capsys, ["inspect", str(wrong)])
    nan_row = good_row.copy()
    nan_row[3] = "nan"
    nans = write_pose_csv_text(
        tmp_path / "nans.csv", ["frame", *POSE_COLUMNS], [["0", *good_row], ["1", *nan_row]]
    )
    err = run_bad(capsys, ["inspect", str(nans)])
    assert "nans.csv" in err and POSE_COLUMNS[3] in err
    rate = write_pose_csv_text(
        tmp_path / "rate.csv", ["frame", *POSE_COLUMNS], [["0", *good_row]], comments=["fps: 25"]
    )
    err = run_bad(capsys, ["inspect", str(rate), "--fps", "30"])
    assert "rate.csv" in err and "25" in err


def test_beat_file_out_of_order(capsys, tmp_path, good_midi, beat_checkpoint):
    beats = tmp_path / "beats.txt"
    beats.write_text("0.5\t0.5\tdb\n1.0\t1.0\tb\n0.9\t0.9\tb\n")
    err = run_bad(
        capsys,
        [
            "generate",
            str(beat_checkpoint),
            str(good_midi),
            "--beats",
            str(beats),
            "-o",
            str(tmp_path / "o.csv"),
        ],
    )
    assert "beats.txt" in err and "3" in err  # the file and its line
    assert not (tmp_path / "o.csv").exists()


def test_not_a_checkpoint(capsys, tmp_path, good_midi):
    fake = tmp_path / "fake.pt"
    fake.write_text("nope")
    assert "fake.pt" in run_bad(
        capsys, ["generate", str(fake), str(good_midi), "-o", str(tmp_path / "o.csv")]
    )


def test_bad_weight_files_for_import(capsys, tmp_path, reference_dir):
    bad_scale = tmp_path / "scale.txt"
    bad_scale.write_text("1.0\n2.0\n")
    err = run_bad(
        capsys,
        [
            "import-weights",
            str(reference_dir / "weights.npz"),
            "--scale",
            str(bad_scale),
            "-o",
            str(tmp_path / "a.pt"),
        ],
    )
    assert "scale.txt" in err
    assert not (tmp_path / "a.pt").exists()


def test_the_installed_console_script_exits_2_without_a_traceback(tmp_path):
    script = shutil.which("m2p-eval") or str(Path(sys.executable).parent / "m2p-eval")
    bad = tmp_path / "bad.mid"
    bad.write_text("hello")
    result = subprocess.run(
        [script, "inspect", str(bad)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and "bad.mid" in result.stderr
