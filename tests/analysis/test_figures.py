"""The figures' piece names: level where they fit, slanted where they would overlap."""

from __future__ import annotations

import itertools

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from m2p_eval.analysis.figures import piece_ticks  # noqa: E402


def _axes(names: list[str]):
    """The paper-style figure's axes for ``names`` (6.5 x 3.6 in, as figure3 draws six)."""
    figure, ax = plt.subplots(figsize=(6.5, 3.6))
    ax.set_xlim(-0.6, len(names) - 0.4)
    return figure, ax


def _overlaps_when_level(names: list[str]) -> int:
    """How many neighbouring names overlap drawn level (measured after drawing)."""
    figure, ax = _axes(names)
    try:
        ax.set_xticks(np.arange(len(names)), names)
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        boxes = sorted(
            (t.get_window_extent(renderer) for t in ax.get_xticklabels()), key=lambda b: b.x0
        )
        return int(sum(a.x1 > b.x0 for a, b in itertools.pairwise(boxes)))
    finally:
        plt.close(figure)


@pytest.mark.parametrize(
    ("names", "slanted"),
    [
        (["P1", "P2", "P3", "P4", "P5", "P6"], False),
        (["bach", "chopin", "satie", "liszt", "ravel", "haydn"], False),
        ([f"Chopin_Etude_{k}" for k in range(6)], True),
        ([f"Bach_bwv_{846 + k}" for k in range(6)], True),
    ],
)
def test_six_piece_names_are_level_unless_they_would_overlap(names, slanted):
    """Six pieces: short names stay level; names that would overlap level are slanted."""
    assert (_overlaps_when_level(names) > 0) is slanted
    figure, ax = _axes(names)
    try:
        assert piece_ticks(ax, np.arange(len(names)), names) is slanted
        rotations = {label.get_rotation() for label in ax.get_xticklabels()}
        assert rotations == ({45.0} if slanted else {0.0})
    finally:
        plt.close(figure)
