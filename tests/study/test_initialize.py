"""``init_study``: the library behind ``m2p-eval study init``, which writes the same file."""

from __future__ import annotations

import pytest

from m2p_eval.cli import main
from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import MIDI2Pose
from m2p_eval.pose.normalization import Normalization
from m2p_eval.study import read_study
from m2p_eval.study.initialize import PieceChoice, init_study
from tests.helpers import SMALL_MODEL, small_virtual_pianist


@pytest.fixture(scope="module")
def data_and_model(tmp_path_factory):
    root = tmp_path_factory.mktemp("init")
    data = small_virtual_pianist(root / "data", pieces=2)
    model = root / "model.pt"
    Checkpoint(MIDI2Pose(SMALL_MODEL).eval(), Normalization(360, 240, 80)).save(model)
    return data, model


def test_the_command_and_the_function_write_the_same_file(data_and_model, tmp_path, capsys):
    data, model = data_and_model
    by_command, by_function = tmp_path / "command.toml", tmp_path / "function.toml"
    argv = ["study", "init", str(data), "--model", f"beats={model}", "--model", f"flat={model}"]
    argv += ["--design", "preference", "--clip-s", "4", "--seed", "7", "--take", "1"]
    assert main([*argv, "-o", str(by_command), "--name", "same"]) == 0
    made = init_study(
        data,
        by_function,
        {"beats": str(model), "flat": str(model)},
        name="same",
        seed=7,
        clip_s=4.0,
        design="preference",
        choice=PieceChoice(take=1),
    )
    assert by_command.read_bytes() == by_function.read_bytes()
    assert made.study.conditions == ("human", "beats", "flat") and made.study.seed == 7
    assert f"{made.width}x{made.height} px" in capsys.readouterr().out


def test_survey_values_and_texts_are_written_and_read_back(data_and_model, tmp_path):
    data, model = data_and_model
    values = {"min_watch_fraction": 0.0, "sound_check": False, "ids_from_prolific": True}
    texts = {"en": {"title": "A demo"}, "ja": {"title": "デモ"}}
    path = tmp_path / "study.toml"
    made = init_study(data, path, {"generated": str(model)}, survey=values, texts=texts)
    survey = read_study(path).survey
    assert (survey.min_watch_fraction, survey.sound_check, survey.ids_from_prolific) == (
        0.0,
        False,
        True,
    )
    assert survey.generated_checks == 2  # not given: what study init writes
    assert (survey.texts["en"]["title"], survey.texts["ja"]["title"]) == ("A demo", "デモ")
    assert made.study.survey == survey


def test_unseen_without_a_model_is_refused(data_and_model, tmp_path):
    data, _ = data_and_model
    with pytest.raises(InputError, match="--unseen needs --model"):
        init_study(data, tmp_path / "s.toml", choice=PieceChoice(unseen=True))
    assert not (tmp_path / "s.toml").exists()
