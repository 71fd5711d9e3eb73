"""``m2p-eval bench live``: every note measured, the ratios against the model's delay printed."""

from __future__ import annotations

import re

import numpy as np
import pytest

from m2p_eval.cli import main

pytestmark = pytest.mark.slow


def test_bench_live_measures_every_note_and_prints_ratios(capsys):
    assert main(["bench", "live", "--seconds", "2", "--interval", "0.25"]) == 0
    printed = capsys.readouterr().out
    assert "model delay (tau + smoothing / 2): 1100 ms = 33 frames" in printed
    rows = dict(
        (name.strip(), (float(p50), float(p99), float(ratio)))
        for name, p50, p99, ratio in re.findall(
            r"^(server, per note event|server, per frame|extra delay, key to pose drawn)"
            r"\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)$",
            printed,
            re.M,
        )
    )
    assert len(rows) == 3
    for p50, p99, ratio in rows.values():
        assert 0 <= p50 <= p99 and ratio == pytest.approx(p99 / 1100, abs=6e-5)
    assert "extra delays measured: 8 of 8 notes" in printed
    assert "output latency" in printed and np.isfinite(rows["extra delay, key to pose drawn"][1])
