"""``m2p-eval generate``: a pose CSV from a MIDI performance, offline or online, with its provenance."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Iterator
from typing import TextIO

import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.offline import generate_normalized, to_pixels
from m2p_eval.model.online import OnlineGenerator, OnlinePose, collect, delay_frames, stream_notes
from m2p_eval.music.beats import Beats, beats_from_midi, metric_features, read_beat_annotations
from m2p_eval.music.midi import MidiPerformance, read_midi
from m2p_eval.music.piano_roll import frame_index, piano_roll
from m2p_eval.pose.joints import POSE_COLUMNS
from m2p_eval.pose.normalization import fit_normalization
from m2p_eval.pose.pose_file import read_pose_csv, write_pose_csv
from m2p_eval.provenance import file_sha256, header_text, made_by


@dataclasses.dataclass
class GenerationInput:
    """A performance prepared for a checkpoint: notes, frame count, piano roll, metric features."""

    notes: np.ndarray
    n_frames: int
    end_s: float
    piano_roll: np.ndarray
    metric: np.ndarray | None
    beats_source: str


def prepare_input(
    checkpoint: Checkpoint,
    performance: MidiPerformance,
    beats: Beats | None = None,
    duration_s: float | None = None,
) -> GenerationInput:
    """Piano roll and metric features at the checkpoint's frame rate.

    The performance lasts until its last note ends (the authors' convention), or ``duration_s``.
    """
    fps = checkpoint.config.fps
    notes = performance.notes
    if duration_s is not None:
        if not duration_s > 0:
            raise InputError(
                f"--duration-s must be a positive number of seconds, not {duration_s}."
            )
        notes = notes[notes[:, 0] < duration_s]
        if len(notes) == 0:
            raise InputError(
                f"{performance.path} has no note in its first {duration_s:g} s.", performance.path
            )
        end_s = float(duration_s)
    else:
        end_s = float(notes[:, 1].max())
    n_frames = frame_index(end_s, fps)
    roll = piano_roll(notes, fps, n_frames)
    metric = None
    source = "not used (the model has no beat branch)"
    if checkpoint.config.use_beats:
        if beats is None:
            beats = beats_from_midi(performance)
        metric = metric_features(beats, n_frames, fps)
        source = beats.source
    return GenerationInput(notes, n_frames, end_s, roll, metric, source)


def _provenance(
    args: argparse.Namespace, checkpoint: Checkpoint, data: GenerationInput
) -> dict[str, str]:
    return {
        "made_by": made_by(f"generate{' --online' if args.online else ''}"),
        "command": " ".join(sys.argv) if sys.argv else "",
        "checkpoint": f"{args.checkpoint} (sha256 {file_sha256(args.checkpoint)[:16]})",
        "midi": f"{args.midi} (sha256 {file_sha256(args.midi)[:16]})",
        "beats": data.beats_source,
        "scaled_like": args.like or "the checkpoint's training data (mean position and size)",
        "coordinates": "normalised (network output)"
        if args.normalized
        else "pixels of the training camera frame",
        "edge": checkpoint.settings.edge,
        "smoothing_frames": str(checkpoint.settings.smoothing_frames),
        "frames": str(data.n_frames),
        **checkpoint.describe(),
    }


def _format_row(frame: int, values: np.ndarray, integers: bool) -> str:
    cells = (str(int(v)) for v in values) if integers else (f"{float(v):.6f}" for v in values)
    return f"{frame}," + ",".join(cells)


def _with_edge(checkpoint: Checkpoint, edge: str | None) -> Checkpoint:
    if edge is None or edge == checkpoint.settings.edge:
        return checkpoint
    settings = dataclasses.replace(checkpoint.settings, edge=edge)
    return dataclasses.replace(checkpoint, settings=settings)


def _real_time_clock(speed: float):
    """A clock for stream_notes: sleeps until an event's time at ``speed`` x real time."""
    if speed <= 0:
        return None
    started = time.monotonic()

    def wait(time_s: float) -> None:
        delay = started + time_s / speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    return wait


def generate_command(args: argparse.Namespace) -> int:
    if args.port == "list":  # the MIDI inputs, for --port: nothing is generated
        from m2p_eval.model.midi_port import open_port

        open_port("list")
        return 0
    if args.output is None:
        raise InputError(
            "-o/--output: say where to write the pose CSV (a path, or - for standard output)."
        )
    checkpoint = _with_edge(Checkpoint.load(args.checkpoint), args.edge)
    if args.like:
        # draw in the position and size of a recorded take, as the stimuli do
        recorded = read_pose_csv(args.like, checkpoint.config.fps)
        checkpoint = dataclasses.replace(checkpoint, normalization=fit_normalization(recorded.xy))
    if args.port is not None:
        if not args.online:
            raise InputError("--port reads a live MIDI input, which needs --online.")
        from m2p_eval.model.midi_port import run_live

        return run_live(checkpoint, args.port, args.output, args.normalized)
    if args.midi is None:
        raise InputError(
            "give a MIDI file to generate from (or --online --port NAME for live input)."
        )
    performance = read_midi(args.midi)
    beats = read_beat_annotations(args.beats) if args.beats else None
    if beats is not None and not checkpoint.config.use_beats:
        print(
            f"note: {args.checkpoint} has no beat branch; {args.beats} is not used.",
            file=sys.stderr,
        )
    data = prepare_input(checkpoint, performance, beats, args.duration_s)
    provenance = _provenance(args, checkpoint, data)
    integers = checkpoint.settings.truncate_pixels and not args.normalized

    if args.online:
        generator = OnlineGenerator(checkpoint, data.metric)
        provenance["delay"] = f"{delay_frames(checkpoint)} frames"
        poses = stream_notes(generator, data.notes, data.end_s, _real_time_clock(args.speed))
        if args.output == "-":
            _stream_rows(poses, sys.stdout, provenance, args.normalized, integers)
            return 0
        normalized, pixels = collect(poses)
    else:
        normalized = generate_normalized(
            checkpoint.model, checkpoint.settings, data.piano_roll, data.metric
        )
        pixels = to_pixels(
            normalized, checkpoint.normalization, checkpoint.settings.truncate_pixels
        )
    values = normalized if args.normalized else pixels
    if args.output == "-":
        _stream_rows(
            (OnlinePose(i, normalized[i], pixels[i]) for i in range(len(normalized))),
            sys.stdout,
            provenance,
            args.normalized,
            integers,
        )
        return 0
    write_pose_csv(
        args.output, values, checkpoint.config.fps, provenance, decimals=None if integers else 3
    )
    print(
        f"wrote {args.output}: {len(values)} frames ({len(values) / checkpoint.config.fps:.1f} s) "
        f"at {checkpoint.config.fps:g} fps, {'normalised' if args.normalized else 'pixels'}",
        file=sys.stderr,
    )
    return 0


def _stream_rows(
    poses: Iterator[OnlinePose],
    out: TextIO,
    provenance: dict[str, str],
    normalized: bool,
    integers: bool,
) -> None:
    """Write CSV rows to a stream as the poses come, flushing each (for a live consumer)."""
    out.write(header_text(provenance))
    out.write("frame," + ",".join(POSE_COLUMNS) + "\n")
    out.flush()
    for pose in poses:
        values = pose.normalized if normalized else pose.pixels.reshape(-1)
        out.write(_format_row(pose.frame, values, integers) + "\n")
        out.flush()
