"""Side-by-side stimuli: the two halves of each clip of a preference or appropriateness study.

``preference``: for every piece and every pair of conditions, the two conditions' motion of the
piece's one excerpt, over its one audio track; each pair in both arrangements (a left and b
right, b left and a right), so that the survey can give each participant either.

``appropriateness``: for every piece and condition, that condition's motion made for the
excerpt that plays (*matched*) beside the same condition's motion made for the excerpt of a
*partner* piece (*mismatched*), over the excerpt's own audio; both arrangements again. The
partner rule: pieces are sorted by the tempo of their excerpt (beats a minute, from the median
interval between the beats inside it; the piece's beat file, else its MIDI's metre), then
neighbours swap motions in pairs (1st with 2nd, 3rd with 4th, ...); with an odd number of
pieces the last three rotate (a -> b -> c -> a). So each mismatched motion comes from an excerpt
of the same length (every clip has ``clip_s``) and the nearest tempo there is.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import replace
from itertools import combinations

import numpy as np

from m2p_eval.music.beats import Beats
from m2p_eval.study import ManifestRow, Study, derived_id


def excerpt_tempo_bpm(beats: Beats, start_s: float, duration_s: float) -> float:
    """Beats a minute inside [start_s, start_s + duration_s] (the whole piece's where the
    excerpt holds fewer than two beats; 0 where there are none)."""
    times = np.asarray(beats.times_s, float)
    inside = times[(times >= start_s) & (times <= start_s + duration_s)]
    for chosen in (inside, times):
        if len(chosen) >= 2:
            return float(60.0 / np.median(np.diff(chosen)))
    return 0.0


def tempo_partners(tempos: Mapping[str, float]) -> dict[str, str]:
    """Each piece's partner (never itself) by the rule above; needs at least two pieces."""
    ranked = sorted(tempos, key=lambda piece: (tempos[piece], piece))
    partners: dict[str, str] = {}
    pairs_end = len(ranked) - 3 if len(ranked) % 2 else len(ranked)
    for k in range(0, pairs_end, 2):
        a, b = ranked[k], ranked[k + 1]
        partners[a], partners[b] = b, a
    if len(ranked) % 2:
        a, b, c = ranked[-3:]
        partners[a], partners[b], partners[c] = b, c, a
    return partners


def pair_id(study: Study, piece: str, left: tuple[str, str], right: tuple[str, str]) -> str:
    """The id of one side-by-side clip: its piece, design and each half's (condition, source)."""
    return derived_id(study.name, study.seed, piece, study.design, *left, *right)


def pair_row(
    study: Study,
    base: ManifestRow,
    left: ManifestRow,
    right: ManifestRow,
    left_source: str = "",
    right_source: str = "",
) -> ManifestRow:
    """The manifest row of a clip of ``base``'s piece, excerpt and audio showing ``left``'s
    motion beside ``right``'s (each a one-motion row)."""
    sid = pair_id(study, base.piece, (left.condition, left_source), (right.condition, right_source))
    inputs = hashlib.sha256(
        json.dumps(
            [base.inputs_sha256, left.inputs_sha256, right.inputs_sha256, study.design, sid]
        ).encode()
    ).hexdigest()
    return replace(
        base,
        stimulus_id=sid,
        condition=left.condition,
        file=f"{sid}.mp4",
        inputs_sha256=inputs,
        right_condition=right.condition,
        left_source=left_source,
        right_source=right_source,
    )


Half = tuple[str, str]  # (piece, condition): whose motion a half shows


def plan_pairs(
    study: Study, singles: dict[Half, ManifestRow], partners: Mapping[str, str]
) -> list[tuple[ManifestRow, Half, Half]]:
    """Every side-by-side stimulus: (its row, the left half, the right half), from ``singles``,
    the one-motion row of each (piece, condition)."""
    plan = []
    for piece in (p.piece_id for p in study.pieces):
        base = singles[(piece, study.conditions[0])]
        if study.design == "preference":
            for a, b in combinations(study.conditions, 2):
                for left, right in (((piece, a), (piece, b)), ((piece, b), (piece, a))):
                    row = pair_row(study, base, singles[left], singles[right])
                    plan.append((row, left, right))
        else:
            partner = partners[piece]
            for condition in study.conditions:
                own, other = (piece, condition), (partner, condition)
                for left, right in ((own, other), (other, own)):
                    row = pair_row(study, base, singles[left], singles[right], left[0], right[0])
                    plan.append((row, left, right))
    return plan
