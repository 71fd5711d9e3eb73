"""Generation reproduces the authors' code: smoothing, edges, pixels, and `m2p-eval generate`."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pretty_midi
import pytest
import torch

from m2p_eval.cli import main
from m2p_eval.model.authors_weights import import_authors_weights
from m2p_eval.model.network import GenerationSettings
from m2p_eval.model.offline import generate_normalized, raw_poses, smooth, to_pixels
from m2p_eval.music.midi import read_midi
from m2p_eval.music.piano_roll import piano_roll

REFERENCES = ["Mozart_K545_Ch2", "Schubert_D960_Ch1"]


@pytest.fixture(scope="module")
def authors(reference_dir):
    return import_authors_weights(reference_dir / "weights.npz", reference_dir / "scale_factor.txt")


@pytest.fixture(scope="module")
def authors_checkpoint_file(authors, tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "authors.pt"
    authors.save(path)
    return path


def assert_pixels_match(
    ours: np.ndarray, theirs: np.ndarray, exact_float: np.ndarray | None = None
) -> None:
    """Equal, except where float rounding moves a truncation by one pixel (rare, and shown so)."""
    diff = np.abs(ours.astype(np.int64) - theirs.astype(np.int64))
    assert diff.max() <= 1
    assert (diff > 0).mean() < 1e-3
    if exact_float is not None and (diff > 0).any():
        # each disagreement sits on an integer boundary: within 1e-3 px of a whole number
        near = exact_float[diff > 0]
        assert np.all(np.abs(near - np.round(near)) < 1e-3)


def read_pixels(path) -> np.ndarray:
    table = pd.read_csv(path, comment="#")
    assert list(table.columns[:3]) == ["frame", "head_x", "head_y"]
    assert np.array_equal(table["frame"], np.arange(len(table)))
    return table.iloc[:, 1:17].to_numpy().reshape(len(table), 8, 2)


@pytest.mark.parametrize("name", REFERENCES)
def test_smoothing_and_pixels_from_the_reference_piano_roll(authors, reference_dir, name):
    ref = np.load(reference_dir / "outputs" / f"{name}_reference.npz")
    raw = raw_poses(authors.model, ref["pianoroll"], edge="authors")
    assert np.abs(raw - ref["raw"]).max() < 1e-4
    # the smoothing itself, on their raw output, is theirs to the last bit
    assert np.array_equal(smooth(ref["raw"], 7, "authors"), ref["smoothed"])
    normalized = generate_normalized(authors.model, authors.settings, ref["pianoroll"])
    assert np.abs(normalized[30:-30] - ref["smoothed"]).max() < 1e-4
    assert np.all(normalized[:30] == 0) and np.all(normalized[-30:] == 0)
    pixels = to_pixels(normalized, authors.normalization, truncate=True)
    assert pixels.shape == ref["pixels"].shape
    assert_pixels_match(
        pixels, ref["pixels"], to_pixels(normalized, authors.normalization, truncate=False)
    )


def test_generate_command_reproduces_mozart_from_the_midi_file(
    authors_checkpoint_file, reference_dir, tmp_path
):
    out = tmp_path / "pose.csv"
    code = main(
        [
            "generate",
            str(authors_checkpoint_file),
            str(reference_dir / "midi/Mozart_K545_Ch2.mid"),
            "-o",
            str(out),
            "--duration-s",
            "45",
        ]
    )
    assert code == 0
    ref = np.load(reference_dir / "outputs" / "Mozart_K545_Ch2_reference.npz")["pixels"]
    ours = read_pixels(out)
    assert ours.shape == ref.shape
    assert_pixels_match(ours, ref)
    text = out.read_text()
    assert "# made_by: m2p-eval" in text and "# fps: 30.0" in text and "weights_sha256" in text


def test_generate_over_the_whole_file_agrees_where_the_45_s_cut_has_no_effect(
    authors_checkpoint_file, reference_dir, tmp_path
):
    out = tmp_path / "pose.csv"
    assert (
        main(
            [
                "generate",
                str(authors_checkpoint_file),
                str(reference_dir / "midi/Mozart_K545_Ch2.mid"),
                "-o",
                str(out),
            ]
        )
        == 0
    )
    ref = np.load(reference_dir / "outputs" / "Mozart_K545_Ch2_reference.npz")["pixels"]
    ours = read_pixels(out)
    last_offset_s = read_midi(reference_dir / "midi/Mozart_K545_Ch2.mid").notes[:, 1].max()
    assert len(ours) == int(last_offset_s / (1 / 30)) > 2000  # the whole piece, not 45 s
    # frames up to 1316 read only input before 45 s (window + 3 frames of smoothing)
    assert_pixels_match(ours[:1317], ref[:1317])


def authors_pipeline(model, midi_path, seconds: float) -> np.ndarray:
    """The authors' run.py, written out for this test: pretty_midi's first instrument, their piano
    roll, one window a frame through the network, 7-frame np.convolve, float32 recover_pose."""
    data = pretty_midi.PrettyMIDI(str(midi_path))
    notes = np.array([[n.start, n.end, n.pitch, n.velocity] for n in data.instruments[0].notes])
    hop = 1 / 30
    roll = np.zeros((128, int(max(notes[:, 1]) / hop)))
    onset, offset = (notes[:, 0] / hop).astype("i"), (notes[:, 1] / hop).astype("i")
    for i in range(len(notes)):
        roll[int(notes[i, 2]), onset[i] : offset[i]] = 1
    roll = roll[:, : int(seconds * 30)]
    n = roll.shape[1]
    x = np.asarray([roll[:, f - 30 : f + 30] for f in range(30, n - 30)], dtype="float32")
    with torch.no_grad():
        y, _ = model(torch.from_numpy(x)[None])
    y = y[0].numpy()
    for i in range(16):
        y[:, i] = np.convolve(y[:, i], np.ones(7) / 7, "same")
    y = np.concatenate([np.zeros((30, 16)), y, np.zeros((30, 16))]).reshape(-1, 8, 2).astype("f")
    m_x, m_y, std = np.float32(350.899139), np.float32(267.102020), np.float32(85.514099)
    y *= std
    y[:, :, 1] += m_y
    y[:, :, 0] += m_x
    return y.astype("i")


@pytest.mark.slow
def test_generate_matches_the_authors_pipeline_on_other_midi(
    authors, authors_checkpoint_file, asap_dir, tmp_path
):
    for midi in [
        asap_dir / "Chopin/Etudes_op_10/4/ADIG02.mid",
        asap_dir / "Bach/Fugue/bwv_854/LuA01M.mid",
    ]:
        out = tmp_path / f"{midi.stem}.csv"
        assert (
            main(
                [
                    "generate",
                    str(authors_checkpoint_file),
                    str(midi),
                    "-o",
                    str(out),
                    "--duration-s",
                    "40",
                ]
            )
            == 0
        )
        assert_pixels_match(read_pixels(out), authors_pipeline(authors.model, midi, 40))


def test_silence_edges_give_every_frame_a_pose(authors):
    settings = GenerationSettings(smoothing_frames=7, edge="silence")
    roll = piano_roll(np.array([[0.5, 1.5, 60, 64], [2.0, 3.0, 64, 64]]), 30)
    poses = generate_normalized(authors.model, settings, roll)
    assert poses.shape == (90, 16)
    assert np.all(np.abs(poses[:30]).sum(axis=1) > 0)  # not the mean pose at the start


def test_edge_repeating_smoothing_keeps_a_constant_signal_constant():
    constant = np.full((20, 16), 2.5, np.float32)
    assert np.allclose(smooth(constant, 7, "silence"), 2.5)
    assert smooth(constant, 7, "authors")[0, 0] < 2.5  # the authors' zero padding pulls the ends in
