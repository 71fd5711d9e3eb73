"""Training: the loss falls, the best validation epoch is kept, a seed gives the same model."""

from __future__ import annotations

import csv

import pandas as pd
import pytest
import torch

from m2p_eval.cli import main
from m2p_eval.data.takes import load_takes, read_takes
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.train import TrainConfig, mean_absolute_error, split_validation, train_model
from m2p_eval.provenance import read_header
from tests.helpers import SMALL_MODEL, small_virtual_pianist

SMALL = SMALL_MODEL


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("vp")
    small_virtual_pianist(root)
    return root


@pytest.fixture(scope="module")
def loaded(small_data):
    return load_takes(read_takes(small_data), 30.0, progress=False)


def test_validation_split_holds_one_take_of_each_performer_and_piece(loaded):
    train, validation = split_validation(loaded, seed=0)
    assert len(validation) == 4 and len(train) == len(loaded) - 4
    assert {(d.take.performer, d.take.piece) for d in validation} == {
        (p, q) for p in "AB" for q in ("P01", "P02")
    }
    assert [d.take.take_id for d in split_validation(loaded, seed=0)[1]] == [
        d.take.take_id for d in validation
    ]


def test_training_learns_and_keeps_the_best_epoch(loaded, tmp_path):
    train, validation = split_validation(loaded, seed=0)
    log = tmp_path / "log.csv"
    checkpoint = train_model(
        train,
        validation,
        SMALL,
        TrainConfig(epochs=4, chunk_frames=60, batch_takes=4),
        log_path=log,
        progress=False,
    )
    with log.open() as stream:
        rows = list(csv.DictReader(line for line in stream if not line.startswith("#")))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3, 4]
    maes = [float(r["validation_mae"]) for r in rows]
    assert maes[-1] < maes[0] < 1.0  # it learns: below the error of always answering the mean pose
    best = checkpoint.history["best_epoch"]
    assert maes[best - 1] == min(maes)
    # the returned weights are the best epoch's, not the last one's
    assert mean_absolute_error(checkpoint.model, checkpoint.settings, validation) == pytest.approx(
        min(maes), abs=1e-5
    )


def test_the_same_seed_gives_the_same_model_and_another_seed_does_not(loaded, tmp_path):
    train, validation = split_validation(loaded, seed=0)
    config = TrainConfig(epochs=1, chunk_frames=60, batch_takes=4, seed=3)
    runs = [train_model(train, validation, SMALL, config, progress=False) for _ in range(2)]
    first, second = (run.model.state_dict() for run in runs)
    assert all(torch.equal(first[k], second[k]) for k in first)
    for k, run in enumerate(runs):
        run.save(tmp_path / f"run{k}.pt")
    assert (tmp_path / "run0.pt").read_bytes() == (tmp_path / "run1.pt").read_bytes()
    other = train_model(
        train,
        validation,
        SMALL,
        TrainConfig(epochs=1, chunk_frames=60, batch_takes=4, seed=4),
        progress=False,
    ).model.state_dict()
    assert not all(torch.equal(first[k], other[k]) for k in first)


def test_train_command_writes_checkpoint_and_log(small_data, tmp_path, capsys):
    out = tmp_path / "model.pt"
    assert (
        main(
            [
                "train",
                str(small_data),
                "-o",
                str(out),
                "--epochs",
                "1",
                "--tau",
                "10",
                "--performer",
                "A",
                "--hold-out-piece",
                "P02",
                "--no-beat",
            ]
        )
        == 0
    )
    checkpoint = Checkpoint.load(out)
    assert not checkpoint.config.use_beats and checkpoint.config.window_half == 10
    assert (
        checkpoint.training_data["performer"] == "A"
        and checkpoint.training_data["held_out_pieces"] == "P02"
    )
    assert all(t.startswith("A_P01") for t in checkpoint.training_data["train_takes"].split(","))
    assert len(checkpoint.training_data["fingerprint_sha256"]) == 64
    log = tmp_path / "model_log.csv"
    assert read_header(log)["made_by"].endswith(" train")
    assert list(pd.read_csv(log, comment="#").columns[:3]) == [
        "epoch",
        "train_l1",
        "validation_mae",
    ]
    capsys.readouterr()
    assert main(["train", str(small_data), "-o", str(out), "--performer", "Z"]) == 2
    assert "no takes of performer 'Z'" in capsys.readouterr().err
    assert main(["train", str(small_data), "-o", str(out), "--hold-out-piece", "P09"]) == 2


@pytest.mark.slow
def test_the_lively_objective_keeps_more_of_the_motion_than_the_papers(loaded):
    """The point of the motion terms: trained alike, the lively objective's generated motion is
    nearer the recorded speed (its ratio is higher and nearer 1) than the paper's loss gives."""
    from m2p_eval.evaluation.evaluate import evaluate_takes
    from m2p_eval.model.config import with_objective

    train, validation = split_validation(loaded, seed=0)
    base = TrainConfig(epochs=4, chunk_frames=60, batch_takes=4)
    ratios = {}
    for name in ("paper", "lively"):
        checkpoint = train_model(
            train, validation, SMALL, with_objective(base, name), progress=False
        )
        assert checkpoint.history["train_config"]["objective"] == name
        summary, _, _ = evaluate_takes(checkpoint, validation)
        ratios[name] = summary["speed_ratio"]["all"]
    assert ratios["paper"] < ratios["lively"] <= 1.25
    assert ratios["lively"] > 1.5 * ratios["paper"]
