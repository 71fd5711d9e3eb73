"""The store on its own, without the web layer: its stamps, and its rules timed by the clock it
is given (a ManualClock the test moves), refusing with domain errors rather than HTTP codes."""

from __future__ import annotations

from datetime import datetime, timezone

import pytest
import sqlalchemy as sa

from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.order import draw_sequence, participant_id_for
from m2p_eval.survey.storage import (
    AlreadyRated,
    ManualClock,
    OutOfOrder,
    Rating,
    Store,
    TooEarly,
    UnknownParticipant,
    WrongClip,
    make_engine,
    now,
    seconds_between,
    stamp_before,
    trials,
)
from tests.helpers import tiny_survey_study


def test_stamps_sort_and_measure_as_time_does():
    clock = ManualClock(datetime(2026, 12, 31, 23, 59, 59, 999_000, tzinfo=timezone.utc))
    first = now(clock)
    clock.advance(0.001)
    second = now(clock)
    assert (first, second) == ("2026-12-31T23:59:59.999Z", "2027-01-01T00:00:00.000Z")
    assert first < second and seconds_between(first, second) == pytest.approx(0.001, abs=1e-9)
    assert stamp_before(60.5, clock) == "2026-12-31T23:58:59.500Z"


@pytest.fixture
def study(tmp_path):
    """A store on a tiny study (1 s clips, watched in full: 0.5 s with the tolerance), its
    clock, and one participant at the trials."""
    path = tiny_survey_study(tmp_path, pieces=2, clip_s=1.0, survey="min_watch_fraction = 1.0")
    config = read_survey_config(path)
    clock = ManualClock()
    store = Store(make_engine(f"sqlite:///{tmp_path / 's.db'}"), clock)
    store.create(config)
    participant = participant_id_for(config, "")
    draw = lambda slot: draw_sequence(config, participant, slot)  # noqa: E731
    store.enrol(config, draw, participant, "en", {}, "test")
    store.set_step(participant, "trials")
    yield store, clock, config, participant
    store.engine.dispose()


def test_a_rating_is_timed_from_the_first_serving_by_the_stores_clock(study):
    store, clock, config, participant = study
    _person, trial, next_clip, _reports = store.current_trial(participant)
    answer = Rating(position=0, clip_id=trial.clip_id, rating=3)
    wait_s = config.min_watch_s(trial.clip_id)
    assert wait_s == 0.5
    clock.advance(0.2)
    store.current_trial(participant)  # a reload: the watching still began at the first serving
    with pytest.raises(TooEarly) as early:
        store.rate(participant, answer, wait_s)
    assert early.value.wait_s == pytest.approx(0.3) and early.value.kind == "too_early"
    clock.advance(0.3)
    assert store.rate(participant, answer, wait_s) is False  # stored; the study goes on
    (row,) = list(store.rating_rows())
    assert seconds_between(row.presented_at, row.rated_at) == 0.5
    assert (row.page_loads, row.early_ratings) == (2, 1)
    assert store.participant(participant).position == 1
    # the same answer again changes nothing; another answer, another clip, a trial ahead: refused
    assert store.rate(participant, answer, wait_s) is False
    with pytest.raises(AlreadyRated):
        store.rate(participant, Rating(position=0, clip_id=trial.clip_id, rating=4), wait_s)
    with pytest.raises(WrongClip):
        store.rate(participant, Rating(position=1, clip_id=trial.clip_id, rating=3), wait_s)
    with pytest.raises(OutOfOrder):
        store.rate(
            participant, Rating(position=2, clip_id=_clip_at(store, participant, 2), rating=3)
        )
    with pytest.raises(UnknownParticipant):
        store.rate("0" * 16, answer, wait_s)
    assert next_clip == _clip_at(store, participant, 1)


def _clip_at(store: Store, participant: str, position: int) -> str:
    with store.engine.connect() as conn:
        return conn.execute(
            sa.select(trials.c.clip_id).where(
                trials.c.participant_id == participant, trials.c.position == position
            )
        ).scalar_one()
