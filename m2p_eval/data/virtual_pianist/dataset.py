"""The data set's files: per take a MIDI file, an ASAP beat file and a pose CSV, then
``dataset.json``, ``README.md`` and, last, ``takes.csv``."""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import asdict, fields
from pathlib import Path

import mido
import numpy as np
from tqdm import tqdm

from m2p_eval import __version__
from m2p_eval.data.takes import TAKES_CSV_COLUMNS
from m2p_eval.data.virtual_pianist.config import (
    DEFAULT_CONFIG,
    GENERATOR,
    STREAM_TAKES,
    SynthConfig,
)
from m2p_eval.data.virtual_pianist.motion import take_motion
from m2p_eval.data.virtual_pianist.performers import PerformerStyle, performer_styles
from m2p_eval.data.virtual_pianist.pieces import TICKS_PER_QUARTER, Piece, compose_piece
from m2p_eval.data.virtual_pianist.takes import Take, perform
from m2p_eval.files import write_atomically
from m2p_eval.music.midi import midi_file_bytes
from m2p_eval.pose.joints import JOINT_NAMES
from m2p_eval.pose.pose_file import write_pose_csv
from m2p_eval.provenance import header_text, made_by

RIGHT_HAND_CHANNEL, LEFT_HAND_CHANNEL = 0, 1


def synthesize_dataset(
    out_dir: str | os.PathLike[str], config: SynthConfig = DEFAULT_CONFIG, progress: bool = True
) -> Path:
    """Write the data set; returns the path of takes.csv.

    Writes ``midi/``, ``beats/``, ``poses/``, ``dataset.json`` and ``README.md`` into
    ``out_dir`` (created if needed; files of the same names are replaced, others left alone),
    and ``takes.csv`` last, so a folder without it is unfinished.
    """
    out = Path(out_dir)
    for folder in ("midi", "beats", "poses"):
        (out / folder).mkdir(parents=True, exist_ok=True)
    label = _label(config)
    styles = performer_styles(config)
    pieces = [compose_piece(config, j) for j in range(config.pieces)]
    rows, take_summaries = [], []
    total_frames = 0
    for p, style, piece, number in tqdm(
        _take_plan(config, styles, pieces),
        desc="virtual pianist",
        unit="take",
        disable=not progress,
    ):
        take = perform(piece, style, config, p, number)
        xy = take_motion(take, config)
        total_frames += len(xy)
        rows.append(_write_take(out, take, xy, config, label))
        take_summaries.append(_take_summary(take, len(xy), config))

    description = {
        "synthetic": True,
        "generator": GENERATOR,
        "version": __version__,
        "source": label,
        "config": asdict(config),
        "frame": {"width_px": config.width, "height_px": config.height, "fps": config.fps},
        "performers": {style.name: asdict(style) for style in styles},
        "pieces": {piece.piece_id: piece.summary() for piece in pieces},
        "takes": take_summaries,
        "total_frames": total_frames,
    }
    write_atomically(
        out / "dataset.json", (json.dumps(description, indent=2) + "\n").encode("utf-8")
    )
    write_atomically(out / "README.md", _readme(config, styles, pieces, rows, total_frames))
    takes_csv = out / "takes.csv"
    write_atomically(takes_csv, _takes_table(config, rows))
    return takes_csv


def _take_plan(
    config: SynthConfig, styles: list[PerformerStyle], pieces: list[Piece]
) -> list[tuple[int, PerformerStyle, Piece, int]]:
    """(performer index, style, piece, take number) of every take, a seeded number of takes
    for each performer and piece."""
    plan = []
    for p, style in enumerate(styles):
        for j, piece in enumerate(pieces):
            rng = np.random.default_rng([config.seed, STREAM_TAKES, p, j])
            n_takes = int(rng.integers(config.takes_min, config.takes_max + 1))
            plan.extend((p, style, piece, number) for number in range(1, n_takes + 1))
    return plan


def _write_take(
    out: Path, take: Take, xy: np.ndarray, config: SynthConfig, label: str
) -> list[str]:
    """Write the take's MIDI, beat and pose files; returns its row of takes.csv."""
    midi_rel = f"midi/{take.take_id}.mid"
    beats_rel = f"beats/{take.take_id}_annotations.txt"
    pose_rel = f"poses/{take.take_id}.csv"
    write_atomically(out / midi_rel, _midi_bytes(take, label))
    write_atomically(out / beats_rel, _beat_text(take, label).encode("utf-8"))
    write_pose_csv(out / pose_rel, xy, config.fps, provenance=_pose_provenance(take, config))
    take_fields = [take.take_id, take.performer.name, take.piece.piece_id]
    return [*take_fields, midi_rel, pose_rel, beats_rel, repr(float(config.fps)), label]


def _take_summary(take: Take, n_frames: int, config: SynthConfig) -> dict:
    """The take's entry in dataset.json: its size and its nuances."""
    return {
        "take_id": take.take_id,
        "performer": take.performer.name,
        "piece": take.piece.piece_id,
        "take": take.number,
        "frames": n_frames,
        "duration_s": round(n_frames / config.fps, 3),
        "notes": len(take.pitches),
        **{key: _rounded(value) for key, value in take.nuances.items()},
    }


def _takes_table(config: SynthConfig, rows: list[list[str]]) -> bytes:
    """takes.csv: its provenance, then a row a take."""
    table = io.StringIO()
    table.write(
        header_text(
            {
                "made_by": made_by("synth-data"),
                "synthetic": "yes (a generated virtual pianist, not human performances)",
                "seed": config.seed,
                "config": json.dumps(asdict(config)),
            }
        )
    )
    writer = csv.writer(table, lineterminator="\n")
    writer.writerow(TAKES_CSV_COLUMNS)
    writer.writerows(rows)
    return table.getvalue().encode("utf-8")


def _label(config: SynthConfig) -> str:
    return f"synthetic: {GENERATOR} {__version__}, seed {config.seed}"


def _rounded(value: object) -> object:
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def _midi_bytes(take: Take, label: str) -> bytes:
    """A type-1 MIDI file: a conductor track (text, metre, key, one tempo a beat), then a track
    a hand (right on channel 0, left on channel 1)."""
    piece = take.piece
    text = f"{label}; take {take.take_id}; not a human performance"
    conductor = [
        (0, (0,), mido.MetaMessage("track_name", name="virtual pianist (synthetic)")),
        (0, (0,), mido.MetaMessage("text", text=text)),
        (
            0,
            (0,),
            mido.MetaMessage(
                "time_signature", numerator=piece.numerator, denominator=piece.denominator
            ),
        ),
        (0, (0,), mido.MetaMessage("key_signature", key=piece.key_signature)),
    ]
    conductor += [
        (beat * piece.beat_ticks, (1,), mido.MetaMessage("set_tempo", tempo=int(tempo)))
        for beat, tempo in enumerate(take.tempo_us)
    ]
    tracks = [conductor]
    for hand, channel, name in (
        (0, RIGHT_HAND_CHANNEL, "right hand (melody)"),
        (1, LEFT_HAND_CHANNEL, "left hand (accompaniment)"),
    ):
        mine = np.flatnonzero(take.hands == hand)
        events = [
            (0, (0,), mido.MetaMessage("track_name", name=name)),
            (0, (0,), mido.Message("program_change", program=0, channel=channel)),
        ]
        # note-offs before note-ons at one tick, so a re-struck key ends, then sounds again
        events += [
            (
                int(take.off_ticks[i]),
                (1,),
                mido.Message("note_off", note=int(take.pitches[i]), velocity=0, channel=channel),
            )
            for i in mine
        ]
        events += [
            (
                int(take.on_ticks[i]),
                (2,),
                mido.Message(
                    "note_on",
                    note=int(take.pitches[i]),
                    velocity=int(take.velocities[i]),
                    channel=channel,
                ),
            )
            for i in mine
        ]
        tracks.append(events)
    return midi_file_bytes(tracks, TICKS_PER_QUARTER, midi_type=1)


def _beat_text(take: Take, label: str) -> str:
    """ASAP's beat file: ``time<TAB>time<TAB>db|b``, the metre and key after the first label."""
    piece = take.piece
    lines = [
        f"# {label}; take {take.take_id}; not a human performance",
        "# performed beat times (s), rubato included; db = downbeat, b = other beat",
    ]
    for beat, time_s in enumerate(take.beat_times_s[:-1]):
        text = f"{time_s:.6f}"
        labelled = "db" if beat % piece.beats_per_bar == 0 else "b"
        if beat == 0:
            labelled += f",{piece.numerator}/{piece.denominator},{piece.key_fifths}"
        lines.append(f"{text}\t{text}\t{labelled}")
    return "\n".join(lines) + "\n"


def _pose_provenance(take: Take, config: SynthConfig) -> dict[str, str]:
    return {
        "generator": GENERATOR,
        "version": __version__,
        "synthetic": "yes (a generated virtual pianist, not a human performance)",
        "seed": str(config.seed),
        "take": take.take_id,
        "performer": take.performer.name,
        "piece": take.piece.piece_id,
        "performer_parameters": json.dumps(asdict(take.performer)),
        "take_parameters": json.dumps({k: _rounded(v) for k, v in take.nuances.items()}),
        "config": json.dumps(asdict(config)),
        "joints": " ".join(JOINT_NAMES),
        "units": f"pixels of a {config.width}x{config.height} frame",
    }


def _readme(
    config: SynthConfig,
    styles: list[PerformerStyle],
    pieces: list[Piece],
    rows: list[list[str]],
    total_frames: int,
) -> bytes:
    style_fields = [f.name for f in fields(PerformerStyle) if f.name != "name"]
    performer_lines = ["| parameter | " + " | ".join(s.name for s in styles) + " |"]
    performer_lines.append("| --- |" + " ---: |" * len(styles))
    performer_lines += [
        f"| {name} | " + " | ".join(f"{getattr(s, name):g}" for s in styles) + " |"
        for name in style_fields
    ]
    piece_lines = ["| piece | metre | tempo (beats/min) | bars | key | left hand |"]
    piece_lines.append("| --- | --- | ---: | ---: | --- | --- |")
    piece_lines += [
        f"| {p.piece_id} | {p.numerator}/{p.denominator} | {p.tempo_bpm:.1f} | {p.bars} | "
        f"{p.key_name} | {p.accompaniment} |"
        for p in pieces
    ]
    text = f"""# Virtual pianist data set (SYNTHETIC)

Everything in this folder is **synthetic**: generated by {GENERATOR} {__version__}
(`m2p_eval.data.virtual_pianist`), seed {config.seed}. No human played these takes and no camera
filmed them. It stands in for a data set of pianists' MIDI and body poses, which does not exist
publicly, and is built so that the effects MIDI2Pose (Li and Maezawa, ISMIR 2018) measures are
present on purpose: the metre moves the head and torso in ways the piano roll cannot show, and
performers differ in body proportions, posture, timing and amplitude.

{len(rows)} takes ({config.performers} performers x {config.pieces} pieces x {config.takes_min}-{config.takes_max} takes), {total_frames} pose frames at {config.fps:g} fps, {config.width}x{config.height} px. Every performer plays the same pieces.

## Files

- `takes.csv`: `{", ".join(TAKES_CSV_COLUMNS)}` (paths relative to this folder).
- `midi/<take_id>.mid`: type 1; track 0 holds a `synthetic` text event, the time signature, the
  key and one tempo a beat (so the file's own beats are the performed beats); track 1 the right
  hand (melody, channel 0), track 2 the left hand (accompaniment, channel 1).
- `beats/<take_id>_annotations.txt`: ASAP format, `time<TAB>time<TAB>db|b`, the performed beats.
- `poses/<take_id>.csv`: head, neck, shoulders, elbows, wrists (OpenPose order) in pixels, frame k
  at k/{config.fps:g} s, from time 0 to 1 s after the last note-off; `#` lines give provenance.
- `dataset.json`: the configuration, every performer's and piece's parameters, every take's
  nuances, and `"synthetic": true`.

## How it was made

Pieces: a metre (2/4, 3/4, 4/4, 6/8), a tempo, a key, a melody (a random walk in the scale) and
an accompaniment (bass + broken or block triad, the same figure and a new harmony on every beat,
so the roll does not reveal the bar). Takes: tempo factor, rubato and phrase-final ritardando,
dynamics, articulation, 10 ms onset jitter, expressive intensity. Motion: each wrist moves once
a beat, on a minimum-jerk path, to the mean key of its hand's notes in the coming beat, arriving
early by a performer's anticipation time, and lifts before loud notes; elbows by inverse
kinematics; the head nods on downbeats and lifts on each bar's last beat, the torso leans at
each 4-bar phrase boundary and sways with the bars; a slow drift and 1 px jitter. See the
docstring of `m2p_eval.data.virtual_pianist` for every number.

## Performers

{chr(10).join(performer_lines)}

Body lengths (torso to forearm) in px, multiplied by body_scale; other `_px` in px of a 720x480\nframe (amplitudes at expressive intensity 1); times in s.

## Pieces

{chr(10).join(piece_lines)}

Configuration: `{json.dumps(asdict(config))}`
"""
    return text.encode("utf-8")
