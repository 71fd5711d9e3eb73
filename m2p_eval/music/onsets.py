"""Lining a recording up with its MIDI: where in a video's sound the performance's time 0 falls.

Both sounds become an onset-strength envelope: the spectral flux of the log-compressed
magnitude spectrum (a 46 ms Hann window every 5 ms at 22,050 Hz; the increases summed over the
bins, the envelope's 1 s running mean taken away). The MIDI is synthesised first
(:mod:`m2p_eval.music.synthesis`), so both envelopes come from a piano's sound. The offset is the
lag that maximises their normalised cross-correlation, refined between envelope frames by a
parabola through the peak and its neighbours: ``video time = MIDI time + offset_s``.

Its confidence is how much the peak stands out: 1 - (the best correlation at least 0.25 s from
the peak) / (the peak), from 0 (another lag fits as well) to 1. An offset whose peak correlation
is under :data:`MIN_PEAK` or whose confidence is under :data:`MIN_CONFIDENCE` is not clear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The envelopes' sample rate (Hz), window (samples) and hop (samples: 5 ms).
RATE = 22050
WINDOW = 1024
HOP = 110
#: Below these the offset is not clear (see the module's docstring).
MIN_PEAK = 0.3
MIN_CONFIDENCE = 0.2
#: Lags this close to the peak (seconds) belong to it, not to a rival.
PEAK_WIDTH_S = 0.25


@dataclass(frozen=True)
class Offset:
    """``seconds``: video time = MIDI time + seconds; ``peak``: the correlation at it (the
    product of the standardised envelopes a shared frame: about -1 to 1, a little over 1 where
    the overlap is short); ``confidence``: 0 to 1 (the module's docstring)."""

    seconds: float
    peak: float
    confidence: float

    @property
    def clear(self) -> bool:
        return self.peak >= MIN_PEAK and self.confidence >= MIN_CONFIDENCE


def onset_strength(audio: np.ndarray, rate: int = RATE) -> np.ndarray:
    """The onset-strength envelope of mono ``audio`` at ``rate`` Hz, one value every
    :data:`HOP` samples (5 ms at 22,050 Hz)."""
    from scipy.ndimage import uniform_filter1d
    from scipy.signal import stft

    audio = np.asarray(audio, dtype=np.float64)
    if audio.ndim == 2:
        audio = audio.mean(axis=1)
    _, _, spectrum = stft(
        audio, rate, window="hann", nperseg=WINDOW, noverlap=WINDOW - HOP, boundary=None
    )
    magnitude = np.log1p(100.0 * np.abs(spectrum))
    flux = np.maximum(np.diff(magnitude, axis=1), 0.0).sum(axis=0)
    flux = np.concatenate([[0.0], flux])
    frames_per_second = rate / HOP
    return flux - uniform_filter1d(flux, size=int(frames_per_second), mode="nearest")


def find_offset(reference: np.ndarray, recording: np.ndarray, max_lag_s: float) -> Offset:
    """Where ``reference`` (the MIDI's envelope) starts in ``recording`` (the video's), within
    ``max_lag_s`` seconds either way: the lag of the best normalised cross-correlation."""
    from scipy.signal import correlate

    step = HOP / RATE
    a = (reference - reference.mean()) / (reference.std() or 1.0)
    b = (recording - recording.mean()) / (recording.std() or 1.0)
    full = correlate(b, a, mode="full", method="fft")  # index i: lag i - (len(a) - 1)
    lags = np.arange(len(full)) - (len(a) - 1)
    overlap = np.array([_overlap(lag, len(a), len(b)) for lag in lags], dtype=float)
    usable = (np.abs(lags) * step <= max_lag_s) & (overlap >= 0.5 * min(len(a), len(b)))
    if not usable.any():
        return Offset(0.0, 0.0, 0.0)
    score = np.where(usable, full / np.maximum(overlap, 1.0), -np.inf)
    best = int(np.argmax(score))
    rivals = usable & (np.abs(lags - lags[best]) * step >= PEAK_WIDTH_S)
    runner_up = float(score[rivals].max()) if rivals.any() else 0.0
    peak = float(score[best])
    shift = _parabola(score, best)
    confidence = 0.0 if peak <= 0 else float(np.clip(1.0 - max(runner_up, 0.0) / peak, 0, 1))
    return Offset((lags[best] + shift) * step, peak, confidence)


def _overlap(lag: int, n_reference: int, n_recording: int) -> int:
    """How many envelope frames the two share at ``lag``."""
    return max(0, min(n_reference, n_recording - lag) - max(0, -lag))


def _parabola(score: np.ndarray, best: int) -> float:
    """The peak's position between frames: the vertex of the parabola through it and its
    neighbours (-0.5 to 0.5 frames)."""
    if best == 0 or best == len(score) - 1:
        return 0.0
    left, middle, right = score[best - 1], score[best], score[best + 1]
    if not (np.isfinite(left) and np.isfinite(right)):
        return 0.0
    bend = left - 2 * middle + right
    return 0.0 if bend >= 0 else float(np.clip(0.5 * (left - right) / bend, -0.5, 0.5))
