"""The network: the authors' reference outputs, and the sliding form equal to the window form."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from m2p_eval.model.authors_weights import (
    AUTHORS_CONFIG,
    load_chainer_weights,
    state_dict_from_chainer,
)
from m2p_eval.model.network import ConvLayer, MIDI2Pose, ModelConfig

REFERENCES = ["Mozart_K545_Ch2", "Schubert_D960_Ch1"]


@pytest.fixture(scope="module")
def authors_model(reference_dir):
    model = MIDI2Pose(AUTHORS_CONFIG)
    model.load_state_dict(
        state_dict_from_chainer(load_chainer_weights(reference_dir / "weights.npz"))
    )
    return model.eval()


def _windows(roll: np.ndarray, tau: int, first: int, last: int) -> torch.Tensor:
    """Frames first..last inclusive, each window [f - tau, f + tau), cut one by one (no tricks)."""
    return torch.stack(
        [torch.from_numpy(roll[:, f - tau : f + tau].copy()) for f in range(first, last + 1)]
    )


@pytest.mark.parametrize("name", REFERENCES)
@torch.no_grad()
def test_window_by_window_matches_the_authors_raw_output(authors_model, reference_dir, name):
    ref = np.load(reference_dir / "outputs" / f"{name}_reference.npz")
    tau = int(ref["window_half"])
    windows = _windows(ref["pianoroll"], tau, tau, tau + len(ref["raw"]) - 1)
    out, _ = authors_model(windows[None])
    assert out.shape[1:] == ref["raw"].shape
    assert np.abs(out[0].numpy() - ref["raw"]).max() < 1e-4


@pytest.mark.parametrize("name", REFERENCES)
@torch.no_grad()
def test_sliding_features_match_the_authors_raw_output(authors_model, reference_dir, name):
    ref = np.load(reference_dir / "outputs" / f"{name}_reference.npz")
    roll = torch.from_numpy(ref["pianoroll"][:, :-1])  # windows for frames 30..1319
    features = authors_model.encode_sequence(roll)
    out, _ = authors_model.decode(features[None])
    assert np.abs(out[0].numpy() - ref["raw"]).max() < 1e-4


def _randomise(model: MIDI2Pose, seed: int) -> MIDI2Pose:
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, tensor in model.state_dict().items():
            if tensor.dtype.is_floating_point:
                values = torch.rand(tensor.shape, generator=generator) - 0.5
                if "running_var" in name:
                    values = values + 1.0
                tensor.copy_(values)
    return model.eval()


@pytest.mark.parametrize(
    "config",
    [
        ModelConfig(),  # the paper's model, metric branch included
        ModelConfig(
            window_half=16,
            performance_layers=((6, (3, 3), (2, 2)), (4, (3, 3), (3, 2))),
            metric_layers=((3, (3, 3), (1, 2)),),
            lstm_sizes=(12,),
        ),
        # pooling that does not tile the window: the sliding form falls back to windows
        ModelConfig(window_half=15, performance_layers=((4, (5, 4), (3, 2)),), use_beats=False),
    ],
)
@torch.no_grad()
def test_sliding_form_equals_window_form(config):
    model = _randomise(MIDI2Pose(config), seed=1)
    rng = np.random.default_rng(0)
    n = 97
    width = config.window_frames
    roll = (rng.random((config.n_pitches, n + width - 1)) < 0.05).astype(np.float32)
    metric = np.eye(3, dtype=np.float32)[rng.integers(0, 3, n + width - 1)].T.copy()
    windows = torch.from_numpy(np.stack([roll[:, s : s + width] for s in range(n)]))
    metric_windows = torch.from_numpy(np.stack([metric[:, s : s + width] for s in range(n)]))
    expected = model.encode_windows(windows, metric_windows if config.use_beats else None)
    slid = model.encode_sequence(
        torch.from_numpy(roll), torch.from_numpy(metric) if config.use_beats else None
    )
    assert slid.shape == expected.shape
    assert torch.allclose(slid, expected, atol=1e-4, rtol=1e-5)  # float sums in another order


def test_config_round_trip_and_sizes():
    config = ModelConfig(
        lstm_sizes=(64, 32), performance_layers=[ConvLayer(8, (5, 5), (3, 2)), (16, (5, 5), (2, 2))]
    )
    again = ModelConfig.from_dict(config.to_dict())
    assert again == config
    model = MIDI2Pose(again)
    assert model.performance.linear.in_features == 16 * 19 * 12
    assert [lstm.hidden_size for lstm in model.lstms] == [64, 32]
    assert model.output.out_features == 16


def test_the_authors_linear_layer_size_follows_from_chainer_pooling():
    # Chainer's cover_all pooling gives 42 rows from 124 (a partial window kept); 4560 = 20*19*12
    assert MIDI2Pose(AUTHORS_CONFIG).performance.linear.in_features == 4560


def test_a_beat_model_needs_metric_windows():
    model = MIDI2Pose(ModelConfig()).eval()
    with pytest.raises(ValueError, match="beat"):
        model.encode_windows(torch.zeros(1, 128, 60))


@pytest.mark.parametrize("tau", [5, 10, 15, 45])
def test_short_and_long_windows_get_time_kernels_that_tile(tau):
    config = ModelConfig(window_half=tau).fitted()
    model = MIDI2Pose(config)
    assert model.performance.can_slide and model.metric.can_slide
    # the pitch side of the paper's layers is untouched; time kernels change only where needed
    assert [layer.kernel[0] for layer in config.performance_layers] == [5, 5]
    assert ModelConfig(window_half=30).fitted() == ModelConfig(window_half=30)
