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
from m2p_eval.model.offline import generate_normalized, to_pixels
from m2p_eval.music.beats import Beats, beats_from_midi, metric_features, read_beat_annotations
from m2p_eval.music.midi import read_midi
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.normalization import fit_normalization
from m2p_eval.pose.pose_file import read_pose_csv
from m2p_eval.provenance import file_sha256, made_by
from m2p_eval.stimuli.audio import default_soundfont, render_excerpt
from m2p_eval.stimuli.banner import Banner, font_path
from m2p_eval.stimuli.blinding import pad_clips
from m2p_eval.stimuli.clip import render_clip
from m2p_eval.stimuli.drawing import SkeletonStyle, default_background, load_background
from m2p_eval.stimuli.excerpt import Excerpt, choose_excerpt
from m2p_eval.stimuli.gallery import write_gallery
from m2p_eval.stimuli.pairs import excerpt_tempo_bpm, plan_pairs, tempo_partners
from m2p_eval.study import (
    RECORDED,
    ManifestRow,
    Study,
    StudyPiece,
    Workspace,
    derived_id,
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
    digest = hashlib.sha256(f"{study.name}\x00{study.seed}\x00extras".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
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
    digest = hashlib.sha256(f"{study.name}\x00{study.seed}\x00sound".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    counts = rng.choice([2, 3, 4, 5], SOUND_VERSIONS, replace=False)
    frames = round(SOUND_S * study.fps)
    jobs = []
    for version, count in enumerate(int(c) for c in counts):
        onsets = np.linspace(0.4, SOUND_S - 0.9, count)
        pitches = rng.choice([60, 62, 64, 65, 67, 69, 71, 72], count)
        notes = np.column_stack([onsets, onsets + 0.45, pitches, np.full(count, 64)])
        audio = render_excerpt(
            notes,
            np.zeros((0, 3)),
            0.0,
            frames / study.fps,
            velocity=study.velocity,
            soundfont=study.soundfont,
            sample_rate=SAMPLE_RATE,
        )
        sid = derived_id(study.name, study.seed, "sound", str(version))
        inputs = hashlib.sha256(
            json.dumps([__version__, study.render_settings(), notes.tolist()]).encode()
        ).hexdigest()
        row = ManifestRow(
            sid, "", "", "", "", 0.0, frames / study.fps, f"{sid}.mp4", "", inputs,
            kind="sound", item=sid, answers=str(count),
        )  # fmt: skip
        jobs.append(ClipJob(row, out_dir / row.file, None, audio, study.fps, SkeletonStyle()))
    return jobs


def piece_beats(piece: StudyPiece, performance=None) -> Beats:
    """A piece's beats: its beat file's, else its MIDI's metre (``performance``: the MIDI, if
    already read)."""
    if piece.beats:
        return read_beat_annotations(piece.beats)
    return beats_from_midi(performance if performance is not None else read_midi(piece.midi))


def _hash_files(paths: list[Path | None]) -> list[str]:
    return [file_sha256(p) if p else "" for p in paths]


def _piece_jobs(
    study: Study,
    piece: StudyPiece,
    checkpoints: dict[str, Checkpoint],
    out_dir: Path,
    background: np.ndarray,
    style: SkeletonStyle,
    extras: list[Extra] = (),
    with_stimuli: bool = True,
    with_audio: bool = True,
) -> tuple[list[ClipJob], list[Extra]]:
    """The piece's stimulus clips (unless ``with_stimuli`` is false) and the ``extras`` it has
    room for: returns those jobs and the extras that need another piece (without their audio,
    when ``with_audio`` is false: the poses are all that is wanted)."""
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

    def cut(**options) -> Excerpt:
        """An excerpt of the clip's length that the recording and the MIDI both cover."""
        return choose_excerpt(
            performance.notes,
            piece.piece_id,
            study.seed,
            study.clip_frames,
            study.fps,
            min(total_frames, midi_frames),
            study.max_silence_s,
            source=str(study.path),
            **options,
        )

    excerpt = cut()
    settings = study.render_settings()
    hashed: dict[Path | None, str] = {}

    def files(condition: str) -> list[str]:
        """The hashes of the files a condition's clip is made from (its own checkpoint)."""
        model = study.checkpoint(condition) if condition != RECORDED else study.model
        paths = [piece.midi, piece.pose, piece.beats, model, study.background]
        paths.append(study.soundfont or default_soundfont())
        for path in paths:
            if path not in hashed:
                hashed[path] = _hash_files([path])[0]
        return [hashed[p] for p in paths]

    motion: dict[str, np.ndarray] = {}  # each condition's whole-take motion, pixels

    def whole_take(condition: str) -> np.ndarray:
        if condition not in motion:
            if condition == RECORDED:
                motion[condition] = recorded.xy
            else:
                checkpoint = checkpoints[condition]
                beats = piece_beats(piece, performance)
                roll = piano_roll(performance.notes, study.fps, total_frames)
                metric = (
                    metric_features(beats, total_frames, study.fps)
                    if checkpoint.config.use_beats
                    else None
                )
                normalized = generate_normalized(
                    checkpoint.model, checkpoint.settings, roll, metric
                )
                norm = (
                    fit_normalization(recorded.xy)
                    if recorded is not None
                    else checkpoint.normalization
                )
                motion[condition] = to_pixels(normalized, norm, truncate=False).astype(np.float64)
        return motion[condition]

    def audio_of(stretch: Excerpt) -> np.ndarray:
        return render_excerpt(
            performance.notes,
            performance.pedal,
            stretch.start_s,
            stretch.duration_s,
            velocity=study.velocity,
            soundfont=study.soundfont,
            sample_rate=SAMPLE_RATE,
        )

    audio = audio_of(excerpt) if with_audio else np.zeros((0, 2), np.float32)
    frames = slice(excerpt.start_frame, excerpt.start_frame + excerpt.n_frames)
    jobs, unplaced = [], []
    for condition in study.conditions if with_stimuli else ():
        poses = whole_take(condition)[frames]
        sid = stimulus_id(study.name, study.seed, piece.piece_id, condition)
        inputs = hashlib.sha256(
            json.dumps(
                [
                    __version__,
                    settings,
                    files(condition),
                    piece.piece_id,
                    condition,
                    excerpt.start_frame,
                ]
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
    cuts: dict[tuple[str, int], tuple[Excerpt, np.ndarray] | None] = {}
    for extra in extras:
        key = (extra.kind, extra.index)
        if key not in cuts:  # a check's language versions show one excerpt
            try:
                other = cut(
                    avoid=(excerpt.start_frame, excerpt.n_frames),
                    purpose=f"{extra.kind}{extra.index}",
                )
            except InputError:  # no stretch apart from the stimulus: another piece, then
                cuts[key] = None
            else:
                cuts[key] = (other, audio_of(other))
        if cuts[key] is None:
            unplaced.append(extra)
            continue
        other, sound = cuts[key]
        span = slice(other.start_frame, other.start_frame + other.n_frames)
        banner = None
        if extra.kind == "check":
            rng = np.random.default_rng(int(extra.item, 16))  # the moment: one for all languages
            shown = min(round(3 * study.fps), other.n_frames // 2)
            first = int(rng.integers(round(0.2 * other.n_frames), other.n_frames - shown + 1))
            banner = Banner(extra.text, extra.language, first, shown)
        sid = (
            extra.item
            if extra.kind == "practice"
            else derived_id(study.name, study.seed, "check", str(extra.index), extra.language)
        )
        inputs = hashlib.sha256(
            json.dumps(
                [
                    __version__,
                    settings,
                    files(extra.condition),
                    piece.piece_id,
                    _hashed(extra),
                    other.start_frame,
                ]
            ).encode()
        ).hexdigest()
        row = ManifestRow(
            sid,
            piece.piece_id,
            extra.condition,
            piece.performer,
            piece.take,
            other.start_s,
            other.duration_s,
            f"{sid}.mp4",
            "",
            inputs,
            kind=extra.kind,
            item=extra.item,
            answers=str(extra.answer) if extra.answer else "",
            language=extra.language,
            right_condition=extra.right_condition,
        )
        poses = whole_take(extra.condition)[span]
        right = None
        if study.design == "preference":
            right = whole_take(extra.right_condition)[span]
        elif study.design == "appropriateness":
            right = poses[::-1].copy()
        job = ClipJob(row, out_dir / row.file, poses, sound, study.fps, style, banner, right)
        jobs.append(job)
    return jobs, unplaced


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


def _checkpoints(study: Study) -> dict[str, Checkpoint]:
    """Each generated system's checkpoint, checked for the study's frame rate."""
    checkpoints = {}
    for system in study.systems:
        path = study.checkpoint(system)
        checkpoints[system] = checkpoint = Checkpoint.load(path)
        if abs(checkpoint.config.fps - study.fps) > 1e-9:
            raise InputError(
                f"{path} ({system}) runs at {checkpoint.config.fps:g} fps but the study at "
                f"{study.fps:g}; expected the same frame rate.",
                path,
            )
    return checkpoints


def stimulus_motions(study: Study) -> list[tuple[ManifestRow, np.ndarray]]:
    """Each stimulus clip of a rating design, as ``render`` makes it: its manifest row (without
    the file's hash) and the poses its skeleton is drawn from, (frames, 8, 2) pixels. Nothing is
    drawn, synthesised or written."""
    if study.side_by_side:
        raise InputError(
            f"{study.path}: a {study.design} study shows two motions a clip; the measures are "
            "computed for rating studies."
        )
    checkpoints = _checkpoints(study)
    background = np.zeros((study.height, study.width, 3), np.uint8)  # not drawn on
    style = SkeletonStyle(hand_marks=study.hand_marks)
    motions = []
    for piece in study.pieces:
        made, _ = _piece_jobs(
            study, piece, checkpoints, Path("."), background, style, [], True, False
        )
        motions += [(job.row, job.poses_px) for job in made]
    return motions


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
    checkpoints = _checkpoints(study)
    if study.background:
        background = load_background(study.background, study.width, study.height)
    else:
        background = default_background(study.width, study.height)
    style = SkeletonStyle(hand_marks=study.hand_marks)
    previous = {}
    manifest_path = workspace.manifest(out)
    if manifest_path.exists() and not force:
        previous = {r.stimulus_id: r for r in read_manifest(manifest_path)}
    extras = plan_extras(study)
    for language in {e.language for items in extras.values() for e in items if e.language}:
        font_path(language)  # a missing font is said before anything is rendered
    all_jobs, unplaced = [], []
    for piece in tqdm(
        study.pieces, desc="preparing", unit="piece", disable=not progress, leave=False
    ):
        made, rest = _piece_jobs(
            study, piece, checkpoints, out, background, style, extras.get(piece.piece_id, [])
        )
        all_jobs += made
        unplaced += [(piece.piece_id, extra) for extra in rest]
    for tried, extra in unplaced:  # a piece too short for a second stretch: the next that is not
        for piece in study.pieces[1:] + study.pieces[:1]:
            if piece.piece_id == tried:
                continue
            made, rest = _piece_jobs(
                study, piece, checkpoints, out, background, style, [extra], with_stimuli=False
            )
            if not rest:
                all_jobs += made
                break
        else:
            raise InputError(
                f"{study.path}: no piece has a {study.clip_s:g} s stretch apart from its stimulus "
                f"for a {extra.kind} clip; expected longer performances, a shorter clip_s, or "
                "[survey] practice_trials and generated_checks set to 0.",
                study.path,
            )
    if study.side_by_side:
        all_jobs = side_by_side_jobs(study, all_jobs, out)
    all_jobs += sound_jobs(study, out, background)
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
