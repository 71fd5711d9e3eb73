"""Side-by-side designs: which of two clips a participant preferred, and how strongly.

Every answer is one of five, 1 = "left clearly" ... 3 = "no preference" ... 5 = "right clearly".

``preference`` (two systems, or a system and the recorded motion, on the same excerpt and audio):
per pair of conditions the *preference share* of the first (its wins plus half the ties, over
all answers), a two-sided sign (binomial) test of its wins against its losses (ties left out),
Holm-corrected over the pairs; and Bradley-Terry strengths of every condition, a logistic
regression fitted by maximum likelihood with a weak prior (:data:`PRIOR`; a tie counts as half
a win for each side; the tests check it against ``choix``), with 95 % percentile intervals from
a bootstrap over participants (a participant's answers resampled together). Strengths are log-odds, centred on their mean: the chance that ``a`` is preferred to
``b`` is ``1 / (1 + exp(s_b - s_a))``.

``appropriateness`` (one system at a time: the motion made for the excerpt that plays, against
the same system's motion made for another excerpt): each answer scored towards the matched
motion, +2 (clearly matched) ... 0 ... -2 (clearly mismatched); the *mean appropriateness score*
(MAS, 0 = chance) per condition with a participant bootstrap 95 % interval and a two-sided sign
test of matched against mismatched preferences, and the matched clip's preference share.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd
from scipy.stats import binomtest

from m2p_eval.analysis.corrections import adjust

#: Bootstrap resamples of the participants, for the strengths' and MAS intervals.
BOOTSTRAP = 2000

PAIR_COLUMNS = (
    "first",
    "second",
    "n",
    "first_wins",
    "ties",
    "second_wins",
    "first_share",
    "p_value",
    "p_holm",
    "significant",
)
STRENGTH_COLUMNS = ("condition", "strength", "strength_low", "strength_high", "answers")
DIFFERENCE_COLUMNS = (
    "first",
    "second",
    "difference",
    "difference_low",
    "difference_high",
    "prob_above_zero",
    "significant",
)
MAS_COLUMNS = (
    "condition",
    "n",
    "mas",
    "mas_low",
    "mas_high",
    "matched_wins",
    "ties",
    "mismatched_wins",
    "matched_share",
    "p_value",
    "p_adjusted",
    "significant",
)


def outcomes(frame: pd.DataFrame) -> pd.DataFrame:
    """Per answer: ``winner``, ``loser`` (the conditions; for a tie, left and right) and
    ``tie``, from ``left_condition``, ``right_condition`` and ``rating`` (1-5)."""
    left_wins = frame["rating"] < 3
    tie = frame["rating"] == 3
    winner = np.where(left_wins | tie, frame["left_condition"], frame["right_condition"])
    loser = np.where(left_wins | tie, frame["right_condition"], frame["left_condition"])
    return frame.assign(winner=winner, loser=loser, tie=tie.to_numpy())


def pair_table(frame: pd.DataFrame, order: list[str], alpha: float) -> pd.DataFrame:
    """Every pair of conditions (in ``order``) that was compared: shares and sign tests.

    Columns: ``first, second, n`` (answers), ``first_wins, ties, second_wins``,
    ``first_share`` (0-1, a tie half a win), ``p_value`` (two-sided sign test, SciPy's
    ``binomtest``, ties left out), ``p_holm`` (Holm over the pairs), ``significant``.

    >>> import pandas as pd
    >>> answers = pd.DataFrame({"participant_id": [f"p{k}" for k in range(6)],
    ...     "piece": "piece1", "left_condition": "human", "right_condition": "beats",
    ...     "rating": [1, 2, 1, 4, 2, 1]})  # 1, 2: the left (human) preferred
    >>> pair_table(answers, ["human", "beats"], 0.05)[["first_wins", "second_wins", "p_value"]]
       first_wins  second_wins  p_value
    0           5            1  0.21875
    """
    done = outcomes(frame)
    rows = []
    for first, second in combinations(order, 2):
        these = done[
            ((done["winner"] == first) & (done["loser"] == second))
            | ((done["winner"] == second) & (done["loser"] == first))
        ]
        if these.empty:
            continue
        ties = int(these["tie"].sum())
        first_wins = int(((these["winner"] == first) & ~these["tie"]).sum())
        second_wins = len(these) - ties - first_wins
        decisive = first_wins + second_wins
        p = binomtest(first_wins, decisive, 0.5).pvalue if decisive else 1.0
        rows.append(
            {
                "first": first,
                "second": second,
                "n": len(these),
                "first_wins": first_wins,
                "ties": ties,
                "second_wins": second_wins,
                "first_share": (first_wins + ties / 2) / len(these),
                "p_value": float(p),
            }
        )
    table = pd.DataFrame(
        rows, columns=[c for c in PAIR_COLUMNS if c not in ("p_holm", "significant")]
    )
    table["p_holm"] = adjust(table["p_value"].to_numpy(), "holm") if len(table) else []
    table["significant"] = table["p_holm"] < alpha
    return table[list(PAIR_COLUMNS)]


def win_matrix(done: pd.DataFrame, order: list[str]) -> np.ndarray:
    """``W[i, j]``: how often condition ``i`` was preferred to ``j`` (a tie: half each way)."""
    index = {c: i for i, c in enumerate(order)}
    wins = np.zeros((len(order), len(order)))
    for winner, loser, tie in done[["winner", "loser", "tie"]].itertuples(index=False):
        w, lose = index[winner], index[loser]
        if tie:
            wins[w, lose] += 0.5
            wins[lose, w] += 0.5
        else:
            wins[w, lose] += 1.0
    return wins


#: The strengths' weak Gaussian prior: ``PRIOR * sum(s ** 2)`` is added to the negative
#: log-likelihood, so that a condition that never lost (or never won) still gets a finite
#: strength; with tens of answers per condition it moves an estimate by well under 0.01.
PRIOR = 0.01


def bradley_terry(wins: np.ndarray) -> np.ndarray:
    """Bradley-Terry log-strengths (mean 0) of a win matrix: the minimum of
    ``sum_ij W_ij log(1 + exp(s_j - s_i)) + PRIOR * sum_i s_i ** 2`` (a logistic regression)."""
    from scipy.optimize import minimize

    def objective(s: np.ndarray) -> tuple[float, np.ndarray]:
        margin = s[:, None] - s[None, :]  # s_i - s_j
        loss = float(np.sum(wins * np.logaddexp(0.0, -margin))) + PRIOR * float(s @ s)
        pull = wins * (1.0 / (1.0 + np.exp(margin)))  # W_ij * P(j beats i)
        gradient = -pull.sum(axis=1) + pull.sum(axis=0) + 2 * PRIOR * s
        return loss, gradient

    fit = minimize(
        objective, np.zeros(len(wins)), jac=True, method="L-BFGS-B", options={"gtol": 1e-10}
    )
    return fit.x - fit.x.mean()


def strengths(frame: pd.DataFrame, order: list[str], seed: int) -> pd.DataFrame:
    """Bradley-Terry strengths (Bradley and Terry 1952; log-odds, centred on 0, with the weak
    prior :data:`PRIOR`) with participant-bootstrap 95 % percentile intervals (``seed``).

    Columns: ``condition, strength, strength_low, strength_high`` (log-odds), ``answers`` (the
    answers that compared the condition with another).

    >>> import pandas as pd
    >>> answers = pd.DataFrame({"participant_id": [f"p{k}" for k in range(6) for _ in range(2)],
    ...     "piece": "piece1", "left_condition": ["human", "beats"] * 6,
    ...     "right_condition": ["beats", "human"] * 6,
    ...     "rating": [1, 5, 2, 4, 1, 4, 4, 2, 1, 5, 2, 5]})  # the human half preferred 10 of 12
    >>> strengths(answers, ["human", "beats"], seed=0)[["condition", "strength", "answers"]]
      condition  strength  answers
    0     human  0.799935       12
    1     beats -0.799935       12
    """
    return fit_strengths(frame, order, seed)[0]


def fit_strengths(
    frame: pd.DataFrame, order: list[str], seed: int
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(:func:`strengths`' table, the differences between them): one bootstrap of the
    participants (``seed``) gives both.

    The differences: one row a pair of conditions in ``order`` (as :func:`pair_table`'s),
    ``difference`` = strength of ``first`` - strength of ``second`` (log-odds: the log odds that
    ``first`` is preferred), ``difference_low, difference_high`` (its participant-bootstrap 95 %
    percentile interval), ``prob_above_zero`` (the share of resamples in which it is above 0),
    ``significant`` (the interval excludes 0).

    >>> import pandas as pd
    >>> answers = pd.DataFrame({"participant_id": [f"p{k}" for k in range(6) for _ in range(2)],
    ...     "piece": "piece1", "left_condition": ["human", "beats"] * 6,
    ...     "right_condition": ["beats", "human"] * 6,
    ...     "rating": [1, 5, 2, 4, 1, 4, 4, 2, 1, 5, 2, 5]})
    >>> fit_strengths(answers, ["human", "beats"], seed=0)[1][["first", "second", "difference"]]
       first second  difference
    0  human  beats    1.599869
    """
    done = outcomes(frame)
    estimate = bradley_terry(win_matrix(done, order))
    draws = _bootstrap(done, order, seed)
    low, high = np.percentile(draws, [2.5, 97.5], axis=0)
    answers = [int(((done["winner"] == c) | (done["loser"] == c)).sum()) for c in order]
    fitted = pd.DataFrame(
        {
            "condition": order,
            "strength": estimate,
            "strength_low": low,
            "strength_high": high,
            "answers": answers,
        }
    )[list(STRENGTH_COLUMNS)]
    return fitted, _differences(order, estimate, draws)


def _bootstrap(done: pd.DataFrame, order: list[str], seed: int) -> np.ndarray:
    """Strengths refitted to :data:`BOOTSTRAP` resamples of the participants (resamples that
    leave a condition unlinked to the others dropped): (resamples, conditions)."""
    per_person = np.array(
        [win_matrix(group, order) for _, group in done.groupby("participant_id", sort=True)]
    )
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(BOOTSTRAP):
        wins = per_person[rng.integers(0, len(per_person), len(per_person))].sum(axis=0)
        if _connected(wins + wins.T > 0):  # a resample may leave a condition out
            draws.append(bradley_terry(wins))
    return np.array(draws)


def _differences(order: list[str], estimate: np.ndarray, draws: np.ndarray) -> pd.DataFrame:
    """Every pair's strength difference with its bootstrap interval (see fit_strengths)."""
    rows = []
    for (i, first), (j, second) in combinations(enumerate(order), 2):
        resampled = draws[:, i] - draws[:, j]
        low, high = np.percentile(resampled, [2.5, 97.5])
        rows.append(
            {
                "first": first,
                "second": second,
                "difference": float(estimate[i] - estimate[j]),
                "difference_low": float(low),
                "difference_high": float(high),
                "prob_above_zero": float((resampled > 0).mean()),
                "significant": bool(low > 0 or high < 0),
            }
        )
    return pd.DataFrame(rows, columns=list(DIFFERENCE_COLUMNS))


def _connected(compared: np.ndarray) -> bool:
    """Whether every condition is linked to every other by comparisons."""
    from scipy.sparse.csgraph import connected_components

    return connected_components(compared, directed=False)[0] == 1


def appropriateness_scores(frame: pd.DataFrame) -> pd.Series:
    """Each answer's score towards the matched motion: +2 clearly matched ... -2 (``matched_side``
    says which side showed the motion made for the excerpt that plays)."""
    towards_right = frame["rating"] - 3
    return pd.Series(
        np.where(frame["matched_side"] == "right", towards_right, -towards_right),
        index=frame.index,
    )


def mas_table(
    frame: pd.DataFrame, order: list[str], alpha: float, correction: str, seed: int
) -> pd.DataFrame:
    """Per condition (system): the mean appropriateness score (MAS, the GENEA challenges'
    measure: -2 to +2, 0 = chance) with a participant-bootstrap 95 % interval, the matched
    clip's share, a two-sided sign test of matched against mismatched preferences (SciPy's
    ``binomtest``, ties left out), corrected over the conditions (``correction``).

    Columns: ``condition, n`` (answers), ``mas, mas_low, mas_high``, ``matched_wins, ties,
    mismatched_wins``, ``matched_share`` (0-1, a tie half a win), ``p_value, p_adjusted,
    significant``.

    >>> import pandas as pd
    >>> answers = pd.DataFrame({"participant_id": [f"p{k}" for k in range(8)],
    ...     "piece": "piece1", "condition": "beats", "left_condition": "beats",
    ...     "right_condition": "beats", "matched_side": ["left", "right"] * 4,
    ...     "rating": [1, 5, 2, 4, 1, 3, 2, 5]})  # the matched side chosen 7 times, a tie once
    >>> table = mas_table(answers, ["beats"], 0.05, "holm", seed=0)
    >>> table[["condition", "n", "mas", "matched_wins", "mismatched_wins", "p_value"]]
      condition  n    mas  matched_wins  mismatched_wins   p_value
    0     beats  8  1.375             7                0  0.015625
    """
    scored = frame.assign(score=appropriateness_scores(frame))
    rng = np.random.default_rng(seed)
    rows = []
    for condition in order:
        these = scored[scored["condition"] == condition]
        if these.empty:
            continue
        totals = these.groupby("participant_id")["score"].agg(["sum", "count"])
        sums, counts = totals["sum"].to_numpy(float), totals["count"].to_numpy(float)
        picks = rng.integers(0, len(sums), (BOOTSTRAP, len(sums)))
        boot = sums[picks].sum(axis=1) / counts[picks].sum(axis=1)
        matched = int((these["score"] > 0).sum())
        mismatched = int((these["score"] < 0).sum())
        ties = len(these) - matched - mismatched
        decisive = matched + mismatched
        rows.append(
            {
                "condition": condition,
                "n": len(these),
                "mas": float(these["score"].mean()),
                "mas_low": float(np.percentile(boot, 2.5)),
                "mas_high": float(np.percentile(boot, 97.5)),
                "matched_wins": matched,
                "ties": ties,
                "mismatched_wins": mismatched,
                "matched_share": (matched + ties / 2) / len(these),
                "p_value": float(binomtest(matched, decisive, 0.5).pvalue) if decisive else 1.0,
            }
        )
    table = pd.DataFrame(rows)
    table["p_adjusted"] = adjust(table["p_value"].to_numpy(), correction)
    table["significant"] = table["p_adjusted"] < alpha
    return table[list(MAS_COLUMNS)]
