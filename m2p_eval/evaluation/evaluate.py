"""``m2p-eval evaluate``: a checkpoint's generated motion against the recorded takes.

Every take is generated as ``m2p-eval generate`` would (smoothed, silence at the edges) and
compared in its own normalised coordinates with :func:`m2p_eval.evaluation.motion.evaluate`;
the per-take results are averaged weighting each take by its frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from m2p_eval.data.takes import TakeData, load_takes, read_takes, select_takes
from m2p_eval.errors import InputError
from m2p_eval.evaluation import motion
from m2p_eval.files import write_atomically
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.offline import generate_normalized
from m2p_eval.provenance import header_text, made_by
from m2p_eval.spreadsheet import spreadsheet_frame


def generate_take(checkpoint: Checkpoint, item: TakeData) -> np.ndarray:
    """Generated motion of a take, normalised, (n_frames, 8, 2)."""
    metric = item.metric if checkpoint.config.use_beats else None
    poses = generate_normalized(checkpoint.model, checkpoint.settings, item.piano_roll, metric)
    return poses.reshape(len(poses), -1, 2).astype(np.float64)


def evaluate_takes(
    checkpoint: Checkpoint,
    data: Sequence[TakeData],
    bars_per_phrase: int = 4,
    keep: list[np.ndarray] | None = None,
) -> tuple[dict, list[dict], dict[str, np.ndarray]]:
    """Summary over takes, each take's results, and the first take's head traces (for the plot);
    each take's generated motion (n_frames, 16) is appended to ``keep`` when given."""
    per_take, traces = [], {}
    for item in data:
        generated = generate_take(checkpoint, item)
        if keep is not None:
            keep.append(generated.reshape(item.n_frames, -1))
        recorded = item.target.reshape(item.n_frames, -1, 2).astype(np.float64)
        downbeats = item.beats.times_s[item.beats.is_downbeat]
        result = motion.evaluate(
            recorded,
            generated,
            item.take.fps,
            downbeats,
            bars_per_phrase,
            piano_roll=item.piano_roll,
            beats_s=item.beats.times_s,
            onsets_s=item.onsets_s,
        )
        per_take.append(result)
        if not traces:
            traces = {
                "take": item.take.take_id,
                "time_s": np.arange(item.n_frames) / item.take.fps,
                "recorded_y": recorded[:, 0, 1],
                "generated_y": generated[:, 0, 1],
                "downbeats": downbeats,
            }
    weights = [d.n_frames for d in data]
    return motion.summarize(per_take, weights), per_take, traces


def field_lines(summary: dict) -> list[str]:
    """The field's measures of a summary, as printed lines (recorded against generated)."""
    from m2p_eval.evaluation.field_measures import ALIGN_SIGMA_S

    align, spread, wrists = summary["beat_align"], summary["diversity"], summary["wrist_keyboard"]
    lines = [
        f"beat alignment (sigma {ALIGN_SIGMA_S:g} s; recorded / generated): "
        + ", ".join(
            f"{key.replace('_', ' ')} {align['recorded_' + key]:.2f} / {align['generated_' + key]:.2f}"
            for key in (
                "accents_to_onsets",
                "onsets_to_accents",
                "accents_to_beats",
                "beats_to_accents",
            )
        ),
        f"diversity: recorded {spread['recorded']:.3f}, generated {spread['generated']:.3f} "
        f"(ratio {spread['ratio']:.2f}); motion energy ratio {summary['energy_ratio']['all']:.2f}",
        "wrists following the keyboard (r, recorded / generated): "
        + ", ".join(
            f"{wrist} {wrists['recorded_' + wrist]:.2f} / {wrists['generated_' + wrist]:.2f}"
            for wrist in ("r_wrist", "l_wrist")
        ),
    ]
    return lines


def per_take_table(data: Sequence[TakeData], per_take: list[dict]) -> pd.DataFrame:
    """One row a take: its id, performer, piece and frames, then its results over all joints."""
    rows = []
    for item, result in zip(data, per_take, strict=True):
        rows.append(
            {
                "take_id": item.take.take_id,
                "performer": item.take.performer,
                "piece": item.take.piece,
                "n_frames": item.n_frames,
                "mae": result["mae"][motion.ALL],
                "pck@0.1": result["pck@0.1"][motion.ALL],
                "pck@0.2": result["pck@0.2"][motion.ALL],
                "speed_ratio": result["speed_ratio"][motion.ALL],
                "energy_ratio": result["energy_ratio"][motion.ALL],
                **{f"beat_align_{k}": v for k, v in result["beat_align"].items()},
                **{f"diversity_{k}": v for k, v in result["diversity"].items()},
                **{f"wrist_keyboard_{k}": v for k, v in result["wrist_keyboard"].items()},
            }
        )
    return pd.DataFrame(rows)


def _load_encoder(path: str, checkpoint: Checkpoint, checkpoint_path: str):
    """The FGD's feature encoder, checked for the checkpoint's frame rate."""
    from m2p_eval.evaluation.fgd import FeatureEncoder

    encoder = FeatureEncoder.load(path)
    if abs(encoder.config.fps - checkpoint.config.fps) > 1e-9:
        raise InputError(
            f"{path} was trained at {encoder.config.fps:g} fps and {checkpoint_path} "
            f"at {checkpoint.config.fps:g}; expected one frame rate."
        )
    return encoder


def _print_summary(table: pd.DataFrame, summary: dict) -> None:
    """The metrics table, the head's displacement at downbeats and phrase boundaries and the
    field's measures, on the console."""
    print(table.to_string(float_format=lambda v: f"{v:.3f}"))
    for key, label in (
        ("head_at_downbeats", "downbeats"),
        ("head_at_phrase_boundaries", "phrase boundaries"),
    ):
        if key in summary:
            d = summary[key]
            print(
                f"head vertical displacement at {label}: recorded {d['recorded_ratio']:.2f}x "
                f"elsewhere, generated {d['generated_ratio']:.2f}x; generated/recorded at "
                f"{label} {d['event_ratio_generated_vs_recorded']:.2f}"
            )
    for line in field_lines(summary):
        print(line)


@dataclass(frozen=True)
class EvaluationRun:
    """What ``m2p-eval evaluate`` evaluates: a ``checkpoint`` file on the data set folder
    ``data`` (the takes of ``pieces``, comma-separated, and ``performer``, when given), the
    head's phrase boundaries every ``bars_per_phrase`` bars, with the FGD encoder file ``fgd``,
    written under ``out`` (None: printed only)."""

    checkpoint: str
    data: str
    pieces: str | None = None
    performer: str | None = None
    bars_per_phrase: int = 4
    fgd: str | None = None
    out: str | None = None


def _write_evaluation(
    args: EvaluationRun,
    checkpoint: Checkpoint,
    data: Sequence[TakeData],
    table: pd.DataFrame,
    per_take: list[dict],
    summary: dict,
    traces: dict[str, np.ndarray],
) -> None:
    """metrics.csv, per_take.csv, motion.png and (with ``--fgd``) fgd.csv under ``--out``."""
    from m2p_eval.evaluation.motion_plots import plot_motion_report

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    header = header_text(
        {"made_by": made_by("evaluate"), "checkpoint": args.checkpoint, "data": args.data}
    )
    write_atomically(
        out / "metrics.csv", header + spreadsheet_frame(table).to_csv(float_format="%.6f")
    )
    takes = per_take_table(data, per_take)
    write_atomically(
        out / "per_take.csv",
        header + spreadsheet_frame(takes).to_csv(index=False, float_format="%.6f"),
    )
    trace = (traces["time_s"], traces["recorded_y"], traces["generated_y"]) if traces else None
    plot_motion_report(
        table,
        out / "motion.png",
        title=f"{Path(args.checkpoint).name} on {Path(args.data).name} ({len(data)} takes)",
        head_trace=trace,
        fps=checkpoint.config.fps,
        downbeat_times_s=traces.get("downbeats"),
    )
    if args.fgd:
        fgd_table = pd.DataFrame(
            [{"encoder": args.fgd, "takes": len(data), "fgd": summary["fgd"]["generated"]}]
        )
        write_atomically(out / "fgd.csv", header + fgd_table.to_csv(index=False))
    print(
        f"wrote {out / 'metrics.csv'}, {out / 'per_take.csv'}"
        + (f", {out / 'fgd.csv'}" if args.fgd else "")
        + f" and {out / 'motion.png'}"
    )


def evaluate_checkpoint(args: EvaluationRun) -> int:
    """``m2p-eval evaluate``: print the metrics, and write them under ``args.out``."""
    checkpoint = Checkpoint.load(args.checkpoint)
    takes = read_takes(args.data)
    pieces = args.pieces.split(",") if args.pieces else None
    chosen = select_takes(takes, performer=args.performer, pieces=pieces)
    if not chosen:
        raise InputError("no takes match --pieces / --performer in the data set.")
    data = load_takes(chosen, checkpoint.config.fps)
    # before the long part, so that a wrong file is said at once
    encoder = _load_encoder(args.fgd, checkpoint, args.checkpoint) if args.fgd else None
    generated: list[np.ndarray] = []
    summary, per_take, traces = evaluate_takes(checkpoint, data, args.bars_per_phrase, generated)
    table = motion.to_table(summary)
    print(f"{args.checkpoint} on {len(data)} takes of {args.data} (normalised coordinates)")
    _print_summary(table, summary)
    if encoder is not None:
        from m2p_eval.evaluation.fgd import fgd

        summary["fgd"] = {"generated": fgd(encoder, [d.target for d in data], generated)}
        print(
            f"FGD (Fréchet distance of motion features, {args.fgd}): {summary['fgd']['generated']:.4f}"
        )
    if args.out:
        _write_evaluation(args, checkpoint, data, table, per_take, summary, traces)
    return 0
