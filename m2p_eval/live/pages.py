"""The live page's HTTP routes: the page, what it draws with, its sounds, what was played, and
saving or restarting the session (see :mod:`m2p_eval.live.server` for the whole list)."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
from flask import Blueprint, Response, jsonify, render_template

from m2p_eval.live.app_state import app_state
from m2p_eval.live.recording import save_session
from m2p_eval.pose.joints import JOINT_NAMES, LIMBS

SAMPLE_RATE = 44100
SAMPLE_S = 1.6  # seconds of each rendered note (its release is in the page)
SAMPLE_GAIN = (
    12.0  # one note peaks at about 0.3 of full scale (the clips' mix peaks at 0.03 a note)
)

bp = Blueprint("pages", __name__)


@bp.get("/")
def page():
    return render_template("live.html", checkpoint=app_state().checkpoint_name)


@bp.get("/config.json")
def config():
    state = app_state()
    session, style = state.session, state.style
    settings = session.checkpoint.settings
    metronome = session.metronome
    return jsonify(
        {
            "fps": session.fps,
            "width": state.width,
            "height": state.height,
            "delay_frames": session.delay_frames,
            "delay_s": session.delay_s,
            "tau_frames": session.checkpoint.config.window_half,
            "smoothing_frames": settings.smoothing_frames,
            "joints": list(JOINT_NAMES),
            "limbs": [list(limb) for limb in LIMBS],
            "style": asdict(style),
            "joint_colors": [style.joint_color(j) for j in range(len(JOINT_NAMES))],
            "keys": state.keys,
            "metronome": None
            if metronome is None
            else {"bpm": metronome.bpm, "beats_per_bar": metronome.beats_per_bar},
            "uses_beats": session.checkpoint.config.use_beats,
            "checkpoint": state.checkpoint_name,
            "sources": state.sources,
        }
    )


@bp.get("/background.png")
def background_png():
    return Response(app_state().background_png, mimetype="image/png")


@bp.get("/sample/<int:pitch>.wav")
def sample(pitch: int):
    if not 21 <= pitch <= 108:
        return Response("a piano key is MIDI 21-108", status=404)
    state = app_state()
    with state.samples_lock:
        if pitch not in state.samples:
            state.samples[pitch] = _note_wav(pitch)
    response = Response(state.samples[pitch], mimetype="audio/wav")
    response.headers["Cache-Control"] = "max-age=86400"
    return response


@bp.get("/notes.json")
def notes():
    session = app_state().session
    played = session.played_notes()
    return jsonify(
        {
            "events": [asdict(e) for e in list(session.notes)],
            "notes": played.tolist(),
            "frames": session.frames_made,
            "now": session.now(),
        }
    )


@bp.post("/save")
def save():
    state = app_state()
    with state.save_lock:  # one save at a time: takes.csv is read, then written
        paths = save_session(state.session, state.out_dir, state.checkpoint_name)
    return jsonify({key: str(path) for key, path in paths.items()})


@bp.post("/restart")
def restart():
    app_state().session.restart()
    return jsonify({"ok": True})


def _note_wav(pitch: int) -> bytes:
    """One note at the clips' fixed velocity, rendered by FluidSynth, as a mono 16-bit WAV."""
    from m2p_eval.music.synthesis import render_excerpt, wav_bytes

    notes = np.array([[0.0, SAMPLE_S - 0.3, pitch, 64]])
    audio = render_excerpt(
        notes, np.zeros((0, 3)), 0.0, SAMPLE_S, sample_rate=SAMPLE_RATE, fade_s=0.0
    )
    mono = audio.mean(axis=1) * SAMPLE_GAIN
    fade = int(0.2 * SAMPLE_RATE)
    mono[-fade:] *= np.linspace(1.0, 0.0, fade, dtype=np.float32)
    return wav_bytes(mono, SAMPLE_RATE)
