"""The study file: one reader with one set of rules, a writer whose text reads back, and
``study init`` taking the frame rate and size from the model and the data set."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from m2p_eval.cli import main
from m2p_eval.data.virtual_pianist import SynthConfig, synthesize_dataset
from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import MIDI2Pose
from m2p_eval.pose.normalization import Normalization
from m2p_eval.study import Workspace, read_manifest, read_study, study_text
from m2p_eval.survey.config import read_survey_config
from tests.helpers import SMALL_MODEL, tiny_survey_study


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_the_written_text_reads_back_with_every_value(tmp_path):
    (tmp_path / "a.mid").write_bytes(b"")
    text = study_text(
        "s",
        3,
        "model.pt",
        [{"id": "P1", "performer": "A", "take": "t1", "midi": "a.mid", "pose": "", "beats": ""}],
        clip_s=7.5,
        fps=25.0,
        width=640,
        height=360,
    )
    study = read_study(write(tmp_path / "study.toml", text))
    assert (study.name, study.seed, study.clip_s, study.fps) == ("s", 3, 7.5, 25.0)
    assert (study.width, study.height, study.model) == (640, 360, tmp_path / "model.pt")
    assert [(p.piece_id, p.midi, p.pose) for p in study.pieces] == [
        ("P1", tmp_path / "a.mid", None)
    ]
    assert (study.survey.replays, study.survey.languages) == (0, ("en", "ja"))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[study]\nseed = 1.5\n", "[study] seed = 1.5; expected a whole number from 0 to"),
        ("[study]\nseed = -1\n", "[study] seed = -1; expected a whole number"),
        ("[study]\nfps = 0\n", "[study] fps = 0; expected a number from 1 to 240"),
        ("[study]\nwidth = 721\n", "width and height must be even"),
        ("[study]\nclip = 3\n", "[study] has the unknown key(s) clip"),
        ("[studdy]\n", "unknown table(s) studdy"),
        ('[study]\nconditions = ["human", "no beats"]\n', "expected a list of unique names"),
        ('[study]\nconditions = ["human", "human"]\n', "expected a list of unique names"),
        (
            '[study]\nconditions = ["human", "beats"]\n[study.models]\nrobot = "r.pt"\n',
            "[study.models] names 'robot', which is not one of the generated conditions ['beats']",
        ),
        ('[study.models]\nhuman = "r.pt"\n', "names 'human', which is not one of the generated"),
        ('[study]\ndesign = "pairs"\n', "design = 'pairs'; expected one of rating, preference"),
        (
            '[study]\nconditions = ["human"]\ndesign = "preference"\n',
            "compares conditions side by side; expected at least two conditions",
        ),
        ("[survey]\nreplay = 1\n", "[survey] has the unknown key(s) replay"),
        ('[[pieces]]\nid = "a"\n[[pieces]]\nid = "a"\n', "piece id(s) a appear twice"),
        ("[study\n", "is not valid TOML"),
    ],
)
def test_bad_values_are_one_sentence_naming_table_and_key(tmp_path, text, message):
    path = write(tmp_path / "study.toml", text)
    with pytest.raises(InputError) as error:
        read_study(path)
    assert message in str(error.value) and str(path) in str(error.value)


def test_a_float_seed_is_refused_by_render_and_by_the_survey_alike(tmp_path, capsys):
    study = tiny_survey_study(tmp_path, pieces=2)
    write(study, study.read_text().replace("seed = 7", "seed = 7.0"))
    errors = []
    for argv in (["render", str(study)], ["serve", str(study), "--port", "1"]):
        assert main(argv) == 2
        errors.append(capsys.readouterr().err.strip())
    expected = f"m2p-eval: error: {study} [study] seed = 7.0; expected a whole number from 0 to"
    assert all(e.startswith(expected) and len(e.splitlines()) == 1 for e in errors), errors


def test_render_checks_the_files_the_survey_does_not_need(tmp_path):
    """A survey runs where the performances are not; render needs every one of them."""
    study = tiny_survey_study(tmp_path, pieces=2)
    text = study.read_text().replace(
        'conditions = ["human", "generated"]', 'conditions = ["human"]'
    )
    write(study, text + '\n[[pieces]]\nid = "P1"\nmidi = "gone.mid"\npose = "gone.csv"\n')
    assert len(read_survey_config(study).of_kind("trial")) == 4
    with pytest.raises(InputError, match=r"\(P1\) midi: .*gone.mid does not exist"):
        read_study(study).check_render_inputs()


def test_the_workspace_is_beside_the_study_file(tmp_path):
    workspace = Workspace.of(tmp_path / "exp" / "study.toml")
    assert workspace.manifest() == tmp_path / "exp" / "stimuli" / "manifest.csv"
    assert workspace.manifest(tmp_path / "clips") == tmp_path / "clips" / "manifest.csv"
    assert workspace.database_url == f"sqlite:///{(tmp_path / 'exp' / 'survey' / 'survey.sqlite')}"


@pytest.mark.slow  # trains and renders
def test_study_init_takes_25_fps_from_the_model_and_data_and_render_accepts_it(tmp_path, capsys):
    data = tmp_path / "data"
    config = SynthConfig(performers=2, pieces=1, takes_min=1, takes_max=1, fps=25.0, bars=(6, 6))
    synthesize_dataset(data, config, progress=False)
    model = tmp_path / "model25.pt"
    network = MIDI2Pose(SMALL_MODEL.__class__(**{**SMALL_MODEL.to_dict(), "fps": 25.0})).eval()
    Checkpoint(network, Normalization(360, 240, 80)).save(model)
    study = tmp_path / "study.toml"
    argv = ["study", "init", str(data), "--model", str(model), "-o", str(study), "--clip-s", "2"]
    assert main(argv) == 0
    assert "720x480 px at 25 fps" in capsys.readouterr().out
    text = study.read_text()
    assert "\nfps = 25 " in text and "\nwidth = 720 " in text and "\nheight = 480 " in text
    assert read_study(study).fps == 25.0
    quick = re.sub(r"(?m)^(practice_trials|generated_checks) = \d+", r"\1 = 0", text)
    quick = quick.replace("sound_check = true", "sound_check = false")
    study.write_text(quick)  # the stimuli alone: this test is about the frame rate
    assert main(["render", str(study)]) == 0
    rows = read_manifest(Workspace.of(study).manifest())
    assert len(rows) == 4 and {r.kind for r in rows} == {"stimulus"}
    assert all(abs(r.duration_s - 2.0) < 1e-9 for r in rows)

    other = tmp_path / "model30.pt"
    Checkpoint(MIDI2Pose(SMALL_MODEL).eval(), Normalization(360, 240, 80)).save(other)
    assert (
        main(["study", "init", str(data), "--model", str(other), "-o", str(tmp_path / "x.toml")])
        == 2
    )
    err = capsys.readouterr().err
    assert "runs at 30 fps but the takes" in err and not (tmp_path / "x.toml").exists()


def test_study_init_takes_the_frame_size_from_the_background(tmp_path, capsys, reference_dir):
    from tests.helpers import small_virtual_pianist

    data = small_virtual_pianist(tmp_path / "data", pieces=1)
    model = tmp_path / "model.pt"
    Checkpoint(MIDI2Pose(SMALL_MODEL).eval(), Normalization(360, 240, 80)).save(model)
    import cv2
    import numpy as np

    still = tmp_path / "camera.png"
    cv2.imwrite(str(still), np.zeros((361, 641, 3), np.uint8))  # odd sizes: H.264 needs even
    study = tmp_path / "study.toml"
    argv = ["study", "init", str(data), "--model", str(model), "-o", str(study)]
    assert main([*argv, "--background", str(still)]) == 0
    assert (read_study(study).width, read_study(study).height) == (640, 360)
    assert main(argv) == 0  # no background: the data set's camera frame (dataset.json)
    assert (read_study(study).width, read_study(study).height) == (720, 480)


@pytest.mark.parametrize(
    "models",
    [["--model", "human=a.pt"], ["--model", "x=a.pt", "--model", "x=b.pt"], ["--model", "x="]],
)
def test_study_init_refuses_a_model_it_cannot_name(models, tmp_path, capsys):
    argv = ["study", "init", str(tmp_path), "-o", str(tmp_path / "s.toml"), *models]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert "expected CKPT or NAME=CKPT, each name once and not 'human'" in error
    assert "Traceback" not in error and not (tmp_path / "s.toml").exists()
