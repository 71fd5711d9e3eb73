"""Every design's figures: the paper's Figure 3 (per-piece means and SDs of both conditions,
asterisks where they differ), the answers per condition, power curves, every condition's
ratings, the preference matrix, the appropriateness scores and the objective measures.

Each function draws one figure and returns its files' bytes, ``{"png": ..., "pdf": ...}``
(:data:`FigureFiles`); :func:`m2p_eval.analysis.outputs.write` writes them.

Sized for a journal column and a slide alike: 10-11 pt text, bars at least 0.18 in wide, saved
as PNG (200 dpi) and PDF (vector), each with what made it in its metadata.
"""

from __future__ import annotations

import io
import itertools
from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

SCALE = (
    "clearly\ngenerated",
    "probably\ngenerated",
    "can't\ntell",
    "probably\nhuman",
    "clearly\nhuman",
)
COLOURS = {"human": "#3b6ea8", "generated": "#e08a2c"}
#: The asterisk above a piece whose ratings differ.
STAR = {"ha": "center", "va": "bottom", "fontsize": 15, "fontweight": "bold"}


#: The formats every figure is saved in, in the order they are drawn.
IMAGE_FORMATS = ("png", "pdf")


class FigureFiles(Mapping[str, bytes]):
    """A figure's files, format ("png", "pdf") -> bytes, each drawn when first read (with the
    settings of matplotlib it was made under), so an analysis that is not written draws none."""

    def __init__(self, figure, description: str) -> None:
        plt.close(figure)  # out of pyplot's registry; it still saves
        self._figure, self._description = figure, description
        self._settings = dict(matplotlib.rcParams)
        self._files: dict[str, bytes] = {}

    def __getitem__(self, fmt: str) -> bytes:
        if fmt not in IMAGE_FORMATS:
            raise KeyError(fmt)
        for earlier in IMAGE_FORMATS[
            : IMAGE_FORMATS.index(fmt) + 1
        ]:  # drawn in one order, as written
            if earlier not in self._files:
                with matplotlib.rc_context(self._settings):
                    self._files[earlier] = _saved(self._figure, earlier, self._description)
        if len(self._files) == len(IMAGE_FORMATS):
            self._figure = None
        return self._files[fmt]

    def __iter__(self):
        return iter(IMAGE_FORMATS)

    def __len__(self) -> int:
        return len(IMAGE_FORMATS)


def _saved(figure, fmt: str, description: str) -> bytes:
    """The figure as PNG (200 dpi) or PDF bytes, ``description`` in their metadata."""
    buffer = io.BytesIO()
    if fmt == "png":
        metadata = {"Software": description, "Description": description}
        figure.savefig(buffer, format="png", dpi=200, metadata=metadata, bbox_inches="tight")
    else:
        metadata = {"Creator": description, "Subject": description, "CreationDate": None}
        figure.savefig(buffer, format="pdf", metadata=metadata, bbox_inches="tight")
    return buffer.getvalue()


def figure3(
    table: pd.DataFrame,
    description: str,
    alpha: float,
    correction: str,
    note: str = "",
    bars: str = "sd",
) -> FigureFiles:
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
            means, errors = _bar_values(table, condition, bars)
            tops = np.fmax(
                tops, np.nan_to_num(means + errors[1] if bars == "ci" else means + errors)
            )
            ax.bar(
                x + offset,
                np.nan_to_num(means - 1, nan=0.0),
                bar,
                bottom=1,
                color=COLOURS[condition],
                label=condition,
                yerr=errors,
                capsize=2.5,
                error_kw={"elinewidth": 0.9, "capthick": 0.9},
            )
        for i, row in enumerate(table.itertuples()):
            if row.significant:
                ax.text(i, min(tops[i] + 0.08, 5.25), "*", **STAR)
        ax.set_xlim(-0.6, n - 0.4)
        slanted = piece_ticks(ax, x, list(table["piece"]))
        ax.set_ylim(1, 5.5)
        ax.set_yticks(
            [1, 2, 3, 4, 5],
            [f"{k} {label}" for k, label in zip(range(1, 6), SCALE, strict=True)],
            fontsize=8.5,
        )
        ax.set_ylabel("rating (mean ± SD)" if bars != "ci" else "rating (MOS, 95% CI)")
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
                -0.32 if slanted else -0.18,
                note,
                transform=ax.transAxes,
                fontsize=8.5,
                color="#555555",
                va="top",
            )
        return FigureFiles(figure, description)


def piece_ticks(ax, x: np.ndarray, names: list[str], gap_px: float = 4.0) -> bool:
    """The pieces' names under ``x`` (one unit apart, the axes' limits set): level where each
    fits beside the next, ``gap_px`` pixels between them at the figure's dpi, else slanted at 45
    degrees; whether slanted."""
    ticks = ax.set_xticks(x, names)
    renderer, font = ax.figure.canvas.get_renderer(), ticks[0].label1.get_fontproperties()
    widths = [renderer.get_text_width_height_descent(n, font, ismath=False)[0] for n in names]
    spacing = abs(ax.transData.transform((1, 0))[0] - ax.transData.transform((0, 0))[0])
    fits = all((a + b) / 2 + gap_px <= spacing for a, b in itertools.pairwise(widths))
    if not fits:
        ax.set_xticks(x, names, rotation=45, ha="right")
    return not fits


def _bar_values(table: pd.DataFrame, condition: str, bars: str) -> tuple[np.ndarray, np.ndarray]:
    """A condition's bar heights (ratings) and error bars: the SD, or with ``bars="ci"`` the
    mean opinion score's 95% interval (below and above); nan errors drawn as none."""
    if bars == "ci":
        means = table[f"mos_{condition}"].to_numpy(float)
        low, high = (table[f"mos_{k}_{condition}"].to_numpy(float) for k in ("low", "high"))
        return means, np.nan_to_num(np.vstack([means - low, high - means]))
    means = table[f"mean_{condition}"].to_numpy(float)
    return means, np.nan_to_num(table[f"sd_{condition}"].to_numpy(float))


def answers_figure(counts: pd.DataFrame, description: str) -> FigureFiles:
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
        return FigureFiles(figure, description)


def power_figure(
    grid: tuple[int, ...], curves: Mapping[str, list[float]], description: str
) -> FigureFiles:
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
        return FigureFiles(figure, description)


def conditions_figure(
    frame: pd.DataFrame, order: list[str], friedman: pd.DataFrame, description: str
) -> FigureFiles:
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
    return FigureFiles(figure, description)


def matrix_verdicts(differences: pd.DataFrame, order: list[str]) -> np.ndarray:
    """The significance matrix's colours: +1 in row ``a``, column ``b`` where ``a``'s strength
    is above ``b``'s with a 95 % interval of the difference excluding 0, -1 where below, else 0."""
    verdict = np.zeros((len(order), len(order)))
    for row in differences.itertuples():
        i, j = order.index(row.first), order.index(row.second)
        if row.significant:
            sign = 1 if row.difference > 0 else -1
            verdict[i, j], verdict[j, i] = sign, -sign
    return verdict


def preference_matrix(
    pairs: pd.DataFrame, strengths: pd.DataFrame, differences: pd.DataFrame, description: str
) -> FigureFiles:
    """A GENEA-style significance matrix: the cell in row ``a``, column ``b`` gives how often
    ``a`` was preferred to ``b`` (ties split), green where ``a``'s strength is above ``b``'s
    (:func:`matrix_verdicts`), red where below, grey where neither; rows and columns ordered by
    Bradley-Terry strength; beside it the strengths with their bootstrap 95 % intervals."""
    order = list(strengths.sort_values("strength", ascending=False)["condition"])
    k = len(order)
    share = np.full((k, k), np.nan)
    for row in pairs.itertuples():
        i, j = order.index(row.first), order.index(row.second)
        share[i, j], share[j, i] = row.first_share, 1 - row.first_share
    verdict = matrix_verdicts(differences, order)
    colours = {1: "#5aa469", -1: "#d35d6e", 0: "#d9d9d9"}
    figure, (grid, bars) = plt.subplots(
        1, 2, figsize=(4.2 + 0.6 * k, 0.6 * k + 1.6), gridspec_kw={"width_ratios": [k, 3]}
    )
    for i in range(k):
        for j in range(k):
            if i == j:
                face, text = "white", ""
            elif np.isnan(share[i, j]):
                face, text = "white", "–"
            else:
                face, text = colours[int(verdict[i, j])], f"{100 * share[i, j]:.0f}%"
            grid.add_patch(plt.Rectangle((j, i), 1, 1, facecolor=face, edgecolor="white", lw=2))
            grid.text(j + 0.5, i + 0.5, text, ha="center", va="center", fontsize=9)
    grid.set_xlim(0, k)
    grid.set_ylim(k, 0)
    grid.set_xticks(np.arange(k) + 0.5, order, rotation=45, ha="right", fontsize=9)
    grid.set_yticks(np.arange(k) + 0.5, order, fontsize=9)
    grid.set_xlabel("... over this condition", fontsize=9)
    grid.set_ylabel("this condition preferred ...", fontsize=9)
    grid.tick_params(length=0)
    for side in grid.spines.values():
        side.set_visible(False)
    ranked = strengths.set_index("condition").loc[order]
    y = np.arange(k) + 0.5
    error = [
        ranked["strength"] - ranked["strength_low"],
        ranked["strength_high"] - ranked["strength"],
    ]
    bars.errorbar(ranked["strength"], y, xerr=error, fmt="o", color="#333333", capsize=3)
    bars.axvline(0, color="#999999", lw=0.8)
    bars.set_ylim(k, 0)
    bars.set_yticks([])
    bars.set_xlabel("Bradley-Terry strength\n(log-odds, 95% CI)", fontsize=9)
    bars.spines[["top", "right", "left"]].set_visible(False)
    figure.tight_layout()
    return FigureFiles(figure, description)


def appropriateness_figure(table: pd.DataFrame, description: str) -> FigureFiles:
    """Each condition's mean appropriateness score with its bootstrap 95 % interval (0: chance,
    +2: the matched motion always clearly preferred); * where the sign test finds a preference."""
    k = len(table)
    figure, axis = plt.subplots(figsize=(max(3.6, 1.0 * k + 1.6), 3.2))
    x = np.arange(k)
    error = [table["mas"] - table["mas_low"], table["mas_high"] - table["mas"]]
    palette = plt.get_cmap("tab10")
    colours = [COLOURS.get(c, palette(i % 10)) for i, c in enumerate(table["condition"])]
    axis.bar(x, table["mas"], 0.6, yerr=error, capsize=3, color=colours)
    for i, row in enumerate(table.itertuples()):
        if row.significant:
            axis.text(i, max(row.mas_high, 0) + 0.08, "*", ha="center", fontsize=13)
    axis.axhline(0, color="#666666", lw=0.8)
    axis.set_xticks(x, table["condition"], rotation=30, ha="right", fontsize=9)
    axis.set_ylim(-2, 2)
    axis.set_ylabel("mean appropriateness score\n(+2 matched clearly preferred)", fontsize=9)
    axis.spines[["top", "right"]].set_visible(False)
    figure.tight_layout()
    return FigureFiles(figure, description)


def measures_figure(
    clips: pd.DataFrame,
    table: pd.DataFrame,
    measures: tuple[str, ...],
    description: str,
) -> FigureFiles:
    """A scatter a measure: each clip's measure against its mean rating, a colour a condition,
    Kendall's tau in the title."""
    taus = table[table["level"] == "clip"].set_index("measure")["tau"]
    conditions = list(dict.fromkeys(clips["condition"]))
    palette = plt.get_cmap("tab10")
    columns = 3
    rows = int(np.ceil(len(measures) / columns))
    with plt.rc_context({"font.size": 9, "pdf.fonttype": 42}):
        figure, axes = plt.subplots(rows, columns, figsize=(9, 2.6 * rows), squeeze=False)
        for ax, measure in zip(axes.ravel(), measures, strict=False):
            for k, condition in enumerate(conditions):
                mine = clips[clips["condition"] == condition]
                ax.scatter(
                    mine[measure], mine["mean_rating"], s=18, color=palette(k), label=condition
                )
            ax.set_title(
                f"{measure.replace('_', ' ')} (tau {taus.get(measure, np.nan):+.2f})", fontsize=9
            )
            ax.set_ylim(0.8, 5.2)
            ax.spines[["top", "right"]].set_visible(False)
        for ax in axes.ravel()[len(measures) :]:
            ax.axis("off")
        for ax in axes[:, 0]:
            ax.set_ylabel("mean rating")
        axes[0, 0].legend(frameon=False, fontsize=8)
        figure.tight_layout()
        return FigureFiles(figure, description)


def mos_figure(table: pd.DataFrame, midpoint: float, description: str) -> FigureFiles:
    """Per piece, the mean opinion score with its 95 % interval, the scale's midpoint dashed,
    * where the piece's ratings differ from it (a one-condition study)."""
    pieces = list(table["piece"])
    figure, axis = plt.subplots(figsize=(max(6.0, 0.45 * len(pieces) + 1.5), 3.6))
    x = np.arange(len(pieces))
    error = np.vstack([table["mos"] - table["mos_low"], table["mos_high"] - table["mos"]])
    colour = COLOURS.get(str(table["condition"].iloc[0]), plt.get_cmap("tab10")(1))
    axis.bar(x, table["mos"], 0.7, yerr=np.nan_to_num(error), capsize=2, color=colour)
    axis.axhline(midpoint, color="0.3", linestyle="--", linewidth=1)
    for i, row in enumerate(table.itertuples()):
        if row.significant:
            axis.text(i, 5.15, "*", ha="center", va="bottom", fontsize=13)
    axis.set_xticks(x, pieces, rotation=45, ha="right", fontsize=9)
    axis.set_yticks(range(1, 6), SCALE, fontsize=8)
    axis.set_ylim(1, 5.6)
    axis.set_ylabel("mean opinion score")
    axis.spines[["top", "right"]].set_visible(False)
    return FigureFiles(figure, description)
