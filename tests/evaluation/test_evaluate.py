"""`m2p-eval evaluate`: the metrics agree with the training MAE and are written with a plot."""

from __future__ import annotations

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.data.takes import load_takes, read_takes
from m2p_eval.evaluation.evaluate import evaluate_takes
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.train import TrainConfig, mean_absolute_error, split_validation, train_model
from m2p_eval.pose.joints import JOINT_NAMES
from tests.helpers import SMALL_MODEL, small_virtual_pianist

SMALL = SMALL_MODEL


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("vp")
    small_virtual_pianist(root)
    data = load_takes(read_takes(root), 30.0, progress=False)
    train, validation = split_validation(data, 0)
    checkpoint = train_model(
        train, validation, SMALL, TrainConfig(epochs=2, chunk_frames=60), progress=False
    )
    path = root / "model.pt"
    checkpoint.save(path)
    return root, path, data


def test_summary_mae_is_the_training_mae(trained):
    _, path, data = trained
    checkpoint = Checkpoint.load(path)
    summary, per_take, traces = evaluate_takes(checkpoint, data)
    assert summary["mae"]["all"] == pytest.approx(
        mean_absolute_error(checkpoint.model, checkpoint.settings, data), rel=1e-6
    )
    assert len(per_take) == len(data)
    assert 0 <= summary["pck@0.1"]["all"] <= summary["pck@0.2"]["all"] <= 1
    assert (
        summary["head_at_downbeats"]["recorded_ratio"] > 1.5
    )  # the virtual pianist nods on downbeats
    assert len(traces["time_s"]) == data[0].n_frames


def test_evaluate_command_prints_and_writes(trained, tmp_path, capsys):
    root, path, _ = trained
    out = tmp_path / "eval"
    assert main(["evaluate", str(path), str(root), "--pieces", "P01", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "speed_ratio" in printed and "head vertical displacement at downbeats" in printed
    assert "beat alignment (sigma 0.1 s" in printed and "wrists following the keyboard" in printed
    metrics = pd.read_csv(out / "metrics.csv", comment="#", index_col=0)
    assert list(metrics.index) == [*JOINT_NAMES, "all"]  # the order tests/pose/test_joints.py pins
    assert "energy_ratio" in metrics.columns
    per_take = pd.read_csv(out / "per_take.csv", comment="#")
    assert set(per_take["piece"]) == {"P01"} and len(per_take) == 4
    for column in ("beat_align_generated_accents_to_onsets", "diversity_ratio"):
        assert per_take[column].between(0, 10).all()
    assert (out / "motion.png").stat().st_size > 10_000
    assert main(["evaluate", str(path), str(root), "--pieces", "P77"]) == 2


def test_fgd_encoder_and_evaluate_fgd(trained, tmp_path, capsys):
    """``fgd-encoder`` trains the encoder on the data set's recordings, the same seed giving the
    same file; ``evaluate --fgd`` reports a positive distance (the 2-epoch model moves unlike
    the recording) and refuses a file that is not an encoder."""
    root, path, _ = trained
    first, again = tmp_path / "fgd.pt", tmp_path / "fgd2.pt"
    for target in (first, again):
        assert main(["fgd-encoder", str(root), "-o", str(target), "--epochs", "5"]) == 0
    assert first.read_bytes() == again.read_bytes()
    assert "an FGD encoder of 45-frame windows" in capsys.readouterr().out
    out = tmp_path / "eval"
    argv = ["evaluate", str(path), str(root), "--pieces", "P01", "--fgd", str(first)]
    assert main([*argv, "--out", str(out)]) == 0
    assert "FGD (Fréchet distance of motion features" in capsys.readouterr().out
    table = pd.read_csv(out / "fgd.csv", comment="#")
    assert table.loc[0, "fgd"] > 0 and table.loc[0, "takes"] == 4
    assert main(["evaluate", str(path), str(root), "--fgd", str(path)]) == 2
    assert "is not an FGD encoder" in capsys.readouterr().err
