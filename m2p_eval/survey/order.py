"""Each participant's own order of clips, drawn once at enrolment and stored.

The order is reproducible: the generator is seeded by the study's name and seed and the
participant's id, so the same participant of the same study always gets the same order.

With ``[survey] clips_per_participant = N`` a participant rates a balanced subset of the stimuli
instead of every one: the study's cells (piece, condition) are laid out as a Latin square, row
``r`` pairing the ``i``-th piece with condition ``(i + r) mod C``, rows one after the other; the
participant in assignment slot ``k`` (given at enrolment, :meth:`~.storage.Store.enrol`) takes
the ``N`` cells from position ``k * N`` on, cyclically. ``N`` consecutive cells never repeat a
piece (``N`` is at most the number of pieces), every participant gets each condition about
``N / C`` times, and every ``P * C / gcd(N, P * C)`` slots cover every cell equally often.
"""

from __future__ import annotations

import math
import secrets

import numpy as np

from m2p_eval.study.seeding import study_hex, study_rng
from m2p_eval.survey.config import Clip, SurveyConfig

MAX_DRAWS = 100_000


def participant_rng(config: SurveyConfig, participant_id: str) -> np.random.Generator:
    """The generator of one participant's order (practice, trials, checks' places)."""
    return study_rng(config.study.name, config.study.seed, participant_id)


def participant_id_for(config: SurveyConfig, prolific_pid: str) -> str:
    """A new participant's id (16 hex digits): drawn at random, or, given a Prolific id (with
    ``[survey] ids_from_prolific``), derived from it and the study's name and seed, so that the
    same people (the demo's simulated raters) get the same orders when a study is run again.
    Derived ids can be linked to Prolific ids by whoever knows the study's name and seed: real
    studies keep random ones."""
    if not prolific_pid:
        return secrets.token_hex(8)
    return study_hex(config.study.name, config.study.seed, "prolific", prolific_pid)


def _apart(order: list[Clip], before: str) -> bool:
    """No two clips of one piece next to each other (nor the first after a practice of it)."""
    pieces = [before] + [c.piece for c in order]
    return all(a != b for a, b in zip(pieces, pieces[1:], strict=False))


def latin_cells(config: SurveyConfig) -> list[Clip]:
    """The study's stimuli in Latin-square order: row ``r`` pairs the ``i``-th piece (in an order
    drawn with the study's seed) with the ``(i + r) mod C``-th condition."""
    grid = config.cells
    pieces = sorted({piece for piece, _ in grid})
    drawn = study_rng(config.study.name, config.study.seed, "pieces").permutation(len(pieces))
    pieces = [pieces[i] for i in drawn]
    conditions = sorted({cell for _, cell in grid})
    n_conditions = len(conditions)
    return [
        (piece, conditions[(i + row) % n_conditions])
        for row in range(n_conditions)
        for i, piece in enumerate(pieces)
    ]


def balanced_subset(config: SurveyConfig, slot: int) -> list[tuple[str, str]]:
    """The (piece, cell)s of assignment slot ``slot`` (0, 1, ...): ``clips_per_participant``."""
    cells = latin_cells(config)
    n = config.survey.clips_per_participant
    return [cells[(slot * n + k) % len(cells)] for k in range(n)]


def _one_of(clips: list[Clip], rng: np.random.Generator) -> Clip:
    return clips[0] if len(clips) == 1 else clips[int(rng.integers(len(clips)))]


def slots_per_cycle(config: SurveyConfig) -> int:
    """Slots after which every cell has been given equally often."""
    cells = len(config.cells)
    return cells // math.gcd(config.survey.clips_per_participant, cells)


def draw_sequence(config: SurveyConfig, participant_id: str, slot: int = 0) -> list[Clip]:
    """Practice clip(s) first, then the stimuli (every one, or slot ``slot``'s balanced subset)
    once in random order, with the attention checks at random places among them (never first,
    never two in a row)."""
    rng = participant_rng(config, participant_id)
    pool = config.of_kind("practice")
    practice = [pool[i] for i in rng.choice(len(pool), config.n_practice, replace=False)]
    if not (config.side_by_side or config.survey.clips_per_participant):
        trials = config.of_kind("trial")  # every clip (drawn as it always was)
    else:  # one clip a cell; a side-by-side pair in either arrangement, at random
        chosen = (
            balanced_subset(config, slot) if config.survey.clips_per_participant else config.cells
        )
        trials = [_one_of(config.cells[cell], rng) for cell in chosen]
    last_piece = practice[-1].piece if practice else ""
    for _ in range(MAX_DRAWS):
        order = [trials[i] for i in rng.permutation(len(trials))]
        if not config.survey.separate_pieces or _apart(order, last_piece):
            break
    else:  # only when the pieces cannot be kept apart, which read_survey_config refuses
        raise RuntimeError("could not keep the clips of each piece apart")
    checks = [config.clips[c.clip_id] for c in config.of_kind("check")]
    if checks:
        slots = max(len(order) - 1, len(checks))
        places = sorted(rng.choice(np.arange(1, slots + 1), len(checks), replace=False))
        for offset, (place, check) in enumerate(zip(places, checks, strict=True)):
            order.insert(int(place) + offset, check)
    return practice + order
