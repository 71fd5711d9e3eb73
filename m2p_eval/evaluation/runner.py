"""The paper's Experiments 1 and 2, and the latency trade-off, as functions behind the commands.

- ``beat`` (the paper's Experiment 1): leave one piece out (all its takes, every performer), train
  with and without the metric branch on the rest, and measure MAE on the held-out piece.
- ``performer`` (Experiment 2): train on one performer's pieces but one, and measure MAE on that
  performer's held-out piece and on the other performer's rendition of the same piece; then swap.
- ``latency``: train at several window half-lengths tau (the delay of online generation is
  tau + 3 frames) with the same held-out pieces, and report MAE against the delay.

MAE is the mean absolute error of generated against recorded motion in each take's normalised
coordinates, over every frame and coordinate of the held-out takes; a setting's overall figure
is the mean over held-out pieces (each piece counts once, as a per-piece table reads). Every run
uses the same seed and the same validation split for the settings it compares.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from m2p_eval.data.takes import TakeData, load_takes, read_takes
from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically
from m2p_eval.model.config import MOTION_TERMS
from m2p_eval.model.network import ModelConfig
from m2p_eval.model.train import TrainConfig, mean_absolute_error, split_validation, train_model
from m2p_eval.provenance import header_text, made_by
from m2p_eval.spreadsheet import spreadsheet_frame

PAPER = {
    "beat": {"without_beat": 0.180, "with_beat": 0.173},
    "performer": {"same_performer": 0.170, "other_performer": 0.269},
}
SETTING_ORDER = {
    "beat": ["without_beat", "with_beat"],
    "performer": ["same_performer", "other_performer"],
}


@dataclass(frozen=True)
class ExperimentOptions:
    """What every experiment shares: training settings, which pieces to hold out, quick mode."""

    train: TrainConfig = TrainConfig()
    model: ModelConfig = ModelConfig()
    pieces: tuple[str, ...] | None = None  # held-out pieces; None = every piece
    quick: bool = False  # two held-out pieces and 4 epochs (for tests and a first look)
    progress: bool = True


def _pieces(data: Sequence[TakeData], options: ExperimentOptions) -> list[str]:
    pieces = sorted({d.take.piece for d in data})
    if options.pieces is not None:
        unknown = sorted(set(options.pieces) - set(pieces))
        if unknown:
            raise InputError(f"no takes of piece(s) {', '.join(unknown)} in the data set.")
        pieces = [p for p in pieces if p in options.pieces]
    return pieces[:2] if options.quick else pieces


def _train(options: ExperimentOptions, data: Sequence[TakeData], description: str, **model_changes):
    config = replace(options.model, **model_changes).fitted()
    train_config = (
        replace(options.train, epochs=min(options.train.epochs, 4))
        if options.quick
        else options.train
    )
    train, validation = split_validation(data, train_config.seed)
    return train_model(
        train, validation, config, train_config, progress=options.progress, description=description
    )


def _row(
    experiment: str, setting: str, piece: str, checkpoint, data: Sequence[TakeData], **extra
) -> dict:
    return {
        "experiment": experiment,
        "setting": setting,
        "piece": piece,
        "mae": mean_absolute_error(checkpoint.model, checkpoint.settings, data),
        "n_takes": len(data),
        "n_frames": sum(d.n_frames for d in data),
        "best_epoch": checkpoint.history["best_epoch"],
        **extra,
    }


def beat_experiment(data: Sequence[TakeData], options: ExperimentOptions) -> pd.DataFrame:
    rows = []
    for piece in _pieces(data, options):
        train = [d for d in data if d.take.piece != piece]
        test = [d for d in data if d.take.piece == piece]
        for setting, use_beats in (("without_beat", False), ("with_beat", True)):
            checkpoint = _train(options, train, f"{piece} {setting}", use_beats=use_beats)
            rows.append(_row("beat", setting, piece, checkpoint, test))
    return pd.DataFrame(rows)


def performer_experiment(data: Sequence[TakeData], options: ExperimentOptions) -> pd.DataFrame:
    performers = sorted({d.take.performer for d in data})
    if len(performers) < 2:
        raise InputError("the performer experiment needs takes of at least two performers.")
    rows = []
    for performer in performers:
        mine = [d for d in data if d.take.performer == performer]
        others = [d for d in data if d.take.performer != performer]
        for piece in _pieces(mine, options):
            other_takes = [d for d in others if d.take.piece == piece]
            if not other_takes:
                continue  # nobody else played it: no comparison to make
            train = [d for d in mine if d.take.piece != piece]
            checkpoint = _train(options, train, f"{performer} without {piece}")
            test = [d for d in mine if d.take.piece == piece]
            rows.append(
                _row("performer", "same_performer", piece, checkpoint, test, trained_on=performer)
            )
            rows.append(
                _row(
                    "performer",
                    "other_performer",
                    piece,
                    checkpoint,
                    other_takes,
                    trained_on=performer,
                )
            )
    return pd.DataFrame(rows)


def latency_experiment(
    data: Sequence[TakeData], options: ExperimentOptions, taus: Sequence[int]
) -> pd.DataFrame:
    pieces = _pieces(data, options)
    held_out = pieces[-1:] if options.quick else pieces[-2:]
    train = [d for d in data if d.take.piece not in held_out]
    rows = []
    for tau in taus:
        checkpoint = _train(options, train, f"tau {tau}", window_half=int(tau))
        delay_frames = int(tau) + checkpoint.settings.smoothing_frames // 2
        for piece in held_out:
            test = [d for d in data if d.take.piece == piece]
            rows.append(
                _row(
                    "latency",
                    f"tau_{tau}",
                    piece,
                    checkpoint,
                    test,
                    tau_frames=int(tau),
                    delay_s=round(delay_frames / options.model.fps, 3),
                )
            )
    return pd.DataFrame(rows)


def summary(results: pd.DataFrame) -> pd.DataFrame:
    """Mean MAE over held-out pieces per setting, with the paper's figure where it has one."""
    experiment = results["experiment"].iloc[0]
    table = results.groupby("setting", sort=False)["mae"].agg(["mean", "count"]).reset_index()
    table.columns = ["setting", "mae", "pieces"]
    order = SETTING_ORDER.get(experiment)
    if order:
        table["setting"] = pd.Categorical(table["setting"], order, ordered=True)
        table = table.sort_values("setting")
    if experiment in PAPER:
        table["paper_mae"] = [PAPER[experiment].get(str(s)) for s in table["setting"]]
    return table.reset_index(drop=True)


def per_piece_table(results: pd.DataFrame) -> pd.DataFrame:
    """One row a held-out piece (and training performer), one column a setting."""
    index = ["piece"] + (["trained_on"] if "trained_on" in results else [])
    table = results.pivot_table(index=index, columns="setting", values="mae", aggfunc="mean")
    experiment = results["experiment"].iloc[0]
    order = SETTING_ORDER.get(experiment, list(dict.fromkeys(results["setting"])))
    columns = [c for c in order if c in table.columns]
    return table[columns].reset_index()


def to_markdown(results: pd.DataFrame, title: str, provenance: dict[str, str]) -> str:
    """The experiment's report: settings, the summary beside the paper, the per-piece table."""
    lines = [f"# {title}", ""]
    lines += [f"- {key}: {value}" for key, value in provenance.items()]
    lines += ["", "## Summary (mean over held-out pieces; normalised coordinates)", ""]
    lines += [_markdown_table(summary(results)), "", "## Per held-out piece", ""]
    lines += [_markdown_table(per_piece_table(results)), ""]
    return "\n".join(lines)


def _markdown_table(table: pd.DataFrame) -> str:
    def cell(value) -> str:
        if isinstance(value, float):
            return "" if pd.isna(value) else f"{value:.3f}"
        return "" if value is None else str(value)

    header = "| " + " | ".join(str(c) for c in table.columns) + " |"
    rule = "| " + " | ".join("---" for _ in table.columns) + " |"
    rows = ["| " + " | ".join(cell(v) for v in row) + " |" for row in table.itertuples(index=False)]
    return "\n".join([header, rule, *rows])


def run_experiment(
    name: str,
    data_dir: str | Path,
    options: ExperimentOptions,
    out_dir: str | Path | None = None,
    taus: Sequence[int] = (5, 10, 15, 30),
) -> tuple[pd.DataFrame, str]:
    """Load the data set, run one experiment, write results.csv/results.md when asked."""
    takes = read_takes(data_dir)
    data = load_takes(takes, options.model.fps, progress=options.progress)
    if name == "beat":
        results = beat_experiment(data, options)
    elif name == "performer":
        results = performer_experiment(data, options)
    elif name == "latency":
        results = latency_experiment(data, options, taus)
    else:
        raise ValueError(f"unknown experiment {name!r}")
    provenance = {
        "made_by": made_by(f"experiment {name}{' --quick' if options.quick else ''}"),
        "data": str(data_dir),
        "takes": str(len(data)),
        "seed": str(options.train.seed),
        "epochs": str(min(options.train.epochs, 4) if options.quick else options.train.epochs),
        "train_config": str(options.train),
        "model_config": str(options.model.to_dict()),
    }
    if _is_synthetic(data_dir):
        provenance["data_note"] = "synthetic data (m2p-eval virtual pianist): not real pianists"
    markdown = to_markdown(results, f"Experiment: {name}", provenance)
    if out_dir is not None:
        _write_outputs(Path(out_dir) / "results", results, provenance, markdown, "%.6f")
    return results, markdown


def run_objective_experiment(
    data_dir: str | Path,
    options: ExperimentOptions,
    names: Sequence[str] | None = None,
    out_dir: str | Path | None = None,
) -> tuple[pd.DataFrame, str]:
    """Load the data set, compare the training objectives, write objective.csv/.md when asked."""
    from m2p_eval.evaluation.objectives import GOAL_TEXT, goal_failures, objective_experiment

    takes = read_takes(data_dir)
    data = load_takes(takes, options.model.fps, progress=options.progress)
    if options.pieces is not None:
        _pieces(data, options)  # says which are unknown
    table = objective_experiment(
        data,
        options.train,
        options.model,
        quick=options.quick,
        progress=options.progress,
        held_out=options.pieces,
        names=names,
    )
    provenance = {
        "made_by": made_by(f"experiment objective{' --quick' if options.quick else ''}"),
        "data": str(data_dir),
        "held_out_pieces": ",".join(table.attrs["held_out"]),
        "takes": f"{table.attrs['train_takes']} trained on, {table.attrs['test_takes']} tested",
        "seed": str(options.train.seed),
        "epochs": str(min(options.train.epochs, 4) if options.quick else options.train.epochs),
        "base_train_config": str(options.train),  # each objective sets its weights
        "model_config": str(options.model.to_dict()),
        "goal": GOAL_TEXT,
    }
    if _is_synthetic(data_dir):
        provenance["data_note"] = "synthetic data (m2p-eval virtual pianist): not real pianists"
    paper = table[table["objective"] == "paper"].iloc[0]
    lines = ["# Experiment: objective", ""]
    lines += [f"- {key}: {value}" for key, value in provenance.items()]
    lines += ["", "## The objectives on the held-out pieces (normalised coordinates)", ""]
    shown = table.copy()
    shown["meets_goal"] = [{True: "yes", False: "no"}.get(v, "") for v in shown["meets_goal"]]
    shown["online_max_difference"] = [
        "" if pd.isna(v) else f"{v:.1e}" for v in shown["online_max_difference"]
    ]
    shown["best_epoch"] = ["" if pd.isna(v) else str(int(v)) for v in shown["best_epoch"]]
    for column in MOTION_TERMS:
        shown[column] = ["" if pd.isna(v) else f"{v:g}" for v in shown[column]]
    lines += [_markdown_table(shown), ""]
    for _, row in table.iterrows():
        if row["objective"] in ("recorded", "paper"):
            continue
        missed = goal_failures(row, paper)
        lines.append(
            f"- {row['objective']}: "
            + ("meets the goal." if not missed else "misses the goal: " + "; ".join(missed) + ".")
        )
    markdown = "\n".join(lines) + "\n"
    if out_dir is not None:
        _write_outputs(Path(out_dir) / "objective", table, provenance, markdown, "%.6g")
    return table, markdown


def _write_outputs(
    stem: Path, table: pd.DataFrame, provenance: dict, markdown: str, float_format: str
) -> None:
    """STEM.csv (the table after its provenance) and STEM.md, atomically."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    csv_text = header_text(provenance) + spreadsheet_frame(table).to_csv(
        index=False, float_format=float_format
    )
    write_atomically(stem.with_suffix(".csv"), csv_text)
    write_atomically(stem.with_suffix(".md"), markdown)


def _is_synthetic(data_dir: str | Path) -> bool:
    path = Path(data_dir)
    path = path / "takes.csv" if path.is_dir() else path
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False, comment="#")
    except Exception:  # noqa: BLE001 - already read once by read_takes; this only labels output
        return False
    return "source" in table and table["source"].str.contains("synthetic").any()
