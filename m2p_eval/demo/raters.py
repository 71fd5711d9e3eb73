"""Simulated raters that judge a clip by what it shows and sounds like, never by its condition.

A rater downloads the clip it is shown (over the survey's HTTP interface) and decodes it small
and grey. Each design has its rater:

- ``rating`` (:class:`MotionRater`): the clip's motion energy, the mean absolute change of the
  picture from one frame to the next (the background and keyboard stand still, so this is the
  skeleton's motion); the answer grows with the logarithm of the energy relative to a reference
  (the mean over the study's clips, as a person who has seen such videos knows what typical
  motion looks like), plus the rater's own bias and noise.
- ``preference`` (:class:`PreferenceRater`): the same energy of each half of a side-by-side clip;
  the livelier half looks more human, the more so the larger the log-ratio, plus noise.
- ``appropriateness`` (:class:`FitRater`): how well each half's motion accents line up with the
  note onsets heard in the clip's audio: the correlation (best over a lag of 0-3 frames, the
  motion following the sound) between the half's frame-to-frame motion energy and the audio's
  onset strength (the rise of its loudness, frame by frame); the half that follows the music
  better fits it better, plus noise.

They are stand-ins for people, labelled as such in every output.
"""

from __future__ import annotations

import hashlib
import math
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 180, 120
#: A side-by-side clip decoded small: two halves of WIDTH and the divider (8 px of 720) between.
GAP = 2
#: Lags, in frames, over which a motion may follow the note onsets it answers.
MAX_LAG = 3


def motion_energy(video: bytes) -> float:
    """Mean absolute frame-to-frame change of the clip decoded at 180x120 grey (0-255 scale)."""
    from m2p_eval.stimuli.encode import decode_frames

    frames = decode_frames(video, size=(WIDTH, HEIGHT), gray=True).astype(np.float32)
    if len(frames) < 2:
        return 0.0
    return float(np.abs(np.diff(frames, axis=0)).mean())


def half_energies(video: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Per frame step, the motion energy of the left and of the right half of a side-by-side
    clip (decoded at 2 x 180 + 2 by 120 grey)."""
    from m2p_eval.stimuli.encode import decode_frames

    frames = decode_frames(video, size=(2 * WIDTH + GAP, HEIGHT), gray=True).astype(np.float32)
    steps = np.abs(np.diff(frames, axis=0))
    return steps[:, :, :WIDTH].mean(axis=(1, 2)), steps[:, :, WIDTH + GAP :].mean(axis=(1, 2))


def onset_strength(video: bytes, n_frames: int) -> np.ndarray:
    """Per frame step (of ``n_frames`` frames), how much louder the clip's audio got: the rise
    of its log RMS from one video frame to the next, 0 where it fell."""
    from m2p_eval.stimuli.encode import decode_audio

    audio = decode_audio(video).mean(axis=1)
    edges = np.linspace(0, len(audio), n_frames + 1).astype(int)
    rms = np.array(
        [
            np.sqrt(np.mean(audio[a:b] ** 2) + 1e-10)
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        ]
    )
    return np.maximum(np.diff(np.log(rms)), 0.0)


def alignment(motion: np.ndarray, onsets: np.ndarray) -> float:
    """The best correlation of ``motion`` following ``onsets`` by 0 to MAX_LAG frames."""
    best = -1.0
    for lag in range(MAX_LAG + 1):
        a, b = onsets[: len(onsets) - lag], motion[lag : len(onsets)]
        if len(a) > 2 and a.std() > 0 and b.std() > 0:
            best = max(best, float(np.corrcoef(a, b)[0, 1]))
    return best


def _answer(lead: float) -> int:
    """A lead of the left half (positive) or the right (negative) as one of the five answers."""
    for threshold, answer in ((1.0, 1), (0.35, 2), (-0.35, 3), (-1.0, 4)):
        if lead > threshold:
            return answer
    return 5


class Measured:
    """A value of each clip computed once, however many raters see it (keyed by its bytes)."""

    def __init__(self, measure) -> None:
        self.measure, self._values, self._lock = measure, {}, threading.Lock()

    def __call__(self, video: bytes):
        key = hashlib.sha256(video).hexdigest()
        with self._lock:
            if key in self._values:
                return self._values[key]
        value = self.measure(video)
        with self._lock:
            self._values[key] = value
        return value


class EnergyCache(Measured):
    """Each clip's motion energy computed once however many raters see it."""

    def __init__(self) -> None:
        super().__init__(motion_energy)


def reference_energy(clips: list[Path], cache: EnergyCache) -> float:
    """The geometric mean motion energy of the study's clips (both conditions together)."""
    values = [max(cache(path.read_bytes()), 1e-6) for path in clips]
    return float(math.exp(np.mean(np.log(values))))


@dataclass
class MotionRater:
    """One simulated rater: rating = 3 + gain * log(energy / reference) + bias + noise."""

    index: int
    reference: float
    cache: EnergyCache
    seed: int = 0
    gain: float = 1.2
    bias_sd: float = 0.4
    noise_sd: float = 0.7

    def __post_init__(self) -> None:
        rng = np.random.default_rng([self.seed, self.index])
        self.bias = float(rng.normal(0, self.bias_sd))

    def __call__(self, clip_id: str, video: bytes | None) -> int:
        if video is None:
            raise ValueError("a motion rater needs the clip itself")
        energy = max(self.cache(video), 1e-6)
        # the noise depends on the rater and the clip, not on the order they came in
        rng = np.random.default_rng([self.seed, self.index, int(clip_id, 16)])
        score = (
            3
            + self.gain * math.log(energy / self.reference)
            + self.bias
            + rng.normal(0, self.noise_sd)
        )
        return int(min(5, max(1, round(score))))


def _halves_energy(video: bytes) -> tuple[float, float]:
    left, right = half_energies(video)
    return max(float(left.mean()), 1e-6), max(float(right.mean()), 1e-6)


def _halves_alignment(video: bytes) -> tuple[float, float]:
    left, right = half_energies(video)
    onsets = onset_strength(video, len(left) + 1)
    return alignment(left, onsets), alignment(right, onsets)


@dataclass
class PreferenceRater:
    """One simulated rater of side-by-side clips: which half looks more human? The livelier:
    lead = gain * log(energy_left / energy_right) + side bias + noise."""

    index: int
    measured: Measured
    seed: int = 0
    gain: float = 1.5
    bias_sd: float = 0.15
    noise_sd: float = 0.6

    def __post_init__(self) -> None:
        rng = np.random.default_rng([self.seed, self.index, 1])
        self.bias = float(rng.normal(0, self.bias_sd))

    def __call__(self, clip_id: str, video: bytes | None) -> int:
        if video is None:
            raise ValueError("a preference rater needs the clip itself")
        left, right = self.measured(video)
        rng = np.random.default_rng([self.seed, self.index, int(clip_id, 16)])
        return _answer(
            self.gain * math.log(left / right) + self.bias + rng.normal(0, self.noise_sd)
        )


@dataclass
class FitRater:
    """One simulated rater of matched and mismatched motion: which half fits the music? The one
    whose motion follows the note onsets better: lead = gain * (alignment_left -
    alignment_right) + side bias + noise."""

    index: int
    measured: Measured
    seed: int = 0
    gain: float = 4.0
    bias_sd: float = 0.15
    noise_sd: float = 0.6

    def __post_init__(self) -> None:
        rng = np.random.default_rng([self.seed, self.index, 2])
        self.bias = float(rng.normal(0, self.bias_sd))

    def __call__(self, clip_id: str, video: bytes | None) -> int:
        if video is None:
            raise ValueError("an appropriateness rater needs the clip itself")
        left, right = self.measured(video)
        rng = np.random.default_rng([self.seed, self.index, int(clip_id, 16)])
        return _answer(self.gain * (left - right) + self.bias + rng.normal(0, self.noise_sd))


def energy_of_halves() -> Measured:
    return Measured(_halves_energy)


def alignment_of_halves() -> Measured:
    return Measured(_halves_alignment)
