"""The command line: every subcommand documented with an example; bad input is one sentence, exit 2."""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from inspect import signature
from pathlib import Path

import mido
import pytest

from m2p_eval import cli
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.cli import build_parser, main
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.config import TrainConfig
from m2p_eval.model.network import MIDI2Pose, ModelConfig
from m2p_eval.pose.importers import read_pose
from m2p_eval.pose.joints import POSE_COLUMNS
from m2p_eval.pose.normalization import Normalization
from tests.helpers import write_notes_midi
from tests.pose.test_importers import person, write_frame

HEAVY = ("torch", "scipy", "pandas", "matplotlib", "cv2", "flask", "sqlalchemy")


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (group,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(group.choices)


def every_command() -> dict[str, argparse.ArgumentParser]:
    """Every command's parser, bench's targets as 'bench model' and so on."""
    commands = subparsers(build_parser())
    for target, parser in subparsers(commands["bench"]).items():
        commands[f"bench {target}"] = parser
    return commands


def test_the_registry_lists_every_command_in_flow_order_each_with_an_example(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    listing = capsys.readouterr().out
    places = [re.search(rf"^    {name}( |$)", listing, re.M).start() for name in cli.COMMANDS]
    assert places == sorted(places)  # --help lists them as the registry does: the study's flow
    benches = {"bench video", "bench model", "bench stimuli", "bench survey", "bench live"}
    assert set(every_command()) == {*cli.COMMANDS, *benches}
    for command in every_command():
        with pytest.raises(SystemExit) as exit_info:
            main([*command.split(), "--help"])
        assert exit_info.value.code == 0
        text = capsys.readouterr().out
        assert "example:" in text and f"m2p-eval {command}" in text, command


def test_cli_declares_no_option():
    source = Path(cli.__file__).read_text()
    assert ".add_argument(" not in source.replace('parser.add_argument("--version"', "")
    assert ".add_parser(" not in source


@pytest.mark.parametrize("command", ["", *cli.COMMANDS, "bench model"])
def test_help_imports_nothing_heavy(command):
    """--help stays fast: building any command's parser imports no heavy library."""
    code = (
        "import sys; from m2p_eval.cli import build_parser; "
        f"build_parser({command.split()[0] if command else None!r}).format_help(); "
        f"print([m for m in {HEAVY!r} if m in sys.modules])"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "[]", command


def test_every_stated_default_is_the_one_used():
    """A help text that names a default names the parser's own (through %(default)s), and a
    default the parser uses is in its help."""
    for command, parser in every_command().items():
        for action in parser._actions:
            if action.help is None or action.option_strings == ["-h", "--help"]:
                continue
            if action.default not in (None, False, argparse.SUPPRESS) and not action.required:
                assert "%(default)s" in action.help, (command, action.dest)
            rendered = action.help % {"default": action.default, "prog": "m2p-eval"}
            if "(default " in rendered and action.default not in (None, False):
                assert f"default {action.default}" in rendered or (
                    f"default: {action.default}" in rendered
                ), (command, action.dest)


def defaults(command: str) -> dict[str, object]:
    return {a.dest: a.default for a in every_command()[command]._actions}


def test_command_line_defaults_are_the_library_defaults():
    training, network, analysis = TrainConfig(), ModelConfig(), AnalysisSettings()
    for command in ("train", "experiment"):
        got = defaults(command)
        assert (got["epochs"], got["lr"], got["lr_decay"], got["beta"]) == (
            training.epochs,
            training.learning_rate,
            training.lr_decay,
            training.beta,
        )
        assert (got["chunk_frames"], got["batch_takes"], got["seed"], got["device"]) == (
            training.chunk_frames,
            training.batch_takes,
            training.seed,
            training.device,
        )
        assert got["tau"] == network.window_half
    got = defaults("analyze")
    for field in ("alpha", "correction", "zero_method", "fast_ms", "power_difference"):
        assert got[field] == getattr(analysis, field), field
    assert (got["simulations"], got["seed"]) == (analysis.simulations, analysis.seed)
    read_pose_default = signature(read_pose).parameters["min_confidence"].default
    assert defaults("import-pose")["min_confidence"] == read_pose_default
    assert defaults("inspect")["min_confidence"] == read_pose_default


def test_min_confidence_means_the_same_in_inspect_and_import_pose(tmp_path, capsys):
    """A point scored 0.07 is kept by both commands' default (0.05), missing for both at 0.1."""
    folder = tmp_path / "json"
    for k in range(4):
        points = person(25, offset=100 + k, confidence=0.8)
        if k == 2:
            points[2] = 0.07  # the nose (head): above the default floor, below 0.1
        write_frame(folder, k, [points])
    for floor, missing in ((None, 0), ("0.1", 1)):
        option = [] if floor is None else ["--min-confidence", floor]
        assert main(["inspect", str(folder), *option]) == 0
        inspected = capsys.readouterr().out
        out = tmp_path / f"pose-{floor}.csv"
        assert main(["import-pose", str(folder), "--fps", "30", "-o", str(out), *option]) == 0
        imported = capsys.readouterr().out
        assert f"interpolated joint-frames: {missing} of 32" in inspected
        assert f"; {missing} joint-frames" in imported, imported


def test_generate_help_states_the_online_delay():
    text = " ".join(every_command()["generate"].format_help().split())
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
