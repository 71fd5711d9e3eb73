"""Small inputs made in code, shared by several test modules."""

from __future__ import annotations

import atexit
import functools
import json
import shutil
import tempfile
from pathlib import Path

import mido
import numpy as np

from m2p_eval.data.virtual_pianist import SynthConfig, synthesize_dataset
from m2p_eval.model.network import ModelConfig


def write_notes_midi(
    path: Path,
    notes: list[tuple[float, float, int, int]],
    bpm: float = 120.0,
    ticks_per_beat: int = 480,
    channel: int = 0,
) -> Path:
    """A type-0 MIDI file of (onset_s, offset_s, pitch, velocity) notes at a constant tempo."""
    tempo = mido.bpm2tempo(bpm)
    seconds_per_tick = tempo / 1e6 / ticks_per_beat
    events = [(0, mido.MetaMessage("set_tempo", tempo=tempo))]
    for onset, offset, pitch, velocity in notes:
        events.append(
            (
                round(onset / seconds_per_tick),
                mido.Message("note_on", note=pitch, velocity=velocity, channel=channel),
            )
        )
        events.append(
            (
                round(offset / seconds_per_tick),
                mido.Message("note_off", note=pitch, velocity=0, channel=channel),
            )
        )
    events.sort(key=lambda e: (e[0], e[1].type != "note_off"))
    track, tick = mido.MidiTrack(), 0
    for at, message in events:
        track.append(message.copy(time=at - tick))
        tick = at
    midi = mido.MidiFile(type=0, ticks_per_beat=ticks_per_beat)
    midi.tracks.append(track)
    midi.save(path)
    return path


def random_notes(seconds: float, seed: int, notes_per_second: float = 6.0) -> np.ndarray:
    """Seeded random notes (onset_s, offset_s, pitch, velocity) within [0, seconds)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * notes_per_second)
    onsets = np.sort(rng.uniform(0, seconds - 1.0, n))
    offsets = onsets + rng.uniform(0.05, 0.9, n)
    pitches = rng.integers(36, 96, n)
    return np.column_stack([onsets, offsets, pitches, np.full(n, 64)]).astype(np.float64)


# A network small enough to train in seconds in tests (the paper's sizes are ModelConfig()).
SMALL_MODEL = ModelConfig(
    window_half=10,
    performance_layers=((4, (5, 5), (3, 2)), (6, (5, 5), (2, 2))),
    metric_layers=((4, (3, 5), (1, 2)),),
    lstm_sizes=(24, 16),
    performance_features=16,
)


def small_virtual_pianist(
    root: Path, pieces: int = 2, takes: tuple[int, int] = (2, 2), bars: int = 6
) -> Path:
    """A small synthetic data set (2 performers) written under root; returns root."""
    synthesize_dataset(
        root,
        SynthConfig(
            performers=2, pieces=pieces, takes_min=takes[0], takes_max=takes[1], bars=(bars, bars)
        ),
        progress=False,
    )
    return root


CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: Debian's Chromium headless, as root, on a machine with no network (Playwright launches it).
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def small_study(root: Path, clip_s: float = 3.0) -> Path:
    """A virtual-pianist data set (2 performers x 1 piece), a 1-epoch model and ``study init``'s
    study file for it under root; returns the study file (root/study/study.toml)."""
    from m2p_eval.cli import main
    from m2p_eval.data.takes import load_takes, read_takes
    from m2p_eval.model.train import TrainConfig, split_validation, train_model

    small_virtual_pianist(root, pieces=1, bars=8)
    data = load_takes(read_takes(root), 30.0, progress=False)
    train, validation = split_validation(data, 0)
    checkpoint = train_model(
        train, validation, SMALL_MODEL, TrainConfig(epochs=1, chunk_frames=60), progress=False
    )
    checkpoint.save(root / "model.pt")
    study = root / "study" / "study.toml"
    init = ["study", "init", str(root), "--model", str(root / "model.pt"), "-o", str(study)]
    assert main([*init, "--clip-s", str(clip_s)]) == 0
    return study


#: Studies made by :func:`tiny_survey_study` in this process, by their options: encoding the
#: clips is most of a survey test's setup, and the same few studies are asked for again and again.
_TINY_STUDIES: dict[tuple, Path] = {}


@functools.cache
def _tiny_studies_folder() -> Path:
    """A folder of this process's own for the made studies, removed when it ends."""
    folder = Path(tempfile.mkdtemp(prefix="m2p-tiny-studies-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def tiny_survey_study(root: Path, **options) -> Path:
    """A study file with real H.264/AAC clips and their manifest under root (the options are
    :func:`_make_tiny_survey_study`'s). The clips of one set of options are encoded once a process
    and copied after that: the same files, in a folder of the test's own; returns the study file."""
    key = tuple(sorted(options.items()))
    if key not in _TINY_STUDIES:
        made = _tiny_studies_folder() / str(len(_TINY_STUDIES))
        _TINY_STUDIES[key] = _make_tiny_survey_study(made, **options)
    study = _TINY_STUDIES[key]
    shutil.copytree(study.parent / "stimuli", root / "stimuli", dirs_exist_ok=True)
    shutil.copyfile(study, root / "study.toml")
    return root / "study.toml"


def _make_tiny_survey_study(
    root: Path,
    pieces: int = 2,
    clip_s: float = 1.0,
    survey: str = "",
    name: str = "tiny",
    practices: int = 2,
    checks: int = 0,
    sounds: int = 0,
    conditions: tuple[str, ...] = ("human", "generated"),
    design: str = "rating",
) -> Path:
    """A study file with real H.264/AAC clips (a moving square, a tone) and their manifest, for
    survey tests that need no model or SoundFont; ``sounds`` sound-check versions (version k
    plays k + 2 tones, its answer); ``design`` preference or appropriateness: the stimuli as
    render lays side-by-side clips out (each pair in both arrangements; appropriateness pairs
    each piece with the next); returns the study file."""
    from m2p_eval.provenance import file_sha256
    from m2p_eval.stimuli.encode import encode_mp4
    from m2p_eval.study import ManifestRow, derived_id, stimulus_id, write_manifest

    fps, seed = 30.0, 7
    stimuli = root / "stimuli"
    stimuli.mkdir(parents=True, exist_ok=True)
    rows = []
    n = round(clip_s * fps)
    tone = 0.2 * np.sin(2 * np.pi * 440 * np.arange(round(clip_s * 44100)) / 44100)
    clips = [
        (f"piece{index + 1:02d}", condition, "stimulus", index)
        for index in range(pieces)
        for condition in conditions
    ]
    # practice clips, as render makes them: other stretches, kind "practice"
    clips += [(f"piece{k % pieces + 1:02d}", "human", "practice", k) for k in range(practices)]
    # attention checks as render makes them: one clip a language, the answer 2 (index 0), 4, ...
    clips += [
        (f"piece{j % pieces + 1:02d}", "generated", f"check-{language}", j)
        for j in range(checks)
        for language in ("en", "ja")
    ]
    clips += [("", "", "sound", k) for k in range(sounds)]
    rendered = {}  # clip id: (frames, audio)
    for piece, condition, kind, index in clips:
        language = kind.partition("-")[2]
        kind = kind.partition("-")[0]
        item = "" if kind == "stimulus" else derived_id(name, seed, kind, str(index))
        if kind == "stimulus":
            clip_id = stimulus_id(name, seed, piece, condition)
        elif kind in ("practice", "sound"):
            clip_id = item
        else:
            clip_id = derived_id(name, seed, kind, str(index), language)
        frames = _tiny_frames(n, index, condition, kind, language, design)
        if design != "rating" and kind in ("practice", "check"):  # side by side, as render's
            frames = _side_by_side_frames(frames, frames)
        path = stimuli / f"{clip_id}.mp4"
        sound = tone
        if kind == "sound":  # index + 2 short tones, each half of its share of the clip
            share = tone.size // (index + 2)
            sound = tone * ((np.arange(tone.size) % share) < share // 2)
        encode_mp4(path, list(frames), fps, np.stack([sound, sound], axis=1), preset="ultrafast")
        rendered[clip_id] = (frames, sound)
        rows.append(
            ManifestRow(
                clip_id,
                piece,
                condition,
                f"perf{index}",
                f"take{index}",
                0.0,
                clip_s,
                path.name,
                file_sha256(path),
                "-",
                kind=kind,
                item=item,
                answers=str(2 + 2 * index)
                if kind == "check"
                else str(index + 2)
                if kind == "sound"
                else "",
                language=language,
            )
        )
    if design != "rating":
        rows = _side_by_side_rows(rows, rendered, stimuli, name, seed, design, conditions)
    write_manifest(stimuli / "manifest.csv", rows, {"made_by": "tests.helpers.tiny_survey_study"})
    study = root / "study.toml"
    if "min_watch_fraction" not in survey:  # tests answer at once unless they ask otherwise
        survey = f"min_watch_fraction = 0.0\n{survey}"
    width, height = TINY_FRAME["rating" if design == "rating" else "side by side"]
    study.write_text(
        f'[study]\nname = "{name}"\nseed = {seed}\nclip_s = {clip_s}\n'
        f'conditions = {json.dumps(list(conditions))}\ndesign = "{design}"\n'
        f"width = {width}\nheight = {height}\n\n"
        f"[survey]\n{survey}\n",
        encoding="utf-8",
    )
    return study


#: A tiny study's frame (pixels): 64 x 48; side by side, two 360 x 240 halves, the shape of
#: render's 720 x 480 (the page's layout is measured on it) at half the size.
TINY_FRAME = {"rating": (64, 48), "side by side": (360, 240)}


def _tiny_frames(
    n: int, index: int, condition: str, kind: str, language: str, design: str
) -> np.ndarray:
    """n frames of a moving square (its colour the condition's), a white bar on a practice clip
    and a red (en) or green (ja) one on a check; side by side (72 x 48 drawn 5 times larger)."""
    side = design != "rating"
    frames = np.zeros((n, 48, 72 if side else 64, 3), np.uint8)
    for k in range(n):
        x = (k * 2 + index * 9) % 56
        frames[k, 20:28, x : x + 8] = (255, 200, 0) if condition == "human" else (0, 200, 255)
        if kind == "practice":
            frames[k, 4:8, 4:60] = (255, 255, 255)
        if kind == "check":
            frames[k, 36:44, 4:60] = (255, 0, 0) if language == "en" else (0, 255, 0)
    return frames.repeat(5, axis=1).repeat(5, axis=2) if side else frames


def _side_by_side_frames(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(frames, height, 2 x width + divider, 3): as render lays two clips out."""
    from m2p_eval.stimuli.clip import side_by_side

    return np.stack([side_by_side(a, b) for a, b in zip(left, right, strict=True)])


def _side_by_side_rows(rows, rendered, stimuli: Path, name, seed, design, conditions) -> list:
    """``rows`` with the stimuli replaced by side-by-side ones: each pair's two clips (their
    frames and the left one's sound, from ``rendered``) in one clip, as render makes them."""
    from dataclasses import replace
    from itertools import combinations

    from m2p_eval.provenance import file_sha256
    from m2p_eval.stimuli.encode import encode_mp4
    from m2p_eval.study import derived_id

    singles = {(r.piece, r.condition): r for r in rows if r.kind == "stimulus"}
    pieces = sorted({piece for piece, _ in singles})
    halves = []
    for k, piece in enumerate(pieces):
        if design == "preference":
            for a, b in combinations(conditions, 2):
                halves += [(piece, (piece, a), (piece, b)), (piece, (piece, b), (piece, a))]
        else:
            partner = pieces[(k + 1) % len(pieces)]
            for c in conditions:
                halves += [(piece, (piece, c), (partner, c)), (piece, (partner, c), (piece, c))]
    made = []
    for piece, left, right in halves:
        sources = (left[0], right[0]) if design == "appropriateness" else ("", "")
        sid = derived_id(name, seed, piece, design, left[1], sources[0], right[1], sources[1])
        file = stimuli / f"{sid}.mp4"
        (left_frames, sound), (right_frames, _) = (
            rendered[singles[side].stimulus_id] for side in (left, right)
        )
        frames = _side_by_side_frames(left_frames, right_frames)
        encode_mp4(file, list(frames), 30.0, np.stack([sound, sound], axis=1), preset="ultrafast")
        base = singles[(piece, left[1])]
        made.append(
            replace(
                base,
                stimulus_id=sid,
                file=file.name,
                sha256=file_sha256(file),
                condition=left[1],
                right_condition=right[1],
                left_source=sources[0],
                right_source=sources[1],
            )
        )
    return [r for r in rows if r.kind != "stimulus"] + made
