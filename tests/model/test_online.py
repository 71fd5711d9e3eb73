"""Online generation equals offline generation, with the documented delay."""

from __future__ import annotations

import io
from contextlib import redirect_stdout

import numpy as np
import pandas as pd
import pytest
import torch

from m2p_eval.cli import main
from m2p_eval.model.authors_weights import import_authors_weights
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import GenerationSettings, MIDI2Pose, ModelConfig
from m2p_eval.model.offline import generate_normalized, to_pixels
from m2p_eval.model.online import OnlineGenerator, collect, delay_frames, stream_notes
from m2p_eval.music.beats import Beats, metric_features
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.normalization import Normalization
from tests.helpers import random_notes, write_notes_midi


@pytest.fixture(scope="module")
def authors(reference_dir):
    return import_authors_weights(reference_dir / "weights.npz", reference_dir / "scale_factor.txt")


def beat_checkpoint(seed: int = 0) -> Checkpoint:
    torch.manual_seed(seed)
    model = MIDI2Pose(ModelConfig(use_beats=True)).eval()
    with torch.no_grad():  # non-trivial batch-norm statistics
        for norm in [*model.performance.norms, *model.metric.norms]:
            norm.running_mean.uniform_(-0.2, 0.2)
            norm.running_var.uniform_(0.5, 1.5)
    return Checkpoint(model, Normalization(300.0, 250.0, 80.0), GenerationSettings(edge="silence"))


def offline(checkpoint: Checkpoint, notes: np.ndarray, end_s: float, metric=None):
    n = int(end_s / (1 / checkpoint.config.fps))
    roll = piano_roll(notes[notes[:, 0] < end_s], checkpoint.config.fps, n)
    normalized = generate_normalized(checkpoint.model, checkpoint.settings, roll, metric)
    return normalized, to_pixels(
        normalized, checkpoint.normalization, checkpoint.settings.truncate_pixels
    )


def test_online_equals_offline_for_the_authors_network(authors, reference_dir):
    notes = np.load(reference_dir / "outputs/Mozart_K545_Ch2_reference.npz")["notes"]
    expected_norm, expected_px = offline(authors, notes, 45.0)
    online_norm, online_px = collect(stream_notes(OnlineGenerator(authors), notes, end_s=45.0))
    assert online_norm.shape == expected_norm.shape == (1350, 16)
    assert np.abs(online_norm - expected_norm).max() < 1e-5
    assert np.abs(online_px.astype(int) - expected_px.astype(int)).max() <= 1
    assert (online_px != expected_px).mean() < 1e-3


def test_online_equals_offline_for_a_beat_model_with_overlapping_notes():
    checkpoint = beat_checkpoint()
    notes = random_notes(12.0, seed=4)
    # one pitch held on two channels at once: the piano roll is their union
    notes = np.vstack([notes, [[2.0, 5.0, 61, 64], [3.0, 4.0, 61, 64]]])
    beats = Beats(
        np.arange(0.4, 12, 0.55), np.arange(len(np.arange(0.4, 12, 0.55))) % 3 == 0, "test"
    )
    end_s = float(notes[:, 1].max())
    metric = metric_features(beats, int(end_s / (1 / 30)), 30)
    expected_norm, expected_px = offline(checkpoint, notes, end_s, metric)
    online_norm, online_px = collect(
        stream_notes(OnlineGenerator(checkpoint, metric), notes, end_s)
    )
    assert online_norm.shape == expected_norm.shape
    assert np.abs(online_norm - expected_norm).max() < 1e-5
    assert np.abs(online_px - expected_px).max() < 1e-3  # pixels, float


@pytest.mark.parametrize("edge", ["silence", "authors"])
def test_each_pose_comes_out_exactly_the_delay_after_its_frame(authors, edge):
    checkpoint = (
        authors
        if edge == "authors"
        else Checkpoint(authors.model, authors.normalization, GenerationSettings(edge="silence"))
    )
    generator = OnlineGenerator(checkpoint)
    delay = delay_frames(checkpoint)
    assert delay == (34 if edge == "authors" else 33)
    notes = random_notes(6.0, seed=1)
    hop = 1 / 30
    emitted_at = {}
    events = sorted(
        [(on, 1, int(p)) for on, _, p, _ in notes] + [(off, 0, int(p)) for _, off, p, _ in notes]
    )
    i = 0
    for k in range(1, 170):  # the clock passes the end of frame k - 1
        while i < len(events) and int(events[i][0] / hop) < k:
            t, kind, pitch = events[i]
            (generator.note_on if kind else generator.note_off)(pitch, t)
            i += 1
        for pose in generator.advance((k + 0.01) * hop):  # just past the end of frame k - 1
            emitted_at[pose.frame] = k - 1  # the last frame heard when it came out
    middle = [f for f in emitted_at if 40 <= f <= 120]
    assert middle and all(emitted_at[f] - f == delay - 1 for f in middle)


def test_generate_online_on_stdout_equals_the_offline_file(authors, tmp_path):
    notes = [(on, off, int(p), int(v)) for on, off, p, v in random_notes(8.0, seed=7)]
    midi = write_notes_midi(tmp_path / "piece.mid", notes)
    ckpt = tmp_path / "authors.pt"
    authors.save(ckpt)
    offline_csv = tmp_path / "offline.csv"
    assert main(["generate", str(ckpt), str(midi), "-o", str(offline_csv)]) == 0
    buffer = io.StringIO()
    with redirect_stdout(buffer):
        assert main(["generate", str(ckpt), str(midi), "--online", "--speed", "0", "-o", "-"]) == 0
    text = buffer.getvalue()
    assert "# delay: 34 frames" in text
    online_rows = pd.read_csv(io.StringIO(text), comment="#")
    offline_rows = pd.read_csv(offline_csv, comment="#")
    assert online_rows.shape == offline_rows.shape
    diff = np.abs(online_rows.to_numpy() - offline_rows.to_numpy())
    assert diff.max() <= 1 and (diff > 0).mean() < 1e-3


def test_real_time_playback_paces_the_output(authors, tmp_path):
    midi = write_notes_midi(tmp_path / "short.mid", [(0.0, 0.4, 60, 64), (0.4, 1.2, 64, 64)])
    ckpt = tmp_path / "authors.pt"
    authors.save(ckpt)
    import time

    start = time.monotonic()
    assert (
        main(
            [
                "generate",
                str(ckpt),
                str(midi),
                "--online",
                "--speed",
                "2",
                "-o",
                str(tmp_path / "o.csv"),
            ]
        )
        == 0
    )
    assert time.monotonic() - start >= 0.55  # 1.2 s of music at twice real time
