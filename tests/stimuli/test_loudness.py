"""Loudness (ITU-R BS.1770-4) against tones of known level: BS.1770's own calibration (a
0 dBFS 997 Hz sine in one channel reads -3.01 LKFS), a true peak between samples, and the gain
that brings a clip to the target, held back where the true peak would pass -1 dBTP."""

from __future__ import annotations

import math

import numpy as np
import pytest

from m2p_eval.stimuli.loudness import (
    PEAK_CEILING_DBTP,
    at_level,
    integrated_lufs,
    level_for,
    true_peak_dbtp,
)

RATE = 44100


def tone(amplitude: float, seconds: float = 5.0, hz: float = 997.0, phase: float = 0.0):
    t = np.arange(int(seconds * RATE)) / RATE
    return amplitude * np.sin(2 * np.pi * hz * t + phase)


def test_a_tone_reads_its_level_as_bs1770_calibrates_it():
    one = tone(0.1)  # -20 dBFS
    assert integrated_lufs(one[:, None], RATE) == pytest.approx(-20 - 3.01, abs=0.1)
    assert integrated_lufs(np.column_stack([one, one]), RATE) == pytest.approx(-20.0, abs=0.1)
    assert integrated_lufs(np.zeros((RATE, 2)), RATE) == -math.inf
    assert integrated_lufs(np.column_stack([one, one])[: RATE // 4], RATE) == -math.inf  # < 400 ms


def test_the_true_peak_is_found_between_samples():
    """A sine at a quarter of the sample rate, 45 degrees off: every sample is 3 dB under the
    wave's peak, which the four-times oversampling finds."""
    wave = tone(0.5, 1.0, RATE / 4, math.pi / 4)
    stereo = np.column_stack([wave, wave])
    sample_peak = 20 * math.log10(np.abs(wave).max())
    assert sample_peak == pytest.approx(20 * math.log10(0.5) - 3.01, abs=0.01)
    assert true_peak_dbtp(stereo) == pytest.approx(20 * math.log10(0.5), abs=0.2)


def test_the_gain_brings_a_clip_to_the_target_and_keeps_the_peak_under_the_ceiling():
    quiet = np.column_stack([tone(10 ** (-30 / 20))] * 2)  # -30 LUFS
    level = level_for(quiet, RATE, -23.0)
    assert level.measured_lufs == pytest.approx(-30, abs=0.1) and level.gain_db == pytest.approx(
        7, abs=0.1
    )
    louder = at_level(quiet, level)
    assert integrated_lufs(louder, RATE) == pytest.approx(-23.0, abs=0.01)
    # a click at -4.4 dBFS over the tone: 7 dB louder, it would peak at +2.6 dBTP
    spiky = quiet.copy()
    spiky[RATE, :] = 0.6
    held = level_for(spiky, RATE, -23.0)
    assert held.peak_after_dbtp == pytest.approx(PEAK_CEILING_DBTP, abs=1e-9)
    assert held.lufs < -23.5 and true_peak_dbtp(at_level(spiky, held)) <= PEAK_CEILING_DBTP + 0.01
    assert level_for(np.zeros((RATE, 2)), RATE, -23.0).gain_db == 0.0
