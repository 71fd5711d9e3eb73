"""Pause screens every ``break_every`` clips (their time recorded and left out of every other
time) and "the video does not play" reports (the clip skipped, capped per participant)."""

from __future__ import annotations

import io

import pandas as pd
import pytest
import sqlalchemy as sa

from m2p_eval.survey.app import create_app
from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import ManualClock, break_due, breaks, video_reports
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant


@pytest.fixture
def make(tmp_path):
    made = []

    def make(survey: str, **kwargs):
        root = tmp_path / f"study{len(made)}"
        study = tiny_survey_study(root, pieces=3, survey=survey, **kwargs)
        made.append(
            create_app(
                study,
                f"sqlite:///{root / 'db.sqlite'}",
                admin_token="t",
                announce=False,
                clock=ManualClock(),
            )
        )
        return made[-1]

    yield make
    for app in made:
        survey_state(app).store.engine.dispose()


def _table(app) -> pd.DataFrame:
    text, _ = results_csv(survey_state(app).store)
    return pd.read_csv(io.StringIO(text), comment="#")


def test_break_positions_by_brute_force():
    for n_trials in range(1, 12):
        for every in range(0, 6):
            expected = {p for p in range(1, n_trials) if every and p % every == 0}
            assert {p for p in range(n_trials) if break_due(p, n_trials, every)} == expected


@pytest.mark.slow  # encodes 15 s clips
def test_the_default_is_about_every_five_minutes_of_clips(tmp_path):
    for clip_s, expected in ((1.0, round(300 / 7)), (15.0, round(300 / 21)), (3.0, round(300 / 9))):
        root = tmp_path / f"c{clip_s}"
        study = tiny_survey_study(root, pieces=2, clip_s=clip_s, practices=0)
        config = read_survey_config(study)
        assert config.break_every == expected
    root = tmp_path / "none"
    config = read_survey_config(tiny_survey_study(root, pieces=2, survey="break_every = 0"))
    assert config.break_every == 0


def test_a_pause_every_n_clips_its_time_kept_apart(make):
    app = make("break_every = 2")
    person = Participant(app)
    person.enrol()
    store = survey_state(app).store
    n = survey_state(app).config.n_trials  # 1 practice + 6 stimuli
    for _ in range(n):
        response = person.client.get("/trial")
        if response.status_code == 302:
            assert response.headers["Location"] == "/break"
            page = person.client.get("/break").get_data(as_text=True)
            assert 'id="end-break"' in page and "Time for a short break" in page
            # while paused, the next clip cannot be rated, and a reload stays on the pause
            assert person.rate(0, "x", 3).status_code in (403, 409)
            assert person.client.get("/").headers["Location"] == "/break"
            store.clock.advance(42)  # the pause lasts 42 s on the server's clock
            assert (
                person.client.post("/break", data={"csrf_token": person.token}).status_code == 302
            )
        current = person.trial()
        assert person.rate(*current, 3).status_code == 200
    assert person.client.get("/done").status_code == 200
    with store.engine.connect() as conn:
        rows = conn.execute(sa.select(breaks).order_by(breaks.c.position)).all()
    assert [r.position for r in rows] == [2, 4, 6]  # after every 2 clips, none after the last
    assert all(r.ended_at for r in rows)
    table = _table(app)
    after = table[table.sequence_position.isin([3, 5, 7])]
    assert len(after) == 3
    assert (after.break_before_s == 42.0).all()
    assert (after.server_watch_s == 0).all()  # the clock stood still in the trials: no pause
    assert table[~table.sequence_position.isin([3, 5, 7])].break_before_s.isna().all()
    assert "You have finished" in page  # the pause says how far the participant has come


def test_a_broken_video_report_skips_the_clip_at_most_max_video_reports_times(make):
    app = make("max_video_reports = 1")
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    assert 'id="report"' in person.client.get("/trial").get_data(as_text=True)
    body = {"position": position, "clip": clip, "details": "readyState 0; error 4"}
    assert person.client.post("/report", json=body).status_code == 400  # no CSRF token
    headers = {"X-CSRFToken": person.token}
    wrong = person.client.post("/report", json={**body, "position": position + 1}, headers=headers)
    assert wrong.status_code == 409 and wrong.get_json()["kind"] == "out_of_order"
    answer = person.client.post("/report", json=body, headers=headers)
    assert answer.status_code == 200 and answer.get_json() == {
        "ok": True,
        "left": 0,
        "next": "/trial",
    }
    skipped_to = person.trial()
    assert skipped_to[0] == position + 1  # the next clip
    assert 'id="report"' not in person.client.get("/trial").get_data(as_text=True)
    again = person.client.post(
        "/report", json={"position": skipped_to[0], "clip": skipped_to[1]}, headers=headers
    )
    assert again.status_code == 429  # the cap: no skipping clips by reporting them
    assert again.get_json() == {
        "error": "at most 1 video reports are allowed.",
        "kind": "reports_used_up",
        "next": "/trial",
    }
    assert person.trial() == skipped_to
    person.finish()
    with survey_state(app).store.engine.connect() as conn:
        reports = conn.execute(sa.select(video_reports)).all()
    assert [(r.position, r.clip_id, r.details) for r in reports] == [
        (position, clip, "readyState 0; error 4")
    ]
    table = _table(app)
    assert clip not in set(table.stimulus_id) or position == 0  # skipped: no row (practice: none)
    assert set(table.clips_reported) == {1}


def test_a_reported_stimulus_has_no_row_and_shows_on_the_admin_page(make):
    app = make("max_video_reports = 2\npractice_trials = 0")
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    headers = {"X-CSRFToken": person.token}
    assert (
        person.client.post(
            "/report", json={"position": position, "clip": clip}, headers=headers
        ).status_code
        == 200
    )
    person.finish()
    table = _table(app)
    assert clip not in set(table.stimulus_id) and len(table) == 5
    view = app.test_client().get("/admin/progress.json", headers={"Authorization": "Bearer t"})
    row = next(r for r in view.get_json()["clips"] if r["stimulus_id"] == clip)
    assert row["reports"] == 1 and row["ratings"] == 0


def test_reporting_an_attention_check_counts_as_failing_it(make):
    """A report cannot be used to skip an attention check (nor does refusing it say which clip
    is one): the reported check counts as failed, in results.csv and on the admin page."""
    app = make("practice_trials = 0", checks=1)
    person = Participant(app)
    person.enrol()
    config = survey_state(app).config
    checks = {c.clip_id for c in config.of_kind("check")}
    headers = {"X-CSRFToken": person.token}
    while (current := person.trial()) is not None:
        position, clip = current
        if clip in checks:
            body = {"position": position, "clip": clip}
            assert person.client.post("/report", json=body, headers=headers).status_code == 200
        else:
            assert person.rate(position, clip, 3).status_code == 200
    table = _table(app)
    assert set(table.checks_total) == {1} and set(table.checks_failed) == {1}
    view = app.test_client().get("/admin/progress.json", headers={"Authorization": "Bearer t"})
    flags = dict(map(tuple, view.get_json()["people"][0]["flags"]))
    assert flags["checks"] == {"n": 1} and flags["reports"] == {"n": 1}
