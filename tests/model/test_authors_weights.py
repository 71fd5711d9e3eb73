"""Importing the authors' Chainer network: the LSTM gate layout, and bad weight files."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.special import expit

from m2p_eval.errors import InputError
from m2p_eval.model.authors_weights import (
    import_authors_weights,
    load_chainer_weights,
    state_dict_from_chainer,
)


def chainer_lstm_step(x, h, c, upward_w, upward_b, lateral_w):
    """One step of chainer.links.LSTM, written from Chainer's definition for this test.

    Chainer computes ``upward(x) + lateral(h)`` (4H values), reshapes them to (H, 4) so that unit
    j's gates are consecutive, in the order a (cell input), i, f, o; then c = tanh(a) sigmoid(i) +
    sigmoid(f) c and h = sigmoid(o) tanh(c).
    """
    z = upward_w @ x + upward_b + lateral_w @ h
    a, i, f, o = z.reshape(-1, 4).T
    c = np.tanh(a) * expit(i) + expit(f) * c
    return expit(o) * np.tanh(c), c


def test_gate_reordering_reproduces_chainer_lstm_steps():
    rng = np.random.default_rng(3)
    hidden, inputs = 6, 5
    arrays = {
        "lstm_1/upward/W": rng.normal(size=(4 * hidden, inputs)).astype(np.float32),
        "lstm_1/upward/b": rng.normal(size=4 * hidden).astype(np.float32),
        "lstm_1/lateral/W": rng.normal(size=(4 * hidden, hidden)).astype(np.float32),
    }
    lstm = torch.nn.LSTM(inputs, hidden, batch_first=True)
    # reuse the importer's mapping on the LSTM keys only
    full = {**arrays, **{k.replace("lstm_1", "lstm_2"): v for k, v in arrays.items()}}
    for key in ("conv_1", "conv_2", "linear_1", "fc_out"):
        full[f"{key}/W"], full[f"{key}/b"] = np.zeros((1, 1)), np.zeros(1)
    for key in ("bn_1", "bn_2"):
        for part in ("gamma", "beta", "avg_mean", "avg_var"):
            full[f"{key}/{part}"] = np.zeros(1)
    state = state_dict_from_chainer(full)
    lstm.load_state_dict(
        {k.removeprefix("lstms.0."): v for k, v in state.items() if k.startswith("lstms.0.")}
    )
    xs = rng.normal(size=(7, inputs)).astype(np.float32)
    with torch.no_grad():
        out, _ = lstm(torch.from_numpy(xs)[None])
    h = c = np.zeros(hidden)
    for t, x in enumerate(xs):
        h, c = chainer_lstm_step(
            x,
            h,
            c,
            arrays["lstm_1/upward/W"],
            arrays["lstm_1/upward/b"],
            arrays["lstm_1/lateral/W"],
        )
        assert np.abs(out[0, t].numpy() - h).max() < 1e-5


def test_import_keeps_the_authors_normalisation_and_provenance(reference_dir):
    checkpoint = import_authors_weights(
        reference_dir / "weights.npz", reference_dir / "scale_factor.txt"
    )
    assert (
        checkpoint.normalization.mean_x,
        checkpoint.normalization.mean_y,
        checkpoint.normalization.std,
    ) == (350.899139, 267.102020, 85.514099)
    assert not checkpoint.config.use_beats
    assert checkpoint.settings.edge == "authors" and checkpoint.settings.truncate_pixels
    assert len(checkpoint.training_data["weights_sha256"]) == 64


def test_a_text_file_is_not_a_weight_file(tmp_path):
    path = tmp_path / "weights.npz"
    path.write_text("hello")
    with pytest.raises(InputError, match=r"weights\.npz is not a NumPy \.npz"):
        load_chainer_weights(path)


def test_a_picture_given_as_weights_is_one_sentence(tmp_path, capsys):
    """A PNG (a real one) to import-weights: exit code 2 and a sentence saying what a weight
    file is, not NumPy's advice about pickles; no checkpoint written."""
    import cv2

    from m2p_eval.cli import main

    picture = tmp_path / "weights.png"
    cv2.imwrite(str(picture), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "scale.txt").write_text("350 267 85\n")
    out = tmp_path / "authors.pt"
    argv = ["import-weights", str(picture), "--scale", str(tmp_path / "scale.txt"), "-o", str(out)]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert f"{picture} is not a NumPy .npz weight file (a zip archive of arrays)" in error
    assert "pickle" not in error and "Traceback" not in error and not out.exists()


def test_an_npz_of_another_network_is_refused(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, **{"conv_1/W": np.zeros(3)})
    with pytest.raises(
        InputError, match="not the authors' Skeleton Pianist network: it lacks conv_1/b"
    ):
        load_chainer_weights(path)


def test_a_missing_weight_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_chainer_weights(tmp_path / "absent.npz")
