"""Every design's report says how many participants were flagged and what its conclusion is
without them: the counts in that sentence are those of the same analysis run on the honest
participants' ratings alone and on everyone's, each from its own file."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from m2p_eval.analysis import AnalysisSettings, analyze, write
from tests.analysis.test_comparisons import _preference_study
from tests.analysis.test_mixed import simulate

pytestmark = pytest.mark.slow  # nine analyses, with their bootstraps and figures

BOTS = [f"bot{k}" for k in range(4)]


def _appropriateness_study(seed: int = 4, people: int = 12) -> pd.DataFrame:
    """Two conditions whose matched motion is preferred 75 % and 50 % of the time."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(people):
        for piece in range(6):
            for condition, fits in (("beats", 0.75), ("nobeats", 0.5)):
                side = "left" if (p + piece) % 2 else "right"
                toward = int(rng.choice([1, 2])) * (1 if rng.random() < fits else -1)
                rating = 3 - toward if side == "left" else 3 + toward
                rows.append((f"p{p:02d}", f"piece{piece}", condition, side, rating))
    frame = pd.DataFrame(
        rows, columns=["participant_id", "piece", "condition", "matched_side", "rating"]
    )
    return frame.assign(left_condition=frame.condition, right_condition=frame.condition)


def _with_bots(honest: pd.DataFrame, answer) -> pd.DataFrame:
    """Four bots that copy the first honest participant's trials, answer each with
    ``answer(row)`` (all alike, to move the conclusion) and fail the attention check."""
    first = honest[honest.participant_id == honest.participant_id.iloc[0]]
    rated = first.assign(rating=[answer(row) for row in first.itertuples()])
    bots = [rated.assign(participant_id=bot, checks_failed=1) for bot in BOTS]
    return pd.concat([honest.assign(checks_failed=0), *bots], ignore_index=True)


ORDER = ["human", "beats", "nobeats"]


def _for_human(row) -> int:
    return 5 if row.condition == "human" else 1


def _for_the_weaker(row) -> int:  # the side whose condition is later in ORDER, clearly
    weaker_left = ORDER.index(row.left_condition) > ORDER.index(row.right_condition)
    return 1 if weaker_left else 5


def _for_the_matched(row) -> int:
    return 1 if row.matched_side == "left" else 5


def _several(table: dict) -> str:
    pieces = table["friedman.csv"]
    return f"conditions differ for {pieces.loc[pieces.significant, 'piece'].nunique()} of {len(pieces)} pieces"


def _preference(table: dict) -> str:
    pairs = table["preference.csv"]
    return f"{int(pairs.significant.sum())} of {len(pairs)} pairs of conditions differ"


def _appropriateness(table: dict) -> str:
    mas = table["appropriateness.csv"]
    good = int((mas.significant & (mas.mas > 0)).sum())
    return f"the matched motion preferred for {good} of {len(mas)} conditions"


STUDIES = {
    "several conditions": (
        lambda: simulate(
            2, {"human": 0.0, "beats": -0.2, "nobeats": -0.6}, participants=10, pieces=4
        ),
        _for_human,
        _several,
    ),
    "preference": (
        lambda: _preference_study(seed=1, people=10).assign(piece="piece1"),
        _for_the_weaker,
        _preference,
    ),
    "appropriateness": (
        lambda: _appropriateness_study(people=6),
        _for_the_matched,
        _appropriateness,
    ),
}


@pytest.mark.parametrize("design", list(STUDIES))
def test_the_report_says_the_conclusion_without_the_flagged(design, tmp_path):
    make, answer, conclusion = STUDIES[design]
    honest = make()
    everyone = _with_bots(honest, answer)
    (tmp_path / "all.csv").write_text(everyone.to_csv(index=False))
    (tmp_path / "honest.csv").write_text(honest.to_csv(index=False))
    result = analyze(tmp_path / "all.csv", AnalysisSettings())
    assert sorted(result.flags["participant_id"]) == BOTS
    alone = analyze(tmp_path / "honest.csv", AnalysisSettings())
    assert not len(alone.flags) and not alone.results["flagged_conclusion"]
    expected = (
        f"4 participant(s) flagged; with them excluded the conclusion is "
        f"{conclusion(alone.tables)}; with them, {conclusion(result.tables)}"
    )
    assert result.results["flagged_conclusion"] == expected
    assert conclusion(alone.tables) != conclusion(result.tables)  # the bots moved it
    assert expected in result.console
    write(result, tmp_path / "out")
    assert expected + "." in (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
