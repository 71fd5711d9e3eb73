"""``m2p-eval render study.toml``: every piece's clips and the manifest.

Per piece: one excerpt (see :mod:`m2p_eval.stimuli.excerpt`), one fixed-velocity audio track
shared by its clips, and per condition the skeleton: "human" from the recorded pose, "generated"
from the model run over the whole performance (so the LSTM is warmed up when the excerpt starts,
as online use would be), then cut to the same frames, drawn at the human take's position and size.
A clip whose inputs and settings hash as before is not rendered again (``force`` redoes it).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from m2p_eval import __version__
from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.generate import generate_normalized, to_pixels
from m2p_eval.music.beats import beats_from_midi, metric_features, read_beat_annotations
from m2p_eval.music.midi import read_midi
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.normalization import fit_normalization
from m2p_eval.pose.pose_file import read_pose_csv
from m2p_eval.provenance import file_sha256, made_by
from m2p_eval.stimuli.audio import default_soundfont, render_excerpt
from m2p_eval.stimuli.blinding import pad_clips
from m2p_eval.stimuli.clip import render_clip
from m2p_eval.stimuli.drawing import SkeletonStyle, default_background, load_background
from m2p_eval.stimuli.excerpt import choose_excerpt
from m2p_eval.stimuli.gallery import write_gallery
from m2p_eval.study import (
    ManifestRow,
    Study,
    StudyPiece,
    Workspace,
    read_manifest,
    stimulus_id,
    write_manifest,
)

SAMPLE_RATE = 44100
# Fresh worker processes: a forked copy of a process that already ran FluidSynth, PyTorch or
# OpenMP threads can hang.
_SPAWN = multiprocessing.get_context("spawn")


@dataclass
class ClipJob:
    """Everything one clip needs, ready to draw and encode in another process."""

    row: ManifestRow
    path: Path
    poses_px: np.ndarray
    audio: np.ndarray
    fps: float
    style: SkeletonStyle


def _hash_files(paths: list[Path | None]) -> list[str]:
    return [file_sha256(p) if p else "" for p in paths]


def _piece_jobs(
    study: Study,
    piece: StudyPiece,
    checkpoint: Checkpoint | None,
    out_dir: Path,
    background: np.ndarray,
    style: SkeletonStyle,
) -> list[ClipJob]:
    performance = read_midi(piece.midi)
    hop_s = 1 / study.fps
    midi_frames = int(float(performance.notes[:, 1].max()) / hop_s)
    recorded = read_pose_csv(piece.pose, study.fps) if piece.pose else None
    total_frames = recorded.n_frames if recorded is not None else midi_frames
    if recorded is not None and recorded.n_frames < midi_frames - study.fps:
        raise InputError(
            f"{piece.pose} has {recorded.n_frames} frames ({recorded.n_frames / study.fps:.1f} s) but "
            f"{piece.midi.name} plays for {midi_frames / study.fps:.1f} s; expected the pose to cover "
            "the performance.",
            piece.pose,
        )
    excerpt = choose_excerpt(
        performance.notes,
        piece.piece_id,
        study.seed,
        study.clip_frames,
        study.fps,
        min(total_frames, midi_frames),
        study.max_silence_s,
        source=str(study.path),
    )
    frames = slice(excerpt.start_frame, excerpt.start_frame + excerpt.n_frames)
    audio = render_excerpt(
        performance.notes,
        performance.pedal,
        excerpt.start_s,
        excerpt.duration_s,
        velocity=study.velocity,
        soundfont=study.soundfont,
        sample_rate=SAMPLE_RATE,
    )
    settings = study.render_settings()
    files = _hash_files(
        [
            piece.midi,
            piece.pose,
            piece.beats,
            study.model,
            study.background,
            study.soundfont or default_soundfont(),
        ]
    )
    jobs = []
    for condition in study.conditions:
        if condition == "human":
            poses = recorded.xy[frames]
        else:
            beats = (
                read_beat_annotations(piece.beats) if piece.beats else beats_from_midi(performance)
            )
            roll = piano_roll(performance.notes, study.fps, total_frames)
            metric = (
                metric_features(beats, total_frames, study.fps)
                if checkpoint.config.use_beats
                else None
            )
            normalized = generate_normalized(checkpoint.model, checkpoint.settings, roll, metric)
            norm = (
                fit_normalization(recorded.xy) if recorded is not None else checkpoint.normalization
            )
            poses = to_pixels(normalized, norm, truncate=False)[frames].astype(np.float64)
        sid = stimulus_id(study.name, study.seed, piece.piece_id, condition)
        inputs = hashlib.sha256(
            json.dumps(
                [__version__, settings, files, piece.piece_id, condition, excerpt.start_frame]
            ).encode()
        ).hexdigest()
        row = ManifestRow(
            sid,
            piece.piece_id,
            condition,
            piece.performer,
            piece.take,
            excerpt.start_s,
            excerpt.duration_s,
            f"{sid}.mp4",
            "",
            inputs,
        )
        jobs.append(ClipJob(row, out_dir / row.file, poses, audio, study.fps, style))
    return jobs


def _render(job: ClipJob) -> ManifestRow:
    background = _render.background  # set per worker by _init
    render_clip(job.path, background, job.poses_px, job.audio, job.fps, SAMPLE_RATE, job.style)
    return ManifestRow(**{**vars(job.row), "sha256": file_sha256(job.path)})


def _init(background: np.ndarray) -> None:
    _render.background = background


def render_study(
    study: Study,
    out_dir: str | Path | None = None,
    jobs: int = 1,
    force: bool = False,
    progress: bool = True,
) -> tuple[Path, int, int]:
    """Render what is missing or changed; returns (manifest path, clips rendered, clips kept)."""
    study.check_render_inputs()
    workspace = Workspace.of(study.path)
    out = workspace.stimuli_dir(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = None
    if "generated" in study.conditions:
        checkpoint = Checkpoint.load(study.model)
        if abs(checkpoint.config.fps - study.fps) > 1e-9:
            raise InputError(
                f"{study.model} runs at {checkpoint.config.fps:g} fps but the study at "
                f"{study.fps:g}; expected the same frame rate.",
                study.model,
            )
    if study.background:
        background = load_background(study.background, study.width, study.height)
    else:
        background = default_background(study.width, study.height)
    style = SkeletonStyle(hand_marks=study.hand_marks)
    previous = {}
    manifest_path = workspace.manifest(out)
    if manifest_path.exists() and not force:
        previous = {r.stimulus_id: r for r in read_manifest(manifest_path)}
    all_jobs = []
    for piece in tqdm(
        study.pieces, desc="preparing", unit="piece", disable=not progress, leave=False
    ):
        all_jobs += _piece_jobs(study, piece, checkpoint, out, background, style)
    rows, todo = [], []
    for job in all_jobs:
        old = previous.get(job.row.stimulus_id)
        if (
            old
            and old.inputs_sha256 == job.row.inputs_sha256
            and job.path.exists()
            and file_sha256(job.path) == old.sha256
        ):
            rows.append(old)
        else:
            todo.append(job)
    bar = tqdm(total=len(todo), desc="rendering", unit="clip", disable=not progress)
    if jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(
            max_workers=jobs, mp_context=_SPAWN, initializer=_init, initargs=(background,)
        ) as pool:
            for row in pool.map(_render, todo):
                rows.append(row)
                bar.update(1)
    else:
        _init(background)
        for job in todo:
            rows.append(_render(job))
            bar.update(1)
    bar.close()
    # one byte length for every clip, so that no size gives a condition away (blinding.py)
    length = pad_clips(out / row.file for row in rows)
    rows = [replace(row, sha256=file_sha256(out / row.file)) for row in rows]
    provenance = {
        "made_by": made_by("render"),
        "study": str(study.path),
        "seed": str(study.seed),
        "clips": str(len(rows)),
        "clip_bytes": f"{length} (every clip padded to this length)",
    }
    write_manifest(manifest_path, rows, provenance)
    write_gallery(rows, out, study.width, study.height)
    return manifest_path, len(todo), len(all_jobs) - len(todo)
