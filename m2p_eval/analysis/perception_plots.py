"""The perception study's figures: the paper's Figure 3 (per-piece means and SDs of both
conditions, asterisks where they differ), the answers per condition, and power curves.

Sized for a journal column and a slide alike: 10-11 pt text, bars at least 0.18 in wide, saved
as PNG (200 dpi) and PDF (vector), each with what made it in its metadata.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from m2p_eval.files import write_atomically  # noqa: E402

SCALE = (
    "clearly\ngenerated",
    "probably\ngenerated",
    "can't\ntell",
    "probably\nhuman",
    "clearly\nhuman",
)
COLOURS = {"human": "#3b6ea8", "generated": "#e08a2c"}


def _save(
    figure, stem: Path, description: str, formats: tuple[str, ...] = ("png", "pdf")
) -> list[Path]:
    written = []
    for fmt in formats:
        buffer = io.BytesIO()
        if fmt == "png":
            metadata = {"Software": description, "Description": description}
            figure.savefig(buffer, format="png", dpi=200, metadata=metadata, bbox_inches="tight")
        else:
            metadata = {"Creator": description, "Subject": description, "CreationDate": None}
            figure.savefig(buffer, format="pdf", metadata=metadata, bbox_inches="tight")
        written.append(write_atomically(stem.with_suffix(f".{fmt}"), buffer.getvalue()))
    plt.close(figure)
    return written


def figure3(
    table: pd.DataFrame,
    stem: Path,
    description: str,
    alpha: float,
    correction: str,
    note: str = "",
    bars: str = "sd",
) -> list[Path]:
    """Per piece, human and generated mean rating with SD error bars (the paper's), or with
    ``bars="ci"`` each condition's mean opinion score over all its ratings with its Student-t
    95% interval; * where significant."""
    n = len(table)
    width_in = max(6.5, 0.55 * n + 1.8)
    with plt.rc_context({"font.size": 10.5, "axes.titlesize": 11, "pdf.fonttype": 42}):
        figure, ax = plt.subplots(figsize=(width_in, 3.6))
        x = np.arange(n)
        bar = 0.38
        tops = np.zeros(n)
        for offset, condition in ((-bar / 2, "human"), (bar / 2, "generated")):
            if bars == "ci":
                means = table[f"mos_{condition}"].to_numpy(float)
                sds = np.nan_to_num(
                    np.vstack(
                        [
                            means - table[f"mos_low_{condition}"].to_numpy(float),
                            table[f"mos_high_{condition}"].to_numpy(float) - means,
                        ]
                    )
                )
                tops = np.fmax(tops, np.nan_to_num(means + sds[1]))
            else:
                means = table[f"mean_{condition}"].to_numpy(float)
                sds = np.nan_to_num(table[f"sd_{condition}"].to_numpy(float))
                tops = np.fmax(tops, np.nan_to_num(means + sds))
            heights = np.nan_to_num(means - 1, nan=0.0)
            ax.bar(
                x + offset,
                heights,
                bar,
                bottom=1,
                color=COLOURS[condition],
                label=condition,
                yerr=sds,
                capsize=2.5,
                error_kw={"elinewidth": 0.9, "capthick": 0.9},
            )
        for i, row in enumerate(table.itertuples()):
            if row.significant:
                ax.text(
                    i,
                    min(tops[i] + 0.08, 5.25),
                    "*",
                    ha="center",
                    va="bottom",
                    fontsize=15,
                    fontweight="bold",
                )
        ax.set_xticks(
            x, table["piece"], rotation=45 if n > 8 else 0, ha="right" if n > 8 else "center"
        )
        ax.set_ylim(1, 5.5)
        ax.set_yticks(
            [1, 2, 3, 4, 5],
            [f"{k} {label}" for k, label in zip(range(1, 6), SCALE, strict=True)],
            fontsize=8.5,
        )
        ax.set_ylabel("rating (mean ± SD)" if bars != "ci" else "rating (MOS, 95% CI)")
        ax.set_xlim(-0.6, n - 0.4)
        ax.spines[["top", "right"]].set_visible(False)
        ax.grid(axis="y", color="#dddddd", linewidth=0.6)
        ax.set_axisbelow(True)
        corrected = "" if correction == "none" else f", {correction}-adjusted"
        ax.legend(frameon=False, ncols=2, loc="upper left", bbox_to_anchor=(0, 1.13))
        ax.text(
            1,
            1.08,
            f"* p < {alpha:g} (Wilcoxon signed-rank{corrected})",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=9,
        )
        if note:
            ax.text(
                0,
                -0.32 if n > 8 else -0.18,
                note,
                transform=ax.transAxes,
                fontsize=8.5,
                color="#555555",
                va="top",
            )
        return _save(figure, stem, description)


def answers_figure(counts: pd.DataFrame, stem: Path, description: str) -> list[Path]:
    """Stacked bars: the share of each of the five answers, one bar a row of ``counts`` (a
    condition, or a piece and condition)."""
    shares = counts.div(counts.sum(axis=1).replace(0, 1), axis=0) * 100
    palette = ["#b2182b", "#ef8a62", "#d9d9d9", "#67a9cf", "#2166ac"]
    with plt.rc_context({"font.size": 10.5, "pdf.fonttype": 42}):
        figure, ax = plt.subplots(figsize=(6.5, max(2.2, 0.9 + 0.32 * len(shares))))
        left = np.zeros(len(shares))
        for k, colour in zip(range(1, 6), palette, strict=True):
            values = shares[k].to_numpy(float)
            ax.barh(
                shares.index, values, left=left, color=colour, label=SCALE[k - 1].replace("\n", " ")
            )
            for y, (start, value) in enumerate(zip(left, values, strict=True)):
                if value >= 6:
                    ax.text(
                        start + value / 2,
                        y,
                        f"{value:.0f}%",
                        ha="center",
                        va="center",
                        fontsize=8.5,
                    )
            left += values
        ax.set_xlim(0, 100)
        ax.set_xlabel("share of answers (%)")
        ax.invert_yaxis()
        ax.spines[["top", "right"]].set_visible(False)
        ax.legend(
            frameon=False,
            ncols=5,
            fontsize=8,
            loc="lower center",
            bbox_to_anchor=(0.5, 1.0),
        )
        return _save(figure, stem, description)


def power_figure(
    grid: tuple[int, ...], curves: Mapping[str, list[float]], stem: Path, description: str
) -> list[Path]:
    with plt.rc_context({"font.size": 10.5, "pdf.fonttype": 42}):
        figure, ax = plt.subplots(figsize=(6.5, 3.2))
        for index, (label, curve) in enumerate(curves.items()):
            if index == 0:  # the planned difference, in front
                ax.plot(
                    grid, curve, marker="o", markersize=3.5, color="#1d1f23", label=label, zorder=3
                )
            else:
                ax.plot(
                    grid,
                    curve,
                    color="#9db8d9",
                    linewidth=0.9,
                    label="each piece, its observed difference" if index == 1 else None,
                )
        ax.axhline(0.8, color="#888888", linewidth=0.8, linestyle="--")
        ax.set_xscale("log")
        ax.set_xticks(grid[::2], [str(n) for n in grid[::2]])
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("participants")
        ax.set_ylabel("power")
        ax.spines[["top", "right"]].set_visible(False)
        ax.legend(frameon=False, fontsize=8)
        return _save(figure, stem, description)


def conditions_figure(
    frame: pd.DataFrame, order: list[str], friedman: pd.DataFrame, stem: Path, description: str
) -> list[Path]:
    """Per piece, every condition's mean rating (error bars: SD), * where Friedman's test finds
    the conditions differ (the legend above the axes, clear of the asterisks)."""
    pieces = list(friedman["piece"])
    stats = frame.groupby(["piece", "condition"])["rating"].agg(["mean", "std"])
    k = len(order)
    width = 0.8 / k
    figure, axis = plt.subplots(figsize=(max(6.0, 0.35 * k * len(pieces) + 1.5), 3.6))
    palette = plt.get_cmap("tab10")
    for j, condition in enumerate(order):
        means = [stats["mean"].get((p, condition), np.nan) for p in pieces]
        sds = [stats["std"].get((p, condition), np.nan) for p in pieces]
        x = np.arange(len(pieces)) - 0.4 + width * (j + 0.5)
        colour = COLOURS.get(condition, palette(j % 10))
        axis.bar(x, means, width * 0.92, yerr=sds, capsize=2, color=colour, label=condition)
    for i, row in enumerate(friedman.itertuples()):
        if row.significant:
            axis.text(i, 5.15, "*", ha="center", va="bottom", fontsize=13)
    axis.set_xticks(np.arange(len(pieces)), pieces, rotation=45, ha="right", fontsize=9)
    axis.set_yticks(range(1, 6), SCALE, fontsize=8)
    axis.set_ylim(1, 5.6)
    axis.set_ylabel("mean rating")
    axis.legend(
        fontsize=8, ncols=min(k, 4), loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False
    )
    axis.spines[["top", "right"]].set_visible(False)
    return _save(figure, stem, description)
