"""The frame-at-a-time network equals the sliding (offline) network."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from m2p_eval.model.network import MIDI2Pose, ModelConfig
from m2p_eval.model.streaming import StreamingBranch, StreamingNetwork


@pytest.mark.parametrize(
    "config",
    [
        ModelConfig(),
        ModelConfig(
            window_half=17,
            performance_layers=((6, (3, 3), (2, 2)), (4, (3, 3), (3, 2))),
            metric_layers=((3, (3, 3), (1, 2)),),
            lstm_sizes=(12, 9, 7),
        ),
    ],
)
@torch.no_grad()
def test_streaming_equals_sliding(config):
    torch.manual_seed(2)
    model = MIDI2Pose(config).eval()
    rng = np.random.default_rng(5)
    length = 150
    roll = (rng.random((128, length)) < 0.06).astype(np.float32)
    metric = np.eye(3, dtype=np.float32)[rng.integers(0, 3, length)].T.copy()
    features = model.encode_sequence(torch.from_numpy(roll), torch.from_numpy(metric))
    expected, _ = model.decode(features[None])

    branch = StreamingBranch(model.performance)
    streamed = [branch.push(roll[:, k]) for k in range(length)]
    width = config.window_frames
    assert all(s is None for s in streamed[: width - 1])
    streamed_features = np.stack(streamed[width - 1 :])
    assert np.allclose(
        streamed_features, features[:, : config.performance_features].numpy(), atol=1e-4, rtol=1e-5
    )

    network = StreamingNetwork(model)
    outputs = [network.push(roll[:, k], metric[:, k]) for k in range(length)]
    outputs = np.stack([o for o in outputs if o is not None])
    assert outputs.shape == expected[0].shape
    assert np.abs(outputs - expected[0].numpy()).max() < 1e-5


def test_streaming_refuses_poolings_that_do_not_tile_the_window():
    model = MIDI2Pose(
        ModelConfig(window_half=15, performance_layers=((4, (5, 4), (3, 2)),), use_beats=False)
    )
    with pytest.raises(ValueError, match="tile"):
        StreamingBranch(model.performance)
