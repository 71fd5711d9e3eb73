"""Balanced subsets on the server: each participant's slot and stimuli stored at enrolment, a
dropped participant's slot handed on, the admin view's votes per piece and condition, and the
export of three conditions."""

from __future__ import annotations

import io
from collections import Counter
from datetime import datetime, timedelta, timezone

import pandas as pd
import pytest
import sqlalchemy as sa

from m2p_eval.survey.app import create_app
from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.order import balanced_subset
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import assignments, participants, trials
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant

CONDITIONS = ("human", "beats", "nobeats")


@pytest.fixture
def study(tmp_path):
    return tiny_survey_study(
        tmp_path,
        pieces=4,
        conditions=CONDITIONS,
        survey="clips_per_participant = 3\nsound_check = false\n",
    )


def _pid(person: Participant) -> str:
    with person.client.session_transaction() as session:
        return session["pid"]


def _stored(app) -> dict[str, tuple[int, list[str]]]:
    """Per participant: their slot and the stimuli stored for them, in order."""
    with survey_state(app).store.engine.connect() as conn:
        query = sa.select(assignments.c.participant_id, assignments.c.slot)
        slots = {pid: slot for pid, slot in conn.execute(query)}
        rows = conn.execute(
            sa.select(trials.c.participant_id, trials.c.clip_id).order_by(
                trials.c.participant_id, trials.c.position
            )
        ).all()
    stored: dict[str, list[str]] = {}
    for pid, clip in rows:
        stored.setdefault(pid, []).append(clip)
    return {pid: (slots[pid], clips) for pid, clips in stored.items()}


def test_each_participant_gets_the_next_free_slot_and_a_dropped_slot_is_handed_on(study):
    config = read_survey_config(study)
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    people = []
    for _ in range(4):
        person = Participant(app)
        person.enrol()
        people.append(person)
    for person in people[:3]:
        person.finish(lambda clip: 1 + int(clip, 16) % 5)
    stored = _stored(app)
    assert sorted(slot for slot, _ in stored.values()) == [0, 1, 2, 3]
    for slot, clips in stored.values():
        stimuli = [c for c in clips if config.clips[c].kind == "trial"]
        assert sorted(stimuli) == sorted(
            config.cells[cell][0].clip_id for cell in balanced_subset(config, slot)
        )
    # the fourth rated nothing and went silent: after release_unrated_after_min its slot is free
    dropped = _pid(people[3])
    long_ago = (datetime.now(timezone.utc) - timedelta(hours=2)).isoformat()
    with survey_state(app).store.engine.begin() as conn:
        conn.execute(
            sa.update(participants)
            .where(participants.c.participant_id == dropped)
            .values(last_seen_at=long_ago.replace("+00:00", "Z"))
        )
    late = Participant(app)
    late.enrol()
    assert _stored(app)[_pid(late)][0] == stored[dropped][0] == 3
    another = Participant(app)
    another.enrol()
    assert _stored(app)[_pid(another)][0] == 4  # no slot free: the next one


def test_admin_view_and_export_report_the_counterbalancing(study):
    config = read_survey_config(study)
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    for k in range(8):  # two whole cycles (12 cells, 3 a participant: 4 slots a cycle)
        person = Participant(app)
        person.enrol()
        person.finish(lambda clip, k=k: 1 + (int(clip, 16) + k) % 5)
    view = app.test_client().get("/admin/progress.json", headers={"Authorization": "Bearer t"})
    votes = view.get_json()["votes"]
    assert votes["conditions"] == ["human", "beats", "nobeats"]
    assert votes["per_participant"] == 3 and votes["spread"] == 0
    assert view.get_json()["pairs"] == []  # no piece is rated twice by anyone
    assert {(cell["rated"], cell["given"]) for row in votes["rows"] for cell in row["cells"]} == {
        (2, 2)
    }
    text, counts = results_csv(survey_state(app).store)
    table = pd.read_csv(io.StringIO(text), comment="#")
    assert counts["rows"] == len(table) == 8 * 3
    assert set(table["condition"]) == set(CONDITIONS)
    assert Counter(zip(table["piece"], table["condition"], strict=True)) == Counter(
        {(c.piece, c.condition): 2 for c in config.of_kind("trial")}
    )
    assert table.groupby("participant_id")["piece"].nunique().eq(3).all()


def test_admin_page_shows_the_votes_table(study):
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    person = Participant(app)
    person.enrol()
    person.finish()
    admin = app.test_client()
    page = admin.get("/admin", headers={"Authorization": "Bearer t"}).get_data(as_text=True)
    assert 'id="votes-table"' in page and 'id="pairs-table"' not in page
    assert "1 / 1" in page and "0 / 0" in page
