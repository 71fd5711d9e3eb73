"""Clips at one loudness: every clip's audio plays at the study's ``loudness_lufs``.

Listening tests play their stimuli at one loudness (ITU-T P.808, EBU R 128). Each clip's
synthesised audio is measured with the integrated loudness of ITU-R BS.1770-4 (K-weighting,
400 ms blocks, the absolute and relative gates; pyloudnorm's meter) and given one gain: a
piece's conditions share one audio track, so they share the gain too. The gain is kept below what
would put the true peak above :data:`PEAK_CEILING_DBTP` (BS.1770-4 Annex 2: the peak of the
signal oversampled four times), so that nothing clips; such a clip stays quieter than the target,
and :class:`Level` says by how much.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: No clip's true peak goes above this (dBTP): EBU R 128's ceiling for programmes.
PEAK_CEILING_DBTP = -1.0
#: BS.1770-4 Annex 2: the true peak is read from the signal oversampled this many times.
OVERSAMPLING = 4


@dataclass(frozen=True)
class Level:
    """A clip's audio as measured (``measured_lufs``, ``peak_dbtp``: before the gain) and the
    ``gain_db`` applied; ``measured_lufs`` is -inf for silence (then the gain is 0 dB)."""

    measured_lufs: float
    peak_dbtp: float
    gain_db: float

    @property
    def lufs(self) -> float:
        """The loudness after the gain, LUFS."""
        return self.measured_lufs + self.gain_db

    @property
    def peak_after_dbtp(self) -> float:
        return self.peak_dbtp + self.gain_db


def integrated_lufs(audio: np.ndarray, sample_rate: int) -> float:
    """The integrated loudness (ITU-R BS.1770-4) of ``audio`` ((n,) or (n, channels), floats of
    full scale 1), in LUFS; -inf for silence or a clip under one 400 ms block."""
    import pyloudnorm

    audio = np.asarray(audio, dtype=np.float64)
    if len(audio) < int(0.4 * sample_rate) or not np.any(audio):
        return -math.inf
    with np.errstate(divide="ignore"):
        return float(pyloudnorm.Meter(sample_rate).integrated_loudness(audio))


def true_peak_dbtp(audio: np.ndarray) -> float:
    """The true peak of ``audio`` in dB of full scale (dBTP): the largest magnitude of the
    signal oversampled four times (ITU-R BS.1770-4 Annex 2); -inf for silence."""
    from scipy.signal import resample_poly

    audio = np.asarray(audio, dtype=np.float64)
    if not np.any(audio):
        return -math.inf
    peak = float(np.max(np.abs(resample_poly(audio, OVERSAMPLING, 1, axis=0))))
    return 20 * math.log10(max(peak, float(np.max(np.abs(audio)))))


def level_for(audio: np.ndarray, sample_rate: int, target_lufs: float) -> Level:
    """The gain that brings ``audio`` to ``target_lufs``, kept under the true-peak ceiling."""
    measured = integrated_lufs(audio, sample_rate)
    peak = true_peak_dbtp(audio)
    if not math.isfinite(measured):
        return Level(measured, peak, 0.0)
    gain = min(target_lufs - measured, PEAK_CEILING_DBTP - peak)
    return Level(measured, peak, gain)


def at_level(audio: np.ndarray, level: Level) -> np.ndarray:
    """``audio`` with ``level``'s gain applied (float32)."""
    return (np.asarray(audio, dtype=np.float64) * 10 ** (level.gain_db / 20)).astype(np.float32)
