"""The setup step leaves a working FluidSynth: the library loads and a SoundFont sounds a note."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pretty_midi


def test_fluidsynth_renders_a_note_with_the_bundled_soundfont():
    import fluidsynth  # needs the system library that scripts/install-system-packages.sh installs

    soundfont = Path(pretty_midi.__file__).parent / "TimGM6mb.sf2"
    assert soundfont.is_file()
    synth = fluidsynth.Synth(samplerate=44100.0)
    try:
        font = synth.sfload(str(soundfont))
        assert font >= 0
        synth.program_select(0, font, 0, 0)
        silence = np.asarray(synth.get_samples(4410))
        synth.noteon(0, 69, 100)
        sound = np.asarray(synth.get_samples(44100)).astype(np.float64)
    finally:
        synth.delete()
    assert np.abs(silence).max() <= 2  # dither at most
    left = sound[0::2]
    assert np.sqrt(np.mean(left**2)) > 100  # an audible A4, not silence
    spectrum = np.abs(np.fft.rfft(left[:32768] * np.hanning(32768)))
    peak_hz = np.argmax(spectrum) * 44100 / 32768
    assert abs(peak_hz - 440) < 5 or abs(peak_hz - 880) < 10  # the fundamental or its octave
