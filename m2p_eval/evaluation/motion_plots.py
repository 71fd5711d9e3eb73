"""The figure of a motion report: error and agility per joint, and the head's height over time.

The figure is drawn on matplotlib's Agg canvas through :class:`matplotlib.figure.Figure`, not
pyplot, so it needs no display, leaves matplotlib's global state (backend, open figures) alone
and is freed once saved. Fonts are 10 pt (titles larger), so the figure stays readable when
printed at column width.
"""

from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version
from os import PathLike
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from m2p_eval.errors import InputError

DPI = 150
RATIO_COLUMNS: tuple[tuple[str, str], ...] = (
    ("speed_ratio", "speed"),
    ("acceleration_ratio", "acceleration"),
    ("jerk_ratio", "jerk"),
)
_STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "legend.fontsize": 9,
    "figure.titlesize": 12,
}
_RECORDED_COLOUR = "#4d4d4d"
_GENERATED_COLOUR = "#d95f02"


def _creator() -> str:
    try:
        return f"m2p-eval {version('m2p-eval')} (analysis.motion_plots)"
    except PackageNotFoundError:
        return "m2p-eval (analysis.motion_plots)"


def _check_table(table: pd.DataFrame) -> None:
    needed = ["mae", *(column for column, _ in RATIO_COLUMNS)]
    missing = [column for column in needed if column not in table.columns]
    if missing:
        raise InputError(
            f"the motion table lacks the columns {', '.join(missing)}; expected the output of "
            "m2p_eval.evaluation.motion.to_table()"
        )
    if table.empty:
        raise InputError("the motion table has no rows; expected one row a joint")


def _plot_mae(ax, table: pd.DataFrame) -> None:
    labels = [str(label) for label in table.index]
    colours = ["#7f7f7f" if label == "all" else "#1b9e77" for label in labels]
    ax.bar(np.arange(len(labels)), table["mae"].to_numpy(dtype=float), color=colours)
    ax.set_xticks(np.arange(len(labels)), labels, rotation=30, ha="right")
    ax.set_ylabel("MAE (input units)")
    ax.set_title("Mean absolute error per joint")
    ax.grid(axis="y", alpha=0.3)


def _plot_ratios(ax, table: pd.DataFrame) -> None:
    labels = [str(label) for label in table.index]
    positions = np.arange(len(labels))
    width = 0.8 / len(RATIO_COLUMNS)
    for i, (column, name) in enumerate(RATIO_COLUMNS):
        offset = (i - (len(RATIO_COLUMNS) - 1) / 2) * width
        ax.bar(positions + offset, table[column].to_numpy(dtype=float), width, label=name)
    ax.axhline(1.0, color="black", linestyle="--", linewidth=1, label="as agile as recorded")
    ax.set_xticks(positions, labels, rotation=30, ha="right")
    ax.set_ylabel("generated / recorded")
    ax.set_title("Mean speed, acceleration and jerk, generated over recorded")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.grid(axis="y", alpha=0.3)


def _plot_head(ax, head_trace, fps: float, downbeat_times_s) -> None:
    time_s, recorded_y, generated_y = head_trace
    recorded_y = np.asarray(recorded_y, dtype=float).ravel()
    generated_y = np.asarray(generated_y, dtype=float).ravel()
    if time_s is None:
        time_s = np.arange(recorded_y.size) / fps
    time_s = np.asarray(time_s, dtype=float).ravel()
    if not (time_s.size == recorded_y.size == generated_y.size) or time_s.size < 2:
        raise InputError(
            f"the head trace has {time_s.size} times, {recorded_y.size} recorded and "
            f"{generated_y.size} generated heights; expected the same number, at least 2"
        )
    # Image y grows downward: plot -y so that up on the page is up for the pianist.
    ax.plot(time_s, -recorded_y, color=_RECORDED_COLOUR, linewidth=1.2, label="recorded")
    ax.plot(time_s, -generated_y, color=_GENERATED_COLOUR, linewidth=1.2, label="generated")
    if downbeat_times_s is not None:
        downbeats = np.asarray(downbeat_times_s, dtype=float).ravel()
        shown = downbeats[(downbeats >= time_s.min()) & (downbeats <= time_s.max())]
        if shown.size:
            ax.vlines(
                shown,
                0,
                1,
                transform=ax.get_xaxis_transform(),
                colors="#9e9e9e",
                linewidth=0.6,
                label="downbeats",
            )
    ax.set_xlim(time_s.min(), time_s.max())
    ax.set_xlabel("time (s)")
    ax.set_ylabel("head height, up (−y, input units)")
    ax.set_title("Head height over time")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.grid(alpha=0.3)


def plot_motion_report(
    table: pd.DataFrame,
    path: str | PathLike[str],
    title: str,
    head_trace: tuple[np.ndarray | None, np.ndarray, np.ndarray] | None = None,
    fps: float = 30.0,
    downbeat_times_s: np.ndarray | None = None,
) -> Path:
    """Draw the motion report's figure and save it to ``path``, PNG (150 dpi) or PDF by suffix.

    ``table`` is :func:`m2p_eval.evaluation.motion.to_table`'s (a row a joint). Panels: MAE per
    joint; speed, acceleration and jerk ratios per joint with a dashed line at 1; and, when
    ``head_trace = (time_s, recorded_y, generated_y)`` is given, the head's height (-y, since
    image y grows downward) over time with the downbeats as thin vertical lines. ``time_s`` may
    be None, then frame k is at k / ``fps`` s. The file is written whole or not at all (drawn
    to a temporary file beside it, then renamed). Returns the path written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".png", ".pdf"):
        raise InputError(f"{path}: the figure's suffix is {path.suffix!r}; expected .png or .pdf")
    if not (fps > 0):
        raise InputError(
            f"the frame rate is {fps!r}; expected a positive number of frames a second"
        )
    _check_table(table)

    panels = 3 if head_trace is not None else 2
    with matplotlib.rc_context(_STYLE):
        figure = Figure(figsize=(9.0, 3.2 * panels + 0.6), layout="constrained")
        FigureCanvasAgg(figure)
        axes = figure.subplots(panels, 1)
        _plot_mae(axes[0], table)
        _plot_ratios(axes[1], table)
        if head_trace is not None:
            _plot_head(axes[2], head_trace, fps, downbeat_times_s)
        figure.suptitle(title)

        fmt = suffix[1:]
        if fmt == "png":
            metadata = {"Title": title, "Software": _creator()}
        else:
            metadata = {"Title": title, "Creator": _creator()}
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f".{path.name}.partial")
        try:
            figure.savefig(partial, format=fmt, dpi=DPI, metadata=metadata)
            os.replace(partial, path)
        finally:
            partial.unlink(missing_ok=True)
    return path


__all__ = ["plot_motion_report"]
