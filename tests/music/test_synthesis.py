"""Re-synthesis of excerpts with FluidSynth: shape, timing, fixed velocity and gain, pedal, fades,
determinism, the WAV writer and bad input."""

from __future__ import annotations

import wave
from pathlib import Path

import numpy as np
import pytest

from m2p_eval.errors import InputError
from m2p_eval.music.synthesis import (
    DEFAULT_SOUNDFONT,
    default_soundfont,
    render_excerpt,
    write_wav,
)

SR = 22050
NO_PEDAL = np.zeros((0, 3))


def rms(audio: np.ndarray, start_s: float, end_s: float, sample_rate: int = SR) -> float:
    segment = audio[int(start_s * sample_rate) : int(end_s * sample_rate)].astype(np.float64)
    return float(np.sqrt(np.mean(segment**2)))


def one_note(onset: float, offset: float, pitch: int = 60, velocity: int = 80) -> np.ndarray:
    return np.array([[onset, offset, pitch, velocity]], dtype=np.float64)


def test_default_soundfont_is_pretty_midis() -> None:
    assert default_soundfont() == DEFAULT_SOUNDFONT
    assert DEFAULT_SOUNDFONT.name == "TimGM6mb.sf2"
    assert DEFAULT_SOUNDFONT.is_file()


def test_shape_dtype_and_energy_after_onset() -> None:
    audio = render_excerpt(one_note(0.5, 1.2), NO_PEDAL, 0.0, 1.5, sample_rate=SR)
    assert audio.shape == (round(1.5 * SR), 2)
    assert audio.dtype == np.float32
    assert np.all(np.abs(audio) <= 1.0)
    assert rms(audio, 0.0, 1.5) > 1e-3
    assert rms(audio, 0.5, 0.6) > 100 * max(rms(audio, 0.1, 0.4), 1e-7)


def test_sample_count_is_rounded_duration() -> None:
    audio = render_excerpt(one_note(0.0, 0.1), NO_PEDAL, 0.0, 0.12345, sample_rate=SR)
    assert audio.shape == (round(0.12345 * SR), 2)


def test_velocity_is_fixed() -> None:
    notes = np.array([[0.1, 0.6, 60, 30], [0.3, 0.9, 67, 30]], dtype=np.float64)
    loud = notes.copy()
    loud[:, 3] = 120
    quiet_audio = render_excerpt(notes, NO_PEDAL, 0.0, 1.0, sample_rate=SR)
    loud_audio = render_excerpt(loud, NO_PEDAL, 0.0, 1.0, sample_rate=SR)
    np.testing.assert_array_equal(quiet_audio, loud_audio)
    # ... while the fixed velocity itself does change the sound.
    other = render_excerpt(notes, NO_PEDAL, 0.0, 1.0, velocity=120, sample_rate=SR)
    assert rms(other, 0.1, 0.6) > 1.2 * rms(quiet_audio, 0.1, 0.6)


def test_note_sounding_at_start_is_heard_at_once() -> None:
    audio = render_excerpt(one_note(0.5, 3.0), NO_PEDAL, 1.0, 1.0, sample_rate=SR, fade_s=0.0)
    assert rms(audio, 0.0, 0.1) > 1e-3
    # It starts on the first sample: the same as the note struck at the excerpt's start.
    struck = render_excerpt(one_note(1.0, 3.0), NO_PEDAL, 1.0, 1.0, sample_rate=SR, fade_s=0.0)
    np.testing.assert_array_equal(audio, struck)
    # A note that ended before the excerpt is not heard.
    gone = render_excerpt(one_note(0.0, 0.5), NO_PEDAL, 1.0, 1.0, sample_rate=SR)
    assert rms(gone, 0.0, 1.0) < 1e-4


def test_sustain_pedal_makes_a_note_ring() -> None:
    notes = one_note(0.1, 0.3)
    down = np.array([[0.0, 127, 0], [1.5, 0, 0]], dtype=np.float64)
    dry = render_excerpt(notes, NO_PEDAL, 0.0, 1.2, sample_rate=SR)
    held = render_excerpt(notes, down, 0.0, 1.2, sample_rate=SR)
    assert rms(held, 0.75, 0.85) > 5 * max(rms(dry, 0.75, 0.85), 1e-6)


def test_pedal_state_at_start_is_applied() -> None:
    # The pedal went down before the excerpt and comes up after it: the note still rings.
    notes = one_note(1.1, 1.3)
    pedal = np.array([[0.2, 127, 0], [5.0, 0, 0]], dtype=np.float64)
    held = render_excerpt(notes, pedal, 1.0, 1.2, sample_rate=SR)
    dry = render_excerpt(notes, NO_PEDAL, 1.0, 1.2, sample_rate=SR)
    assert rms(held, 0.75, 0.85) > 5 * max(rms(dry, 0.75, 0.85), 1e-6)
    # Released before the excerpt: no effect.
    released = np.array([[0.2, 127, 0], [0.5, 0, 0]], dtype=np.float64)
    np.testing.assert_array_equal(render_excerpt(notes, released, 1.0, 1.2, sample_rate=SR), dry)


def test_deterministic() -> None:
    notes = np.array([[0.0, 0.4, 60, 90], [0.2, 0.8, 64, 40], [0.5, 1.0, 67, 70]])
    pedal = np.array([[0.1, 127, 0], [0.7, 0, 0]])
    first = render_excerpt(notes, pedal, 0.0, 1.0, sample_rate=SR)
    second = render_excerpt(notes, pedal, 0.0, 1.0, sample_rate=SR)
    np.testing.assert_array_equal(first, second)


def test_fades_at_both_ends() -> None:
    audio = render_excerpt(one_note(0.0, 2.0), NO_PEDAL, 0.0, 0.5, sample_rate=SR, fade_s=0.05)
    assert np.all(np.abs(audio[:3]) < 1e-3)
    assert np.all(np.abs(audio[-3:]) < 1e-3)
    assert rms(audio, 0.2, 0.3) > 1e-3
    # The fades are linear ramps over 0.05 s applied to the unfaded render; the middle is kept.
    unfaded = render_excerpt(one_note(0.0, 2.0), NO_PEDAL, 0.0, 0.5, sample_rate=SR, fade_s=0.0)
    k = round(0.05 * SR)
    ramp = (np.arange(k, dtype=np.float32) / k)[:, None]
    np.testing.assert_array_equal(audio[:k], unfaded[:k] * ramp)
    np.testing.assert_array_equal(audio[-k:], unfaded[-k:] * ramp[::-1])
    np.testing.assert_array_equal(audio[k:-k], unfaded[k:-k])
    assert rms(unfaded, 0.5 - 0.01, 0.5) > 5 * rms(audio, 0.5 - 0.01, 0.5)


def test_gain_is_fixed_not_normalised() -> None:
    notes = np.array([[0.1, 0.8, 60, 64], [0.1, 0.8, 64, 64]])
    base = render_excerpt(notes, NO_PEDAL, 0.0, 1.0, sample_rate=SR, gain=0.3)
    double = render_excerpt(notes, NO_PEDAL, 0.0, 1.0, sample_rate=SR, gain=0.6)
    assert rms(double, 0.0, 1.0) / rms(base, 0.0, 1.0) == pytest.approx(2.0, rel=0.05)


def test_write_wav_round_trip(tmp_path: Path) -> None:
    audio = render_excerpt(one_note(0.0, 0.3), NO_PEDAL, 0.0, 0.4, sample_rate=SR)
    path = tmp_path / "clip.wav"
    write_wav(path, audio, SR)
    with wave.open(str(path), "rb") as reader:
        assert reader.getnchannels() == 2
        assert reader.getsampwidth() == 2
        assert reader.getframerate() == SR
        frames = reader.readframes(reader.getnframes())
    pcm = np.frombuffer(frames, dtype="<i2").reshape(-1, 2)
    np.testing.assert_allclose(pcm / 32767.0, audio, atol=1 / 32767)
    assert [p.name for p in tmp_path.iterdir()] == ["clip.wav"]  # no temporary file left


def test_missing_soundfont(tmp_path: Path) -> None:
    missing = tmp_path / "absent.sf2"
    with pytest.raises(InputError, match="absent.sf2"):
        render_excerpt(one_note(0.0, 0.1), NO_PEDAL, 0.0, 0.2, soundfont=missing)


def test_unreadable_soundfont(tmp_path: Path) -> None:
    text = tmp_path / "notes.sf2"
    text.write_text("this is not a SoundFont\n")
    with pytest.raises(InputError, match="notes.sf2"):
        render_excerpt(one_note(0.0, 0.1), NO_PEDAL, 0.0, 0.2, soundfont=text)


@pytest.mark.parametrize(
    ("start_s", "duration_s", "velocity", "message"),
    [
        (-0.1, 1.0, 64, "start"),
        (0.0, 0.0, 64, "duration"),
        (0.0, -1.0, 64, "duration"),
        (0.0, 1.0, 0, "velocity"),
        (0.0, 1.0, 128, "velocity"),
    ],
)
def test_bad_arguments(start_s: float, duration_s: float, velocity: int, message: str) -> None:
    with pytest.raises(InputError, match=message):
        render_excerpt(one_note(0.0, 0.1), NO_PEDAL, start_s, duration_s, velocity=velocity)
