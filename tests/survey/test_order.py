"""Each participant's stored order: reproducible, complete, random, pieces kept apart."""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import replace

import pytest

from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.order import draw_sequence, participant_id_for
from tests.helpers import tiny_survey_study


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    root = tmp_path_factory.mktemp("order")
    apart = tiny_survey_study(root / "apart", pieces=4)
    mixed = tiny_survey_study(root / "mixed", pieces=4, survey="separate_pieces = false\n")
    return read_survey_config(apart), read_survey_config(mixed)


def test_same_participant_same_order_and_every_stimulus_once(studies):
    config, _ = studies
    first = [c.clip_id for c in draw_sequence(config, "abc")]
    assert first == [c.clip_id for c in draw_sequence(config, "abc")]
    assert first != [c.clip_id for c in draw_sequence(config, "abd")]
    sequence = draw_sequence(config, "abc")
    assert sequence[0].kind == "practice" and all(c.kind == "trial" for c in sequence[1:])
    assert sorted(c.clip_id for c in sequence[1:]) == sorted(
        c.clip_id for c in config.of_kind("trial")
    )


def test_participant_ids_from_prolific_are_the_studys_own_and_others_random(studies):
    config, other = studies
    derived = participant_id_for(config, "PID-1")
    assert derived == participant_id_for(config, "PID-1") != participant_id_for(config, "PID-2")
    assert derived != participant_id_for(
        replace(config, study=replace(config.study, seed=config.study.seed + 1)), "PID-1"
    )
    drawn = {participant_id_for(config, "") for _ in range(50)}
    assert len(drawn) == 50 and all(re.fullmatch(r"[0-9a-f]{16}", i) for i in drawn | {derived})


def test_clips_of_one_piece_never_stand_together_unless_allowed(studies):
    apart, mixed = studies

    def touching(config, participant):
        pieces = [c.piece for c in draw_sequence(config, participant)]
        return sum(a == b for a, b in zip(pieces, pieces[1:], strict=False))

    assert sum(touching(apart, f"p{i}") for i in range(300)) == 0
    assert sum(touching(mixed, f"p{i}") for i in range(300)) > 100  # about 1.6 a participant


def test_orders_are_uniform_over_positions(studies):
    _, config = studies  # unconstrained: every clip equally likely at every place
    trials = config.of_kind("trial")
    counts = Counter()
    n = 4000
    for i in range(n):
        sequence = draw_sequence(config, f"participant-{i}")[1:]
        counts.update((place, clip.clip_id) for place, clip in enumerate(sequence))
    expected = n / len(trials)
    chi2 = sum(
        (counts[(p, c.clip_id)] - expected) ** 2 / expected for p in range(8) for c in trials
    )
    # 64 cells, 49 degrees of freedom: the 99.9th percentile is 85.4
    assert chi2 < 85.4


def test_attention_checks_are_never_first_nor_together(tmp_path):
    study = tiny_survey_study(
        tmp_path,
        pieces=3,
        survey="practice_trials = 0\n"
        + "".join(
            f'[[survey.attention_checks]]\nfile = "stimuli/check{k}.mp4"\nanswers = [1, 2]\n'
            for k in range(2)
        ),
    )
    clip = next((tmp_path / "stimuli").glob("*.mp4")).read_bytes()
    for k in range(2):
        (tmp_path / "stimuli" / f"check{k}.mp4").write_bytes(clip)
    config = read_survey_config(study)
    places = Counter()
    for i in range(200):
        kinds = [c.kind for c in draw_sequence(config, f"p{i}")]
        assert kinds.count("check") == 2 and kinds[0] != "check" and len(kinds) == 8
        assert all(not (a == b == "check") for a, b in zip(kinds, kinds[1:], strict=False))
        places.update(i for i, kind in enumerate(kinds) if kind == "check")
    assert len(places) >= 5  # spread over the study, not at fixed places


@pytest.fixture(scope="module")
def three_systems(tmp_path_factory):
    """4 pieces x 3 conditions (12 stimuli), 3 clips a participant."""
    root = tmp_path_factory.mktemp("subsets")
    study = tiny_survey_study(
        root,
        pieces=4,
        conditions=("human", "beats", "nobeats"),
        survey="clips_per_participant = 3\n",
    )
    return read_survey_config(study)


def test_balanced_subsets_cover_every_cell_equally_and_each_piece_once(three_systems):
    from math import gcd

    from m2p_eval.survey.order import slots_per_cycle

    config = three_systems
    cells = {(c.piece, c.condition) for c in config.of_kind("trial")}
    assert len(cells) == 12 and config.n_stimuli == 3
    assert slots_per_cycle(config) == 12 // gcd(3, 12) == 4
    counts = Counter()
    for slot in range(40):  # ten whole cycles
        sequence = draw_sequence(config, f"p{slot}", slot)
        stimuli = [c for c in sequence if c.kind == "trial"]
        assert len(stimuli) == 3
        assert len({c.piece for c in stimuli}) == 3  # each piece at most once
        assert len({c.condition for c in stimuli}) == 3  # 3 clips, 3 conditions: one of each
        counts.update((c.piece, c.condition) for c in stimuli)
        if slot % 4 == 3:  # a whole cycle: every cell equally often
            assert set(counts) == cells and len(set(counts.values())) == 1
        else:  # in between: no cell more than one ahead of another
            assert max(counts.values()) - min(counts.get(c, 0) for c in cells) <= 1
    assert set(counts.values()) == {10}


def test_balanced_subsets_of_every_size_stay_balanced(tmp_path):
    """An exact enumeration over sizes 1-5 of 5 pieces x 2 conditions: after every whole cycle
    each cell has been given exactly slots * N / cells times."""
    from m2p_eval.survey.order import balanced_subset, slots_per_cycle

    base = read_survey_config(tiny_survey_study(tmp_path, pieces=5, practices=0))
    for n in range(1, 6):
        survey = replace(base.survey, clips_per_participant=n)
        config = replace(base, study=replace(base.study, survey=survey))
        cycle = slots_per_cycle(config)
        counts = Counter(cell for slot in range(cycle) for cell in balanced_subset(config, slot))
        assert len(counts) == 10 and set(counts.values()) == {cycle * n // 10}
        for slot in range(cycle):
            assert len({piece for piece, _ in balanced_subset(config, slot)}) == n


def test_subsets_refused_when_they_cannot_be_balanced(tmp_path):
    from m2p_eval.errors import InputError

    too_many = tiny_survey_study(tmp_path / "a", pieces=2, survey="clips_per_participant = 3\n")
    with pytest.raises(InputError, match=r"clips_per_participant = 3.*2 piece\(s\).*at most 2"):
        read_survey_config(too_many)


def _short(clip) -> str:
    return "/".join(x for x in (clip.kind, clip.piece, clip.condition, clip.right_condition) if x)


def test_orders_are_those_the_previous_main_drew(studies, three_systems, tmp_path):
    """Frozen values, drawn by the previous main's code (aa6e726, before the seeded choices
    moved to ``m2p_eval.study.seeding``) on these very studies: the same participant of the
    same study keeps the order, the arrangement and the checks' places they always got."""
    preference = read_survey_config(
        tiny_survey_study(
            tmp_path,
            pieces=2,
            checks=2,
            conditions=("human", "beats", "nobeats"),
            design="preference",
        )
    )
    apart, _ = studies
    assert [_short(c) for c in draw_sequence(apart, "abc")] == [
        "practice/piece02/human", "trial/piece04/generated", "trial/piece02/generated",
        "trial/piece03/human", "trial/piece02/human", "trial/piece01/human",
        "trial/piece04/human", "trial/piece01/generated", "trial/piece03/generated",
    ]  # fmt: skip
    assert [_short(c) for c in draw_sequence(three_systems, "p1", 1)] == [
        "practice/piece01/human", "trial/piece03/beats", "trial/piece04/nobeats",
        "trial/piece02/human",
    ]  # fmt: skip
    assert [_short(c) for c in draw_sequence(preference, "abc")] == [
        "practice/piece02/human", "trial/piece01/beats/human", "check/piece01/generated",
        "trial/piece02/nobeats/human", "check/piece02/generated", "trial/piece01/beats/nobeats",
        "trial/piece02/beats/human", "trial/piece01/nobeats/human", "trial/piece02/nobeats/beats",
    ]  # fmt: skip
    assert participant_id_for(apart, "PID-1") == "321f04290abcd417"
