"""Live input: checkpoints that cannot run live, and missing ports, are one clear sentence."""

from __future__ import annotations

import pytest

from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.midi_port import run_live
from m2p_eval.model.network import GenerationSettings, MIDI2Pose, ModelConfig
from m2p_eval.pose.normalization import Normalization


def checkpoint(use_beats: bool) -> Checkpoint:
    return Checkpoint(
        MIDI2Pose(ModelConfig(use_beats=use_beats)).eval(),
        Normalization(0, 0, 1),
        GenerationSettings(),
    )


def test_a_beat_model_cannot_run_live():
    with pytest.raises(InputError, match="beat features, which a live input cannot give ahead"):
        run_live(checkpoint(True), "any", "-", False)


def test_an_unknown_port_names_the_ports_found_or_the_missing_backend():
    with pytest.raises(
        InputError, match=r"no MIDI input port named 'No Such Keyboard'|python-rtmidi"
    ):
        run_live(checkpoint(False), "No Such Keyboard", "-", False)
