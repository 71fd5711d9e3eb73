"""A take from a video of a pianist and the MIDI of the same performance (``m2p-eval
import-video``): the poses MediaPipe finds (:mod:`m2p_eval.pose.video`), on the MIDI's clock.

The offset between the two is found from the sound: the video's own audio against the MIDI
synthesised with the SoundFont (:mod:`m2p_eval.music.onsets`: ``video time = MIDI time +
offset_s``), or given by hand (``offset_s``). The pose file's frame k is then the video at MIDI
time k / fps + offset, linearly interpolated between the video's frames; frames the video does
not cover (before it starts) hold its first pose and count as interpolated. The take is written
into the data set: its pose file, a copy of its MIDI, and a row of ``takes.csv`` with the offset
and its confidence (empty when set by hand).
"""

from __future__ import annotations

import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from m2p_eval.data.takes import TAKES_CSV_COLUMNS, append_take, listed_takes
from m2p_eval.errors import InputError
from m2p_eval.music.midi import read_midi
from m2p_eval.music.onsets import RATE, Offset, find_offset, onset_strength
from m2p_eval.music.synthesis import render_excerpt
from m2p_eval.pose.pose_file import PoseSequence, write_pose_csv
from m2p_eval.pose.video import VideoInfo, estimate_poses, read_audio, video_info
from m2p_eval.provenance import file_sha256, made_by

#: A take id: it names the take's pose and MIDI files.
TAKE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


@dataclass(frozen=True)
class ImportedTake:
    """What :func:`import_video` wrote, and the offset it used."""

    take_id: str
    pose: Path
    midi: Path
    takes: Path
    offset: Offset
    by_hand: bool
    n_frames: int
    n_interpolated: int


def line_up(video: Path, midi: Path, info: VideoInfo, soundfont: Path | None) -> Offset:
    """The offset of ``midi`` in ``video``'s sound; InputError where it is not clear."""
    if not info.has_audio:
        raise InputError(
            f"{video} has no sound to line {midi.name} up with; set the offset by hand with "
            "--offset SECONDS (video time = MIDI time + offset).",
            video,
        )
    performance = read_midi(midi)
    if len(performance.notes) == 0:
        raise InputError(f"{midi} holds no notes to line up with the video.", midi)
    length = float(performance.notes[:, 1].max()) + 1.0
    reference = render_excerpt(
        performance.notes, performance.pedal, 0.0, length, soundfont=soundfont, sample_rate=RATE
    )
    recording = read_audio(video, RATE)
    offset = find_offset(
        onset_strength(reference), onset_strength(recording), max(length, info.duration_s)
    )
    if not offset.clear:
        raise InputError(
            f"{video}: its sound gives no clear offset against {midi.name} (correlation "
            f"{offset.peak:.2f}, confidence {offset.confidence:.2f}); set it by hand with "
            "--offset SECONDS (video time = MIDI time + offset).",
            video,
        )
    return offset


def on_midi_clock(poses: PoseSequence, offset_s: float, n_frames: int) -> PoseSequence:
    """``poses`` (the video's frames) at MIDI time k / fps for k < ``n_frames``: the video at
    k / fps + offset, linearly interpolated; before the video starts, its first pose."""
    at = np.arange(n_frames) / poses.fps + offset_s  # video seconds
    index = np.clip(at * poses.fps, 0, poses.n_frames - 1)
    low = np.floor(index).astype(int)
    high = np.minimum(low + 1, poses.n_frames - 1)
    weight = (index - low)[:, None, None]
    xy = (1 - weight) * poses.xy[low] + weight * poses.xy[high]
    confidence = None
    if poses.confidence is not None:
        confidence = np.minimum(poses.confidence[low], poses.confidence[high])
    outside = int(np.count_nonzero(at < 0)) * xy.shape[1]
    return PoseSequence(
        xy, poses.fps, confidence, poses.n_interpolated + outside, poses.source, poses.provenance
    )


def import_video(
    video: str | Path,
    midi: str | Path,
    out: str | Path,
    *,
    offset_s: float | None = None,
    take_id: str | None = None,
    performer: str = "me",
    piece: str | None = None,
    soundfont: str | Path | None = None,
    progress: bool = True,
) -> ImportedTake:
    """Make a take of ``out`` (a data set folder) from ``video`` and ``midi``."""
    video, midi, out = Path(video), Path(midi), Path(out)
    if not midi.is_file():
        raise InputError(f"--midi {midi} does not exist; expected the performance's MIDI file.")
    if take_id is not None and not TAKE_ID.fullmatch(take_id):
        raise InputError(
            f"--take-id {take_id!r}: expected letters, digits, '_', '-' or '.' (it names files)."
        )
    info = video_info(video)
    take_id = take_id or re.sub(r"[^A-Za-z0-9_.-]+", "_", video.stem).strip("._") or "take"
    if take_id in listed_takes(out):
        raise InputError(
            f"{out / 'takes.csv'} already lists the take {take_id}; choose another with --take-id."
        )
    if offset_s is None:
        offset, by_hand = line_up(video, midi, info, Path(soundfont) if soundfont else None), False
    else:
        offset, by_hand = Offset(float(offset_s), float("nan"), float("nan")), True
    n_frames = int(np.floor((info.duration_s - offset.seconds) * info.fps))
    if n_frames < 1:
        raise InputError(
            f"{video}: with an offset of {offset.seconds:.3f} s the video ends before the MIDI "
            "starts; expected an offset shorter than the video."
        )
    poses = on_midi_clock(estimate_poses(video, info, progress), offset.seconds, n_frames)
    return _write_take(video, midi, out, take_id, performer, piece or take_id, poses, offset,
                       by_hand, info)  # fmt: skip


def _write_take(
    video: Path,
    midi: Path,
    out: Path,
    take_id: str,
    performer: str,
    piece: str,
    poses: PoseSequence,
    offset: Offset,
    by_hand: bool,
    info: VideoInfo,
) -> ImportedTake:
    """The pose file, the MIDI's copy and the takes.csv row."""
    (out / "poses").mkdir(parents=True, exist_ok=True)
    (out / "midi").mkdir(parents=True, exist_ok=True)
    pose_path, midi_copy = out / "poses" / f"{take_id}.csv", out / "midi" / f"{take_id}.mid"
    provenance = {
        "made_by": made_by("import-video"),
        "video": f"{video.name} (sha256 {file_sha256(video)}, {info.width}x{info.height} px, "
        f"{info.fps:g} fps)",
        "midi": f"{midi.name} (sha256 {file_sha256(midi)})",
        "offset_s": f"{offset.seconds:.4f} ({'set by hand' if by_hand else 'from the sound'})",
        "poses": "MediaPipe Pose 0.10.14 (full), frames on the MIDI's clock",
    }
    row = {
        "take_id": take_id,
        "performer": performer,
        "piece": piece,
        "midi": midi_copy.relative_to(out).as_posix(),
        "pose": pose_path.relative_to(out).as_posix(),
        "beats": "",
        "fps": f"{info.fps:g}",
        "source": f"video {video.name} (m2p-eval import-video)",
        "width": str(info.width),
        "height": str(info.height),
        "offset_s": f"{offset.seconds:.4f}",
        "offset_confidence": "" if by_hand else f"{offset.confidence:.3f}",
    }
    write_pose_csv(pose_path, poses, poses.fps, provenance)
    if midi.resolve() != midi_copy.resolve():
        shutil.copyfile(midi, midi_copy)
    header = f"# made_by: {made_by('import-video')}\n"
    takes = append_take(out, {k: row[k] for k in (*TAKES_CSV_COLUMNS, *row)}, header)
    return ImportedTake(take_id, pose_path, midi_copy, takes, offset, by_hand, poses.n_frames,
                        poses.n_interpolated)  # fmt: skip
