"""Re-synthesise a performance's MIDI as audio at one fixed velocity: the perception study's
clips, and the reference that a video's own sound is lined up with (``m2p-eval import-video``).

Every note-on is sent at the same velocity so that loudness and dynamics cannot give the
condition away; the synthesiser's gain is fixed too, and ``render`` then gives each piece one
gain that brings its clips to the study's loudness (:mod:`m2p_eval.stimuli.loudness`).

Audio comes from FluidSynth with a General MIDI SoundFont (by default the
``TimGM6mb.sf2`` that ships inside pretty_midi), rendered offline with ``get_samples`` between
events, so event timing is sample-accurate. Reverb and chorus are off, so clips are dry, and the
output is deterministic: the same inputs give the same samples.

All notes play on MIDI channel 0 with one program (``program``, 0 = acoustic grand piano), and
sustain-pedal (CC64) events of every channel act on it: the clips render one piano.
"""

from __future__ import annotations

import io
import wave
from os import PathLike
from pathlib import Path

import fluidsynth
import numpy as np
import pretty_midi

from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically

DEFAULT_SOUNDFONT = Path(pretty_midi.__file__).parent / "TimGM6mb.sf2"
SUSTAIN_PEDAL_CONTROL = 64
_CHANNEL = 0
# Order of events that fall on the same sample: pedal, then note-offs, then note-ons (so a key
# released and struck again on one sample sounds again).
_PEDAL, _NOTE_OFF, _NOTE_ON = 0, 1, 2


def default_soundfont() -> Path:
    """The General MIDI SoundFont installed with pretty_midi (``TimGM6mb.sf2``)."""
    return DEFAULT_SOUNDFONT


def _check_arguments(
    notes: np.ndarray,
    pedal: np.ndarray,
    start_s: float,
    duration_s: float,
    velocity: int,
    sample_rate: int,
    gain: float,
    fade_s: float,
) -> None:
    if notes.ndim != 2 or notes.shape[1] != 4:
        raise InputError(
            f"Notes to render must be an (n, 4) array of onset_s, offset_s, pitch, velocity; "
            f"got shape {notes.shape}."
        )
    if pedal.ndim != 2 or pedal.shape[1] != 3:
        raise InputError(
            f"Pedal events to render must be an (m, 3) array of time_s, value, channel; "
            f"got shape {pedal.shape}."
        )
    if not np.isfinite(start_s) or start_s < 0:
        raise InputError(f"The excerpt's start must be a time of 0 s or later; got {start_s} s.")
    if not np.isfinite(duration_s) or duration_s <= 0:
        raise InputError(f"The excerpt's duration must be more than 0 s; got {duration_s} s.")
    if isinstance(velocity, bool) or int(velocity) != velocity or not 1 <= velocity <= 127:
        raise InputError(f"The fixed velocity must be an integer from 1 to 127; got {velocity}.")
    if int(sample_rate) != sample_rate or sample_rate <= 0:
        raise InputError(f"The sample rate must be a positive integer; got {sample_rate}.")
    if not np.isfinite(gain) or gain < 0:
        raise InputError(f"The synthesiser gain must be 0 or more; got {gain}.")
    if not np.isfinite(fade_s) or fade_s < 0:
        raise InputError(f"The fade length must be 0 s or more; got {fade_s} s.")


def _check_soundfont(soundfont: str | PathLike[str] | None) -> Path:
    path = DEFAULT_SOUNDFONT if soundfont is None else Path(soundfont)
    if not path.exists():
        raise InputError(f"SoundFont {path} does not exist; expected a .sf2 file.", path)
    if not path.is_file():
        raise InputError(f"{path} is not a file; expected a SoundFont (.sf2).", path)
    return path


def _events(
    notes: np.ndarray,
    pedal: np.ndarray,
    start_s: float,
    n_samples: int,
    sample_rate: int,
) -> list[tuple[int, int, int, int]]:
    """(sample, kind, order, value) of every event in the excerpt, in the order to send them.

    ``value`` is the pitch of a note event and the CC64 value of a pedal event.
    """
    end_s = start_s + n_samples / sample_rate

    def sample_at(time_s: float) -> int:
        return int(min(max(round((time_s - start_s) * sample_rate), 0), n_samples))

    events: list[tuple[int, int, int, int]] = []
    times = pedal[:, 0]
    in_time_order = np.argsort(times, kind="stable")
    before = in_time_order[times[in_time_order] <= start_s]
    if len(before):
        # Pedal state at the excerpt's start: the value of the last event at or before it.
        events.append((0, _PEDAL, -1, int(pedal[before[-1], 1])))
    for order in in_time_order:
        time_s = times[order]
        if start_s < time_s < end_s:
            events.append((sample_at(time_s), _PEDAL, int(order), int(pedal[order, 1])))
    for order, (onset, offset, pitch, _) in enumerate(notes):
        if not 0 <= pitch <= 127 or offset <= start_s or onset >= end_s or offset <= onset:
            continue
        on = sample_at(onset)
        events.append((on, _NOTE_ON, order, int(pitch)))
        # A note shorter than a sample still ends one sample after it starts.
        off = max(sample_at(offset), on + 1)
        if offset < end_s and off < n_samples:
            events.append((off, _NOTE_OFF, order, int(pitch)))
    events.sort()
    return events


def render_excerpt(
    notes: np.ndarray,
    pedal: np.ndarray,
    start_s: float,
    duration_s: float,
    velocity: int = 64,
    soundfont: str | PathLike[str] | None = None,
    sample_rate: int = 44100,
    gain: float = 0.5,
    fade_s: float = 0.05,
    program: int = 0,
) -> np.ndarray:
    """Render ``[start_s, start_s + duration_s)`` of a performance as float32 stereo audio.

    ``notes`` is (n, 4) onset_s, offset_s, pitch, velocity and ``pedal`` is (m, 3) time_s, value,
    channel, as in :class:`m2p_eval.music.midi.MidiPerformance`. Every note-on is sent at
    ``velocity`` (the notes' own velocities are ignored); notes already sounding at ``start_s``
    start on the first sample, and notes end at their offsets. The sustain-pedal state at
    ``start_s`` is applied first, then later pedal events in time order. The gain is fixed (no
    normalisation) and linear fades of ``fade_s`` are applied at both ends. Returns an array of
    shape (round(duration_s * sample_rate), 2) with samples in [-1, 1].
    """
    notes = np.asarray(notes, dtype=np.float64)
    pedal = np.asarray(pedal, dtype=np.float64)
    if notes.size == 0:
        notes = notes.reshape(0, 4)
    if pedal.size == 0:
        pedal = pedal.reshape(0, 3)
    _check_arguments(notes, pedal, start_s, duration_s, velocity, sample_rate, gain, fade_s)
    path = _check_soundfont(soundfont)
    sample_rate = int(sample_rate)
    n_samples = int(round(duration_s * sample_rate))
    if n_samples == 0:
        raise InputError(
            f"The excerpt's duration of {duration_s} s is shorter than one sample at "
            f"{sample_rate} Hz."
        )
    events = _events(notes, pedal, float(start_s), n_samples, sample_rate)

    synth = fluidsynth.Synth(
        gain=float(gain),
        samplerate=sample_rate,
        **{"synth.reverb.active": 0, "synth.chorus.active": 0},
    )
    try:
        sfid = synth.sfload(str(path))
        if sfid == -1:
            raise InputError(
                f"{path} could not be loaded as a SoundFont; expected a .sf2 file.", path
            )
        synth.program_select(_CHANNEL, sfid, 0, int(program))
        chunks: list[np.ndarray] = []
        rendered = 0
        for sample, kind, _, value in events:
            if sample > rendered:
                chunks.append(synth.get_samples(sample - rendered))
                rendered = sample
            if kind == _PEDAL:
                synth.cc(_CHANNEL, SUSTAIN_PEDAL_CONTROL, min(max(value, 0), 127))
            elif kind == _NOTE_OFF:
                synth.noteoff(_CHANNEL, value)
            else:
                synth.noteon(_CHANNEL, value, int(velocity))
        if rendered < n_samples:
            chunks.append(synth.get_samples(n_samples - rendered))
    finally:
        synth.delete()

    interleaved = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int16)
    audio = (interleaved.astype(np.float32) / 32768.0).reshape(-1, 2)
    fade = min(int(round(fade_s * sample_rate)), n_samples // 2)
    if fade > 0:
        ramp = (np.arange(fade, dtype=np.float32) / fade)[:, None]
        audio[:fade] *= ramp
        audio[n_samples - fade :] *= ramp[::-1]
    return audio


def write_wav(path: str | PathLike[str], audio: np.ndarray, sample_rate: int) -> None:
    """Write float audio in [-1, 1], (n,) mono or (n, channels), as a 16-bit PCM WAV, atomically."""
    path = Path(path)
    audio = np.asarray(audio, dtype=np.float64)
    if audio.ndim == 1:
        audio = audio[:, None]
    if audio.ndim != 2 or audio.shape[1] < 1:
        raise InputError(
            f"Audio for {path} must be (n,) or (n, channels); got shape {audio.shape}.", path
        )
    write_atomically(path, wav_bytes(audio, sample_rate))


def wav_bytes(audio: np.ndarray, sample_rate: int) -> bytes:
    """Float audio in [-1, 1], (n,) mono or (n, channels), as the bytes of a 16-bit PCM WAV."""
    audio = np.asarray(audio, dtype=np.float64)
    if audio.ndim == 1:
        audio = audio[:, None]
    pcm = np.round(np.clip(audio, -1.0, 1.0) * 32767.0).astype("<i2")
    buffer = io.BytesIO()
    with wave.open(buffer, "wb") as writer:
        writer.setnchannels(audio.shape[1])
        writer.setsampwidth(2)
        writer.setframerate(int(sample_rate))
        writer.writeframes(pcm.tobytes())
    return buffer.getvalue()
