"""Per-piece pairing, corrections, equivalence and power, on small tables made here."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import false_discovery_control

from m2p_eval.analysis.corrections import adjust
from m2p_eval.analysis.human_vs_generated import overall, paired, per_piece, power_curve, tost
from m2p_eval.analysis.settings import AnalysisSettings
from m2p_eval.analysis.signed_rank import signed_rank


def _frame(pairs: dict[str, list[tuple[int, int]]]) -> pd.DataFrame:
    rows = []
    for piece, ratings in pairs.items():
        for k, (human, generated) in enumerate(ratings):
            rows += [
                {"participant_id": f"p{k}", "piece": piece, "condition": "human", "rating": human},
                {
                    "participant_id": f"p{k}",
                    "piece": piece,
                    "condition": "generated",
                    "rating": generated,
                },
            ]
    return pd.DataFrame(rows)


def test_adjustments_match_hand_computed_values_and_scipy():
    p = np.array([0.01, 0.04, 0.03, 0.005])
    # Holm: sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 -> 0.02, 0.03, 0.06, 0.04 -> running max
    assert np.allclose(adjust(p, "holm"), [0.03, 0.06, 0.06, 0.02])
    assert np.allclose(adjust(p, "bonferroni"), [0.04, 0.16, 0.12, 0.02])
    # Benjamini-Hochberg: p * 4 / rank = 0.02, 0.02, 0.04, 0.04 (ranks 2, 4, 3, 1), running min from the top
    assert np.allclose(adjust(p, "fdr_bh"), [0.02, 0.04, 0.04, 0.02])
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(0, 0.2, 16)
        assert np.allclose(adjust(q, "fdr_bh"), false_discovery_control(q))
    assert np.array_equal(adjust(p, "none"), p) and adjust([0.9, 0.8], "bonferroni").max() == 1.0


def test_each_piece_is_tested_on_its_own_pairs_with_its_own_method():
    frame = _frame(
        {
            "A": [(5, 1), (4, 1), (5, 2), (3, 1), (5, 3), (2, 1)],  # differences 4,3,3,2,2,1: ties
            "B": [(5, 4), (5, 3), (4, 1), (5, 1), (1, 5), (2, 2)],  # 1,2,3,4,-4,0: a tie and a zero
            "C": [(3, 3)] * 5,  # all equal
        }
    )
    frame = pd.concat(
        [
            frame,
            pd.DataFrame(
                [{"participant_id": "q", "piece": "D", "condition": "human", "rating": 5}]
            ),
        ]
    )
    frame = pd.concat([frame, _frame({"D": [(5, 4), (4, 2), (1, 4)]})])  # 1, 2, -3: exact
    table = per_piece(frame, AnalysisSettings()).set_index("piece")
    for piece, expected in {
        "A": [4, 3, 3, 2, 2, 1],
        "B": [1, 2, 3, 4, -4, 0],
        "D": [1, 2, -3],
    }.items():
        result = signed_rank(np.array(expected, float))
        assert (
            table.loc[piece, "p_value"] == result.p_value
            and table.loc[piece, "statistic"] == result.r_plus
        )
        assert table.loc[piece, "method"] == result.method
    assert (
        table.loc["D", "method"] == "exact" and table.loc["A", "method"] == "normal approximation"
    )
    assert table.loc["C", "p_value"] == 1.0 and "same rating" in table.loc["C", "note"]
    assert table.loc["D", "n_pairs"] == 3 and table.loc["D", "n_unpaired"] == 1
    assert table.loc["A", "mean_human"] == pytest.approx(4.0) and table.loc[
        "A", "sd_generated"
    ] == pytest.approx(np.std([1, 1, 2, 1, 3, 1], ddof=1))
    pieces, unpaired = paired(frame)
    assert unpaired == {"A": 0, "B": 0, "C": 0, "D": 1} and len(pieces["D"]) == 3


def test_equivalence_needs_evidence_not_just_no_difference():
    rng = np.random.default_rng(1)
    alike = rng.choice([-1, 0, 0, 0, 1], 200)
    assert tost(alike, 0.5, "wilcox", False) < 0.05
    assert tost(alike[:6], 0.5, "wilcox", False) > 0.05  # few raters: inconclusive
    assert tost(np.full(50, 2.0) + rng.choice([-1, 0, 1], 50), 0.5, "wilcox", False) > 0.5
    frame = _frame(
        {
            "same": [(3, 3), (4, 4), (3, 4), (4, 3)] * 30,
            "apart": [(5, 1), (4, 2), (5, 2)] * 10,
            "few": [(3, 4), (4, 3), (3, 3)],
        }
    )
    table = per_piece(frame, AnalysisSettings(equivalence_margin=0.5)).set_index("piece")
    assert list(table.loc[["same", "apart", "few"], "equivalence"]) == [
        "equivalent",
        "different",
        "inconclusive",
    ]


def test_power_is_alpha_without_an_effect_and_high_with_one():
    settings = AnalysisSettings(simulations=2000, seed=3)
    null = power_curve(np.array([-2, -1, -1, 0, 1, 1, 2], float), settings, grid=(30,))[0]
    assert 0.03 <= null <= 0.07  # the test keeps its level (ties and zeros included)
    strong = power_curve(np.array([0, 1, 1, 2, 2, 3], float), settings, grid=(8, 30))
    assert strong[0] < strong[1] and strong[1] > 0.99
    again = power_curve(np.array([0, 1, 1, 2], float), settings, grid=(10,))
    assert again == power_curve(np.array([0, 1, 1, 2], float), settings, grid=(10,))  # seeded


def test_overall_effect_and_answer_counts():
    frame = _frame({"A": [(5, 1), (4, 2), (3, 3)], "B": [(4, 2), (5, 5), (2, 1)]})
    result = overall(frame, AnalysisSettings())
    # per participant mean differences: p0 (4 + 2)/2 = 3, p1 (2 + 0)/2 = 1, p2 (0 + 1)/2 = 0.5
    assert result["participants"] == 3 and result["mean_difference"] == pytest.approx(1.5)
    assert result["p_value"] == signed_rank([3, 1, 0.5]).p_value
    assert result["answers"].loc["human"].tolist() == [0, 1, 1, 2, 2]
    assert result["answers"].loc["generated"].tolist() == [2, 2, 1, 0, 1]
