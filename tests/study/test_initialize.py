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


def _ids(path) -> list[str]:
    return [piece.piece_id for piece in read_study(path).pieces]


def test_pieces_n_draws_that_many_with_the_seed_from_midi_performances(
    data_and_model, asap_dir, tmp_path, capsys
):
    """``--pieces 4`` on a folder of MIDI performances (the ASAP sample: 16) writes 4 of its
    pieces, in their order, says which; the same seed draws the same ones, another seed others."""
    _, model = data_and_model
    init = ["study", "init", str(asap_dir), "--model", str(model)]
    assert main([*init, "-o", str(tmp_path / "all.toml")]) == 0
    every = _ids(tmp_path / "all.toml")
    assert len(every) == len(list(asap_dir.rglob("*.mid"))) == 16
    capsys.readouterr()
    assert main([*init, "-o", str(tmp_path / "four.toml"), "--pieces", "4"]) == 0
    four = _ids(tmp_path / "four.toml")
    said = capsys.readouterr().out
    assert f"chose 4 of 16 pieces (seed 0): {', '.join(four)}" in said
    assert "4 performances" in said
    assert len(set(four)) == 4 and four == [piece for piece in every if piece in four]
    assert main([*init, "-o", str(tmp_path / "again.toml"), "--pieces", "4"]) == 0
    assert (tmp_path / "again.toml").read_bytes() == (tmp_path / "four.toml").read_bytes()
    assert main([*init, "-o", str(tmp_path / "other.toml"), "--pieces", "4", "--seed", "1"]) == 0
    assert set(_ids(tmp_path / "other.toml")) != set(four)


def test_piece_names_pieces_by_id_or_path_and_bad_choices_are_refused(
    data_and_model, asap_dir, tmp_path, capsys
):
    _, model = data_and_model
    init = ["study", "init", str(asap_dir), "--model", str(model), "-o", str(tmp_path / "s.toml")]
    first = next(iter(sorted(asap_dir.rglob("*.mid"))))
    path = first.relative_to(asap_dir).with_suffix("").as_posix()  # Bach/Fugue/bwv_854/LuA01M
    by_id = "Chopin_Etudes_op_10_4_ADIG02"
    assert main([*init, "--piece", by_id, "--piece", path]) == 0
    assert _ids(tmp_path / "s.toml") == [path.replace("/", "_"), by_id]
    refusals = {
        "--piece nothing: ": ["--piece", "nothing"],
        "--pieces 17: expected a number from 1 to 16": ["--pieces", "17"],
        "--pieces 2: expected a number from 1 to 1": ["--piece", by_id, "--pieces", "2"],
        "--pieces 0: expected a number of pieces": ["--pieces", "0"],
        "--performer, --take and --unseen are for a data set": ["--performer", "A"],
    }
    (tmp_path / "s.toml").unlink()
    for message, options in refusals.items():
        assert main([*init, *options]) == 2, options
        said = capsys.readouterr().err
        assert message in said and "Traceback" not in said, said
        assert not (tmp_path / "s.toml").exists()


def test_a_data_sets_pieces_are_chosen_by_piece_or_id_then_drawn(data_and_model, tmp_path):
    data, model = data_and_model
    every = init_study(data, tmp_path / "all.toml", {"generated": str(model)}).study
    ids = [piece.piece_id for piece in every.pieces]
    assert len(ids) == 4  # two performers x two pieces
    one_piece = PieceChoice(pieces=["P01"])
    chosen = init_study(data, tmp_path / "p01.toml", {"generated": str(model)}, choice=one_piece)
    assert [p.piece_id for p in chosen.study.pieces] == [i for i in ids if i.endswith("_P01")]
    drawn = PieceChoice(pieces=["P01", ids[1]], count=2)
    two = init_study(data, tmp_path / "two.toml", {"generated": str(model)}, choice=drawn)
    assert two.offered == 3 and len(two.study.pieces) == 2
    assert {p.piece_id for p in two.study.pieces} <= {i for i in ids if i.endswith("_P01")} | {
        ids[1]
    }
