"""``m2p-eval experiment objective``: the training objectives compared on held-out pieces.

Every objective of :data:`~m2p_eval.model.config.OBJECTIVES` (or those named) is trained with
the same seed, data and validation split on every piece but the held-out ones (the last two in
sorted order, as the latency experiment; one with ``--quick``), and its generated motion of the
held-out takes is measured against the recorded motion: MAE, the speed ratios of the head and
wrists, the motion energy ratio, the FGD (an encoder trained on the training takes' recorded
motion, with the same seed), beat and onset alignment, diversity, and the wrists' following of
the keyboard. The first held-out take is also generated online, note by note, and compared with
offline generation.

The goal (:data:`GOAL`) a livelier objective should meet against the paper's: speed ratios of
head and both wrists within 0.8-1.25, the energy ratio within 0.8-1.2, a lower FGD, a beat
alignment closer to the recorded motion's (the mean absolute difference of the four alignment
scores, generated against recorded), and a MAE at most 10 % above the paper's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import pandas as pd
from tqdm import tqdm

from m2p_eval.data.takes import TakeData
from m2p_eval.errors import InputError
from m2p_eval.evaluation.evaluate import evaluate_takes
from m2p_eval.evaluation.field_measures import ALIGN_FIELDS
from m2p_eval.model.config import MOTION_TERMS, OBJECTIVES, with_objective
from m2p_eval.model.offline import generate_normalized
from m2p_eval.model.train import split_validation, train_model

SPEED_JOINTS = ("head", "r_wrist", "l_wrist")
GOAL = {
    "speed_ratio": (0.8, 1.25),  # head and both wrists
    "energy_ratio": (0.8, 1.2),
    "mae_vs_paper": 1.10,  # at most
}
GOAL_TEXT = (
    "speed ratios of head and wrists in 0.8-1.25, energy ratio in 0.8-1.2, FGD below the "
    "paper's, beat alignment closer to the recorded motion's than the paper's, MAE at most "
    "10 % above the paper's"
)


def held_out_pieces(
    data: Sequence[TakeData], quick: bool, chosen: Sequence[str] | None = None
) -> list[str]:
    """The pieces tested on: ``chosen``, else the last two in sorted order (the last one when
    ``quick``)."""
    pieces = sorted({d.take.piece for d in data})
    if chosen:
        if set(chosen) >= set(pieces):
            raise InputError("--pieces holds out every piece; expected some left to train on.")
        return sorted(set(chosen))
    if len(pieces) < 2:
        raise InputError("the objective experiment needs takes of at least two pieces.")
    return pieces[-1:] if quick else pieces[-2:]


def online_offline_difference(checkpoint, item: TakeData) -> float:
    """The largest difference (normalised units) between the take generated online, its notes
    fed one by one in time order, and generated offline."""
    from m2p_eval.model.online import OnlineGenerator, collect, stream_notes
    from m2p_eval.music.midi import read_midi

    metric = item.metric if checkpoint.config.use_beats else None
    offline = generate_normalized(checkpoint.model, checkpoint.settings, item.piano_roll, metric)
    notes = read_midi(item.take.midi).notes
    generator = OnlineGenerator(checkpoint, metric)
    online, _ = collect(stream_notes(generator, notes, end_s=item.n_frames / item.take.fps))
    if online.shape != offline.shape:
        return float("inf")
    return float(np.abs(online - offline).max())


def _alignment_gap(summary: dict) -> float:
    """Mean |generated - recorded| over the four alignment scores."""
    align = summary["beat_align"]
    return float(
        np.mean([abs(align[f"generated_{k}"] - align[f"recorded_{k}"]) for k in ALIGN_FIELDS])
    )


def _measures(summary: dict) -> dict:
    align = summary["beat_align"]
    wrists = summary["wrist_keyboard"]
    return {
        "mae": summary["mae"]["all"],
        **{f"speed_{joint}": summary["speed_ratio"][joint] for joint in SPEED_JOINTS},
        "speed_all": summary["speed_ratio"]["all"],
        "energy_ratio": summary["energy_ratio"]["all"],
        "accents_to_onsets": align["generated_accents_to_onsets"],
        "accents_to_beats": align["generated_accents_to_beats"],
        "alignment_gap": _alignment_gap(summary),
        "diversity_ratio": summary["diversity"]["ratio"],
        "wrist_keyboard_r": float(
            np.mean([wrists["generated_r_wrist"], wrists["generated_l_wrist"]])
        ),
    }


def _recorded_row(summary: dict) -> dict:
    """The recorded motion measured as the generated is (its ratios are 1 by definition)."""
    align = summary["beat_align"]
    wrists = summary["wrist_keyboard"]
    return {
        "objective": "recorded",
        "mae": 0.0,
        **{f"speed_{joint}": 1.0 for joint in SPEED_JOINTS},
        "speed_all": 1.0,
        "energy_ratio": 1.0,
        "fgd": 0.0,
        "accents_to_onsets": align["recorded_accents_to_onsets"],
        "accents_to_beats": align["recorded_accents_to_beats"],
        "alignment_gap": 0.0,
        "diversity_ratio": 1.0,
        "wrist_keyboard_r": float(
            np.mean([wrists["recorded_r_wrist"], wrists["recorded_l_wrist"]])
        ),
    }


def objective_experiment(
    data: Sequence[TakeData],
    train_config,
    model_config,
    names: Sequence[str] | None = None,
    quick: bool = False,
    progress: bool = True,
    held_out: Sequence[str] | None = None,
) -> pd.DataFrame:
    """One row the recorded motion, then one an objective (the paper's first), with the goal's
    checks (``meets_goal``) for every objective but the paper's."""
    from m2p_eval.evaluation.fgd import fgd, train_encoder

    names = list(names or OBJECTIVES)
    if "paper" not in names:
        names.insert(0, "paper")  # the goal is measured against it
    names.sort(key=lambda n: n != "paper")
    held = held_out_pieces(data, quick, held_out)
    train = [d for d in data if d.take.piece not in held]
    test = [d for d in data if d.take.piece in held]
    if quick:
        train_config = replace(train_config, epochs=min(train_config.epochs, 4))
    encoder, _ = train_encoder(
        [d.target for d in train],
        model_config.fps,
        seed=train_config.seed,
        epochs=10 if quick else 30,
        progress=progress,
    )
    fit, validation = split_validation(train, train_config.seed)
    rows = []
    for name in tqdm(names, desc="objectives", unit="objective", disable=not progress):
        config = with_objective(train_config, name)
        checkpoint = train_model(
            fit, validation, model_config, config, progress=progress, description=name
        )
        generated: list[np.ndarray] = []
        summary, _, _ = evaluate_takes(checkpoint, test, keep=generated)
        if not rows:
            rows.append(_recorded_row(summary))
        rows.append(
            {
                "objective": name,
                **{term: getattr(config, term) for term in MOTION_TERMS},
                **_measures(summary),
                "fgd": fgd(encoder, [d.target for d in test], generated),
                "online_max_difference": online_offline_difference(checkpoint, test[0]),
                "best_epoch": checkpoint.history["best_epoch"],
            }
        )
    table = pd.DataFrame(rows)
    columns = [
        "objective",
        *MOTION_TERMS,
        "mae",
        "mae_vs_paper",
        *[f"speed_{j}" for j in SPEED_JOINTS],
        "speed_all",
        "energy_ratio",
        "fgd",
        "accents_to_onsets",
        "accents_to_beats",
        "alignment_gap",
        "diversity_ratio",
        "wrist_keyboard_r",
        "online_max_difference",
        "best_epoch",
        "meets_goal",
    ]
    paper = table[table["objective"] == "paper"].iloc[0]
    table["mae_vs_paper"] = table["mae"] / paper["mae"]
    table["meets_goal"] = [
        goal_failures(row, paper) == [] if row["objective"] not in ("recorded", "paper") else None
        for _, row in table.iterrows()
    ]
    table.attrs.update(held_out=held, train_takes=len(train), test_takes=len(test))
    return table[columns]


def goal_failures(row: pd.Series, paper: pd.Series) -> list[str]:
    """What of the goal a configuration's row misses against the paper's row (empty: all met)."""
    failures = []
    low, high = GOAL["speed_ratio"]
    for joint in SPEED_JOINTS:
        value = row[f"speed_{joint}"]
        if not low <= value <= high:
            failures.append(f"{joint} speed ratio {value:.2f}")
    low, high = GOAL["energy_ratio"]
    if not low <= row["energy_ratio"] <= high:
        failures.append(f"energy ratio {row['energy_ratio']:.2f}")
    if not row["fgd"] < paper["fgd"]:
        failures.append(f"FGD {row['fgd']:.3f} (paper {paper['fgd']:.3f})")
    if not row["alignment_gap"] < paper["alignment_gap"]:
        failures.append(
            f"alignment gap {row['alignment_gap']:.3f} (paper {paper['alignment_gap']:.3f})"
        )
    if not row["mae"] <= GOAL["mae_vs_paper"] * paper["mae"]:
        failures.append(f"MAE {row['mae'] / paper['mae']:.2f} x the paper's")
    return failures
