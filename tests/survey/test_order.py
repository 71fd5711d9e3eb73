"""Each participant's stored order: reproducible, complete, random, pieces kept apart."""

from __future__ import annotations

from collections import Counter

import pytest

from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.order import draw_sequence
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
