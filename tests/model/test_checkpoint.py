"""Checkpoints: everything round-trips, the same inputs give the same bytes, foreign files are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import GenerationSettings, MIDI2Pose, ModelConfig
from m2p_eval.model.offline import generate_normalized
from m2p_eval.pose.normalization import Normalization


def make_checkpoint(seed: int) -> Checkpoint:
    torch.manual_seed(seed)
    config = ModelConfig(lstm_sizes=(32, 24), metric_features=6)
    return Checkpoint(
        MIDI2Pose(config).eval(),
        Normalization(320.5, 240.25, 70.0),
        GenerationSettings(smoothing_frames=5),
        training_data={"takes": "3", "seed": str(seed)},
    )


def test_round_trip_keeps_weights_configuration_and_normalisation(tmp_path):
    checkpoint = make_checkpoint(0)
    path = tmp_path / "model.pt"
    checkpoint.save(path)
    loaded = Checkpoint.load(path)
    assert loaded.config == checkpoint.config
    assert loaded.normalization == checkpoint.normalization
    assert loaded.settings == checkpoint.settings
    assert loaded.training_data == {"takes": "3", "seed": "0"}
    roll = (np.random.default_rng(0).random((128, 80)) < 0.05).astype(np.float32)
    metric = np.eye(3, dtype=np.float32)[np.arange(80) % 3].T.copy()
    assert np.array_equal(
        generate_normalized(checkpoint.model, checkpoint.settings, roll, metric),
        generate_normalized(loaded.model, loaded.settings, roll, metric),
    )


def test_the_same_checkpoint_gives_the_same_bytes(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    make_checkpoint(1).save(tmp_path / "a" / "one.pt")
    make_checkpoint(1).save(tmp_path / "b" / "two.pt")
    assert (tmp_path / "a" / "one.pt").read_bytes() == (tmp_path / "b" / "two.pt").read_bytes()
    make_checkpoint(2).save(tmp_path / "b" / "three.pt")
    assert (tmp_path / "a" / "one.pt").read_bytes() != (tmp_path / "b" / "three.pt").read_bytes()


def test_foreign_files_are_refused_with_a_sentence(tmp_path):
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint")
    with pytest.raises(InputError, match="notes.pt is not an m2p-eval checkpoint"):
        Checkpoint.load(text)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(InputError, match="make one with 'm2p-eval train'"):
        Checkpoint.load(other)
    with pytest.raises(InputError, match="no such checkpoint file"):
        Checkpoint.load(tmp_path / "absent.pt")
