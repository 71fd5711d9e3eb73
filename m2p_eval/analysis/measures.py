"""The objective measures of every rated clip, and how they rank with its ratings.

``analyze results.csv --study study.toml`` recomputes each stimulus clip's motion as ``render``
drew it (:func:`m2p_eval.study.motion.stimulus_motions`: pixels, the clip's frames only) and
measures it alone, with :mod:`m2p_eval.evaluation.field_measures` (no recorded counterpart is
needed: every clip is measured the same way, its condition unknown to the measure):

- ``motion_energy``: the mean over joints of the mean squared speed (pixels^2/s^2);
- ``speed``: the skeleton's mean speed (pixels/s);
- ``accents_to_onsets``, ``onsets_to_accents``, ``accents_to_beats``, ``beats_to_accents``: the
  beat-align scores against the excerpt's note onsets and beats (0.1 s tolerance);
- ``diversity``: the mean distance between the clip's 1.5 s windows (pixels);
- ``r_wrist_keyboard``, ``l_wrist_keyboard``: each wrist's correlation with the pitch it plays.

Each measure's Kendall tau-b with the clips' mean ratings (over every clip rated; a bootstrap
95% interval over clips, 2000 resamples, seeded; SciPy's p-value) and, where there are three
or more conditions, with the conditions' mean ratings (over the conditions' mean measures).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from m2p_eval.errors import InputError

MEASURES = (
    "motion_energy",
    "speed",
    "accents_to_onsets",
    "onsets_to_accents",
    "accents_to_beats",
    "beats_to_accents",
    "diversity",
    "r_wrist_keyboard",
    "l_wrist_keyboard",
)
BOOTSTRAP = 2000


def clip_measures(study_path: str) -> pd.DataFrame:
    """One row a stimulus clip: stimulus_id, piece, condition, then every measure."""
    from m2p_eval.evaluation import field_measures as fm
    from m2p_eval.music.midi import read_midi
    from m2p_eval.music.piano_roll import piano_roll
    from m2p_eval.study import read_study
    from m2p_eval.study.motion import piece_beats, stimulus_motions

    study = read_study(study_path)
    pieces = {p.piece_id: p for p in study.pieces}
    performances: dict[str, tuple] = {}
    rows = []
    for row, poses in stimulus_motions(study):
        piece = pieces[row.piece]
        if row.piece not in performances:
            performance = read_midi(piece.midi)
            performances[row.piece] = (performance, piece_beats(piece, performance).times_s)
        performance, beats = performances[row.piece]
        start, end = row.start_s, row.start_s + row.duration_s
        notes = performance.notes.copy()
        notes[:, :2] -= start
        inside = (notes[:, 0] >= 0) & (notes[:, 0] < end - start)
        onsets = np.sort(notes[inside, 0])
        clip_beats = beats[(beats >= start) & (beats < end)] - start
        roll = piano_roll(notes[notes[:, 1] > 0], study.fps, len(poses))
        scores = fm.alignment(poses, study.fps, onsets, clip_beats)
        wrists = fm.wrist_keyboard(poses, roll)
        rows.append(
            {
                "stimulus_id": row.stimulus_id,
                "piece": row.piece,
                "condition": row.condition,
                "motion_energy": float(fm.energy_per_joint(poses, study.fps).mean()),
                "speed": float(fm.skeleton_speed(poses, study.fps).mean()),
                **scores,
                "diversity": fm.diversity(poses, study.fps),
                "r_wrist_keyboard": wrists["r_wrist"],
                "l_wrist_keyboard": wrists["l_wrist"],
            }
        )
    return pd.DataFrame(rows)


def _tau(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    keep = ~(np.isnan(x) | np.isnan(y))
    if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
        return float("nan"), float("nan")
    result = stats.kendalltau(x[keep], y[keep])
    return float(result.statistic), float(result.pvalue)


def tau_b_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Kendall's tau-b of each row pair of ``x`` and ``y`` (resamples x clips), vectorised:
    sum of sign products over pairs / sqrt(untied pairs in x * untied pairs in y); NaN where
    either row is constant."""
    out = np.empty(len(x))
    for start in range(0, len(x), 256):  # a block of rows at a time: (rows, n, n) arrays
        a, b = x[start : start + 256], y[start : start + 256]
        sx = np.sign(a[:, :, None] - a[:, None, :])
        sy = np.sign(b[:, :, None] - b[:, None, :])
        with np.errstate(invalid="ignore", divide="ignore"):
            out[start : start + 256] = (sx * sy).sum(axis=(1, 2)) / np.sqrt(
                (sx**2).sum(axis=(1, 2)) * (sy**2).sum(axis=(1, 2))
            )
    return out


def correlations(
    measured: pd.DataFrame, frame: pd.DataFrame, seed: int = 0
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Each measure's Kendall tau with the mean ratings: per clip (joined on piece and
    condition, as results from any tool have them) and, with three or more conditions, per
    condition (columns: measure, level, n, tau, ci_low, ci_high, p_value); and the clips with
    their measures, mean rating and number of ratings."""
    ratings = (
        frame.groupby(["piece", "condition"])["rating"]
        .agg(mean_rating="mean", n_ratings="size")
        .reset_index()
    )
    clips = measured.merge(ratings, on=["piece", "condition"], how="inner")
    if len(clips) < 3:
        raise InputError(
            f"--study: the ratings hold {len(ratings)} clips (pieces and conditions), "
            f"{len(clips)} of them the study's; expected at least 3 of the study's: give the "
            "study the ratings came from, or analyse without --study."
        )
    rng = np.random.default_rng(seed)
    rows = []
    y = clips["mean_rating"].to_numpy(float)
    for measure in MEASURES:
        x = clips[measure].to_numpy(float)
        tau, p = _tau(x, y)
        keep = ~(np.isnan(x) | np.isnan(y))
        if np.isnan(tau):
            boot = np.zeros(0)
        else:  # resample the clips that have the measure
            picks = rng.integers(0, keep.sum(), (BOOTSTRAP, keep.sum()))
            boot = tau_b_rows(x[keep][picks], y[keep][picks])
            boot = boot[~np.isnan(boot)]
        low, high = np.quantile(boot, [0.025, 0.975]) if len(boot) else (np.nan, np.nan)
        rows.append(
            {
                "measure": measure,
                "level": "clip",
                "n": int(len(clips)),
                "tau": tau,
                "ci_low": float(low),
                "ci_high": float(high),
                "p_value": p,
            }
        )
    conditions = clips.groupby("condition")[[*MEASURES, "mean_rating"]].mean()
    if len(conditions) >= 3:
        for measure in MEASURES:
            tau, p = _tau(
                conditions[measure].to_numpy(float), conditions["mean_rating"].to_numpy(float)
            )
            rows.append(
                {
                    "measure": measure,
                    "level": "condition",
                    "n": int(len(conditions)),
                    "tau": tau,
                    "ci_low": float("nan"),
                    "ci_high": float("nan"),
                    "p_value": p,
                }
            )
    return pd.DataFrame(rows), clips
