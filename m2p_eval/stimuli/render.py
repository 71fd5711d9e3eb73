"""``m2p-eval render study.toml``: every piece's clips and the manifest.

Per piece: one excerpt (see :mod:`m2p_eval.study.excerpt`), one fixed-velocity audio track
shared by its clips, and per condition the skeleton drawn from that condition's motion over the
excerpt's frames (:mod:`m2p_eval.study.motion`: the recorded pose, or the model run over the
whole performance, drawn at the recorded take's position and size). Then the practice clips and
attention checks, from other stretches; the side-by-side designs' pairs; the sound check.
A clip whose inputs and settings hash as before is not rendered again (``force`` redoes it).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from m2p_eval import __version__
from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.music.synthesis import default_soundfont, render_excerpt
from m2p_eval.provenance import file_sha256, made_by
from m2p_eval.stimuli.banner import Banner, font_path
from m2p_eval.stimuli.blinding import pad_clips
from m2p_eval.stimuli.clip import render_clip
from m2p_eval.stimuli.drawing import SkeletonStyle, default_background, load_background
from m2p_eval.stimuli.gallery import write_gallery
from m2p_eval.stimuli.loudness import PEAK_CEILING_DBTP, Level, at_level, level_for
from m2p_eval.stimuli.pairs import excerpt_tempo_bpm, plan_pairs, tempo_partners
from m2p_eval.study import (
    RECORDED,
    ManifestRow,
    Study,
    StudyPiece,
    Workspace,
    derived_id,
    read_manifest,
    write_manifest,
)
from m2p_eval.study.excerpt import Excerpt
from m2p_eval.study.motion import PieceMotion, load_checkpoints, piece_beats
from m2p_eval.study.seeding import item_rng, study_rng

SAMPLE_RATE = 44100
# Fresh worker processes: a forked copy of a process that already ran FluidSynth, PyTorch or
# OpenMP threads can hang.
_SPAWN = multiprocessing.get_context("spawn")


@dataclass
class ClipJob:
    """Everything one clip needs, ready to draw and encode in another process."""

    row: ManifestRow
    path: Path
    poses_px: np.ndarray | None  # None: no skeleton (the sound check)
    audio: np.ndarray
    fps: float
    style: SkeletonStyle
    banner: Banner | None = None
    right_poses: np.ndarray | None = None  # side-by-side designs: the right half's skeleton


@dataclass(frozen=True)
class Extra:
    """A clip that is not a stimulus: a practice clip, or one language's version of a check."""

    kind: str  # "practice" or "check"
    index: int
    item: str  # the practice's or check's id; a check's language versions share it
    condition: str
    answer: int = 0  # a check's right answer (1-5)
    language: str = ""
    text: str = ""  # a check's instruction, drawn over it
    #: Side-by-side designs: the right half's condition (appropriateness: the same condition,
    #: its motion played backwards: a motion that does not fit the music).
    right_condition: str = ""


def plan_extras(study: Study) -> dict[str, list[Extra]]:
    """The practice clips and attention checks to render, by piece: ``[survey] practice_trials``
    practice clips and ``generated_checks`` checks (one clip a language), each from a piece
    and condition drawn with the study's seed, asking for an answer drawn likewise."""
    settings = study.survey
    n_practice = 0 if settings.practice_clips else settings.practice_trials
    if not study.pieces or not (n_practice or settings.generated_checks):
        return {}
    rng = study_rng(study.name, study.seed, "extras")
    order = [study.pieces[i].piece_id for i in rng.permutation(len(study.pieces))]
    plan: dict[str, list[Extra]] = {}

    def right_of(condition: str) -> str:
        if study.design == "preference":
            return str(rng.choice([c for c in study.conditions if c != condition]))
        return condition if study.side_by_side else ""

    for k in range(n_practice):
        item = derived_id(study.name, study.seed, "practice", str(k))
        condition = str(rng.choice(study.conditions))
        extra = Extra("practice", k, item, condition, right_condition=right_of(condition))
        plan.setdefault(order[k % len(order)], []).append(extra)
    for j in range(settings.generated_checks):
        item = derived_id(study.name, study.seed, "check", str(j))
        condition = str(rng.choice(study.conditions))
        right = right_of(condition)
        answer = int(rng.integers(1, 6))
        piece = order[(n_practice + j) % len(order)]
        for language in settings.languages:
            texts = settings.texts[language]
            label = texts[f"rating_{answer}"].replace("\u200b", "")  # a page's break hints
            text = texts["check_instruction"].format(answer=label)
            plan.setdefault(piece, []).append(
                Extra("check", j, item, condition, answer, language, text, right)
            )
    return plan


#: The sound check: this many versions, each SOUND_S seconds, of 2 to 5 notes.
SOUND_VERSIONS = 3
SOUND_S = 4.0


def sound_jobs(study: Study, out_dir: Path, background: np.ndarray) -> list[ClipJob]:
    """The sound check's clips: the study's SoundFont at its velocity playing a few notes (how
    many is the answer), over the still background; every version lasts as long as the others."""
    if not study.survey.sound_check:
        return []
    rng = study_rng(study.name, study.seed, "sound")
    counts = rng.choice([2, 3, 4, 5], SOUND_VERSIONS, replace=False)
    frames = round(SOUND_S * study.fps)
    jobs = []
    for version, count in enumerate(int(c) for c in counts):
        onsets = np.linspace(0.4, SOUND_S - 0.9, count)
        pitches = rng.choice([60, 62, 64, 65, 67, 69, 71, 72], count)
        notes = np.column_stack([onsets, onsets + 0.45, pitches, np.full(count, 64)])
        audio, level = _leveled(
            study, _synthesised(study, notes, np.zeros((0, 3)), 0.0, frames / study.fps)
        )
        sid = derived_id(study.name, study.seed, "sound", str(version))
        inputs = hashlib.sha256(
            json.dumps([__version__, study.render_settings(), notes.tolist()]).encode()
        ).hexdigest()
        row = ManifestRow(
            sid, "", "", "", "", 0.0, frames / study.fps, f"{sid}.mp4", "", inputs,
            kind="sound", item=sid, answers=str(count), **_level_fields(level),
        )  # fmt: skip
        jobs.append(ClipJob(row, out_dir / row.file, None, audio, study.fps, SkeletonStyle()))
    return jobs


def _inputs_hash(
    study: Study,
    piece: StudyPiece,
    condition: str,
    made_of: str | dict,
    start_frame: int,
    hashes: dict[Path | None, str],
) -> str:
    """What a clip is made from, hashed, so that an unchanged clip is not rendered again: the
    version, the render settings, the files of the condition's clip (its own checkpoint), the
    piece, ``made_of`` (the condition, or an extra's fields) and the excerpt's first frame.
    ``hashes`` keeps each file's hash, so that each file is read once."""
    model = study.checkpoint(condition) if condition != RECORDED else study.model
    paths = [piece.midi, piece.pose, piece.beats, model, study.background]
    paths.append(study.soundfont or default_soundfont())
    for path in paths:
        if path not in hashes:
            hashes[path] = file_sha256(path) if path else ""
    files = [hashes[p] for p in paths]
    made = [__version__, study.render_settings(), files, piece.piece_id, made_of, start_frame]
    return hashlib.sha256(json.dumps(made).encode()).hexdigest()


def _synthesised(
    study: Study, notes: np.ndarray, pedal: np.ndarray, start_s: float, duration_s: float
) -> np.ndarray:
    """``duration_s`` seconds of the notes from ``start_s``, at the study's velocity with its
    SoundFont, (samples, 2) at SAMPLE_RATE."""
    return render_excerpt(
        notes,
        pedal,
        start_s,
        duration_s,
        velocity=study.velocity,
        soundfont=study.soundfont,
        sample_rate=SAMPLE_RATE,
    )


def _audio(source: PieceMotion, stretch: Excerpt) -> tuple[np.ndarray, Level]:
    """A stretch of the piece's performance, synthesised (:func:`_synthesised`) and brought to
    the study's loudness (:func:`_leveled`)."""
    notes, pedal = source.performance.notes, source.performance.pedal
    audio = _synthesised(source.study, notes, pedal, stretch.start_s, stretch.duration_s)
    return _leveled(source.study, audio)


def _leveled(study: Study, audio: np.ndarray) -> tuple[np.ndarray, Level]:
    """``audio`` at the study's ``loudness_lufs`` (:mod:`m2p_eval.stimuli.loudness`)."""
    level = level_for(audio, SAMPLE_RATE, study.loudness_lufs)
    return at_level(audio, level), level


def _level_fields(level: Level) -> dict[str, str]:
    """A manifest row's loudness columns: as measured (LUFS) and the gain (dB)."""
    measured = f"{level.measured_lufs:.2f}" if np.isfinite(level.measured_lufs) else ""
    return {"loudness_lufs": measured, "gain_db": f"{level.gain_db:.2f}"}


def _stimulus_jobs(
    source: PieceMotion,
    excerpt: Excerpt,
    out_dir: Path,
    style: SkeletonStyle,
    hashes: dict[Path | None, str],
) -> list[ClipJob]:
    """The piece's stimulus clips, a condition each, over one audio track."""
    study, piece = source.study, source.piece
    audio, level = _audio(source, excerpt)  # one track, one gain, for every condition
    jobs = []
    for condition in study.conditions:
        poses = source.clip_motion(condition, excerpt)
        inputs = _inputs_hash(study, piece, condition, condition, excerpt.start_frame, hashes)
        row = replace(source.stimulus_row(condition, excerpt, inputs), **_level_fields(level))
        jobs.append(ClipJob(row, out_dir / row.file, poses, audio, study.fps, style))
    return jobs


def _extra_jobs(
    source: PieceMotion,
    excerpt: Excerpt,
    extras: list[Extra],
    out_dir: Path,
    style: SkeletonStyle,
    hashes: dict[Path | None, str],
) -> tuple[list[ClipJob], list[Extra]]:
    """The clips of the ``extras`` the piece has room for, each cut from a stretch apart from
    the piece's stimulus ``excerpt``; returns them and the extras that need another piece."""
    cuts: dict[tuple[str, int], tuple[Excerpt, np.ndarray, Level] | None] = {}
    jobs, unplaced = [], []
    for extra in extras:
        key = (extra.kind, extra.index)
        if key not in cuts:  # a check's language versions show one excerpt
            try:
                other = source.excerpt(
                    avoid=(excerpt.start_frame, excerpt.n_frames),
                    purpose=f"{extra.kind}{extra.index}",
                )
            except InputError:  # no stretch apart from the stimulus: another piece, then
                cuts[key] = None
            else:
                cuts[key] = (other, *_audio(source, other))
        if cuts[key] is None:
            unplaced.append(extra)
        else:
            jobs.append(_extra_job(source, extra, *cuts[key], out_dir, style, hashes))
    return jobs, unplaced


def _extra_job(
    source: PieceMotion,
    extra: Extra,
    stretch: Excerpt,
    sound: np.ndarray,
    level: Level,
    out_dir: Path,
    style: SkeletonStyle,
    hashes: dict[Path | None, str],
) -> ClipJob:
    """One practice clip, or one language's version of a check, over ``stretch``."""
    study, piece = source.study, source.piece
    banner = None
    if extra.kind == "check":
        rng = item_rng(extra.item)  # the moment: one for all languages
        shown = min(round(3 * study.fps), stretch.n_frames // 2)
        first = int(rng.integers(round(0.2 * stretch.n_frames), stretch.n_frames - shown + 1))
        banner = Banner(extra.text, extra.language, first, shown)
    sid = (
        extra.item
        if extra.kind == "practice"
        else derived_id(study.name, study.seed, "check", str(extra.index), extra.language)
    )
    inputs = _inputs_hash(
        study, piece, extra.condition, _hashed(extra), stretch.start_frame, hashes
    )
    row = ManifestRow(
        sid, piece.piece_id, extra.condition, piece.performer, piece.take, stretch.start_s,
        stretch.duration_s, f"{sid}.mp4", "", inputs, kind=extra.kind, item=extra.item,
        answers=str(extra.answer) if extra.answer else "", language=extra.language,
        right_condition=extra.right_condition, **_level_fields(level),
    )  # fmt: skip
    poses = source.clip_motion(extra.condition, stretch)
    right = None
    if study.design == "preference":
        right = source.clip_motion(extra.right_condition, stretch)
    elif study.design == "appropriateness":
        right = poses[::-1].copy()
    return ClipJob(row, out_dir / row.file, poses, sound, study.fps, style, banner, right)


def _hashed(extra: Extra) -> dict:
    """An extra's fields as render hashes them: ``right_condition`` only where set (so that a
    rating study's practice and check clips hash as they did before side-by-side designs)."""
    return {k: v for k, v in vars(extra).items() if k != "right_condition" or v}


def side_by_side_jobs(study: Study, jobs: list[ClipJob], out_dir: Path) -> list[ClipJob]:
    """``jobs`` with the one-motion stimuli replaced by the design's side-by-side ones
    (:mod:`m2p_eval.stimuli.pairs`); practice clips and checks already show two halves."""
    singles = {(j.row.piece, j.row.condition): j for j in jobs if j.row.kind == "stimulus"}
    partners = {}
    if study.design == "appropriateness":
        tempos = {}
        for piece in study.pieces:
            beats = piece_beats(piece)
            row = singles[(piece.piece_id, study.conditions[0])].row
            tempos[piece.piece_id] = excerpt_tempo_bpm(beats, row.start_s, row.duration_s)
        partners = tempo_partners(tempos)
    rows = {key: job.row for key, job in singles.items()}
    paired = [
        ClipJob(
            row,
            out_dir / row.file,
            singles[left].poses_px,
            singles[(row.piece, study.conditions[0])].audio,
            study.fps,
            singles[left].style,
            right_poses=singles[right].poses_px,
        )
        for row, left, right in plan_pairs(study, rows, partners)
    ]
    return [j for j in jobs if j.row.kind != "stimulus"] + paired


def _render(job: ClipJob) -> ManifestRow:
    background = _render.background  # set per worker by _init
    render_clip(
        job.path,
        background,
        job.poses_px,
        job.audio,
        job.fps,
        SAMPLE_RATE,
        job.style,
        job.banner,
        job.right_poses,
    )
    return ManifestRow(**{**vars(job.row), "sha256": file_sha256(job.path)})


def _init(background: np.ndarray) -> None:
    _render.background = background


def _background(study: Study) -> np.ndarray:
    """The still picture the skeletons are drawn over: the study's image, else the default."""
    if study.background:
        return load_background(study.background, study.width, study.height)
    return default_background(study.width, study.height)


def _clip_jobs(
    study: Study,
    checkpoints: dict[str, Checkpoint],
    extras: dict[str, list[Extra]],
    out_dir: Path,
    progress: bool,
) -> list[ClipJob]:
    """Every piece's stimulus clips, then its practice and check clips (on another piece where
    one is too short for a second stretch); every clip one motion."""
    style = SkeletonStyle(hand_marks=study.hand_marks)
    hashes: dict[Path | None, str] = {}
    pieces: dict[str, tuple[PieceMotion, Excerpt]] = {}
    jobs, unplaced = [], []
    bar = tqdm(study.pieces, desc="preparing", unit="piece", disable=not progress, leave=False)
    for piece in bar:
        source = PieceMotion.read(study, piece, checkpoints)
        excerpt = source.excerpt()
        pieces[piece.piece_id] = (source, excerpt)
        jobs += _stimulus_jobs(source, excerpt, out_dir, style, hashes)
        made, rest = _extra_jobs(
            source, excerpt, extras.get(piece.piece_id, []), out_dir, style, hashes
        )
        jobs += made
        unplaced += [(piece.piece_id, extra) for extra in rest]
    for tried, extra in unplaced:  # a piece too short for a second stretch: the next that is not
        for piece in study.pieces[1:] + study.pieces[:1]:
            if piece.piece_id == tried:
                continue
            made, rest = _extra_jobs(*pieces[piece.piece_id], [extra], out_dir, style, hashes)
            if not rest:
                jobs += made
                break
        else:
            raise InputError(
                f"{study.path}: no piece has a {study.clip_s:g} s stretch apart from its stimulus "
                f"for a {extra.kind} clip; expected longer performances, a shorter clip_s, or "
                "[survey] practice_trials and generated_checks set to 0.",
                study.path,
            )
    return jobs


def quieter_than_asked(study: Study, rows: list[ManifestRow]) -> list[str]:
    """A sentence for each piece (or sound check) whose clips play more than 0.5 LU under the
    study's loudness: their gain was held back to keep the true peak at the ceiling."""
    said = {}
    for row in rows:
        if not row.loudness_lufs:
            continue
        level = float(row.loudness_lufs) + float(row.gain_db)
        if level < study.loudness_lufs - 0.5:
            what = f"piece {row.piece}'s {row.kind} clip" if row.piece else "the sound check"
            said.setdefault(
                (row.piece, row.kind),
                f"{what} plays at {level:.1f} LUFS, under the study's {study.loudness_lufs:g}: "
                f"louder, its true peak would pass {PEAK_CEILING_DBTP:g} dBTP.",
            )
    return list(said.values())


def _unchanged(job: ClipJob, previous: dict[str, ManifestRow]) -> ManifestRow | None:
    """The previous manifest's row of a clip made from the same inputs, still on disk as it was
    written; None when the clip must be rendered."""
    old = previous.get(job.row.stimulus_id)
    if (
        old
        and old.inputs_sha256 == job.row.inputs_sha256
        and job.path.exists()
        and file_sha256(job.path) == old.sha256
    ):
        return old
    return None


def _render_all(
    todo: list[ClipJob], background: np.ndarray, jobs: int, progress: bool
) -> list[ManifestRow]:
    """Draw and encode ``todo`` (in ``jobs`` worker processes); their rows, in order."""
    rows = []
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
    return rows


def _write_outputs(study: Study, out: Path, manifest_path: Path, rows: list[ManifestRow]) -> None:
    """Pad every clip to one length, then write the manifest and the gallery."""
    # one size table and one byte length for every clip: no size gives a condition away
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
    checkpoints = load_checkpoints(study)
    background = _background(study)
    previous = {}
    manifest_path = workspace.manifest(out)
    if manifest_path.exists() and not force:
        previous = {r.stimulus_id: r for r in read_manifest(manifest_path)}
    extras = plan_extras(study)
    for language in {e.language for items in extras.values() for e in items if e.language}:
        font_path(language)  # a missing font is said before anything is rendered
    all_jobs = _clip_jobs(study, checkpoints, extras, out, progress)
    if study.side_by_side:
        all_jobs = side_by_side_jobs(study, all_jobs, out)
    all_jobs += sound_jobs(study, out, background)
    for said in quieter_than_asked(study, [job.row for job in all_jobs]):
        print(f"note: {said}", file=sys.stderr)
    kept = [(job, _unchanged(job, previous)) for job in all_jobs]
    todo = [job for job, old in kept if old is None]
    rows = [old for _, old in kept if old is not None]
    rows += _render_all(todo, background, jobs, progress)
    _write_outputs(study, out, manifest_path, rows)
    return manifest_path, len(todo), len(all_jobs) - len(todo)
