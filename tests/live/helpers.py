"""A small live checkpoint (random weights, tau 10: a 0.43 s delay) for the live tests."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import GenerationSettings, MIDI2Pose
from m2p_eval.model.offline import generate_normalized, to_pixels
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.normalization import Normalization
from tests.helpers import SMALL_MODEL


def small_checkpoint(use_beats: bool = False, seed: int = 0) -> Checkpoint:
    torch.manual_seed(seed)
    model = MIDI2Pose(replace(SMALL_MODEL, use_beats=use_beats).fitted()).eval()
    with torch.no_grad():  # non-trivial batch-norm statistics
        for norm in model.performance.norms:
            norm.running_mean.uniform_(-0.2, 0.2)
            norm.running_var.uniform_(0.5, 1.5)
    return Checkpoint(model, Normalization(360.0, 260.0, 60.0), GenerationSettings(edge="silence"))


def offline(checkpoint: Checkpoint, notes: np.ndarray, n_frames: int, metric=None):
    """Offline generation of ``notes`` over ``n_frames`` frames: normalised (n, 16), pixels."""
    roll = piano_roll(notes, checkpoint.config.fps, n_frames)
    normalized = generate_normalized(checkpoint.model, checkpoint.settings, roll, metric)
    return normalized, to_pixels(normalized, checkpoint.normalization, False)
