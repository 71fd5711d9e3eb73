"""Enrolment and the experimenter's door: Prolific-only studies, a participant cap, admin
sessions the server ends, sign-in limited per address."""

from __future__ import annotations

import pytest

from m2p_eval.survey.admin import LOGIN_FAILURES
from m2p_eval.survey.app import create_app
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import ManualClock, system_clock
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant


def make(
    tmp_path, survey: str = "", token: str = "secret-token", db: str = "h.db", clock=system_clock
):
    study = tmp_path / "study.toml"
    if not study.exists():
        tiny_survey_study(tmp_path, pieces=2, survey=survey)
    url = f"sqlite:///{tmp_path / db}"
    return create_app(study, url, admin_token=token, announce=False, clock=clock)


def dispose(app) -> None:
    survey_state(app).store.engine.dispose()


def test_require_prolific_turns_away_a_link_without_an_id(tmp_path):
    app = make(tmp_path, "require_prolific = true")
    stranger = Participant(app)
    assert stranger.first.status_code == 403
    assert "Please start from Prolific" in stranger.first.get_data(as_text=True)
    token = Participant.csrf(stranger.first.get_data(as_text=True))
    refused = stranger.client.post("/consent", data={"agree": "yes", "csrf_token": token})
    assert refused.status_code == 403 and "Please start from Prolific" in refused.get_data(True)
    assert started(app) == 0
    recruited = Participant(app, "?PROLIFIC_PID=abc123&STUDY_ID=s&SESSION_ID=x")
    assert recruited.first.status_code == 200
    recruited.enrol()
    assert len(recruited.finish()) == 5
    assert started(app) == 1
    dispose(app)


def started(app) -> int:
    from m2p_eval.survey.monitor import overview

    survey = survey_state(app)
    return overview(survey.store, survey.config)["counts"]["started"]


def test_max_participants_closes_enrolment_and_unrated_places_are_released(tmp_path):
    clock = ManualClock()
    app = make(tmp_path, "max_participants = 2\nrelease_unrated_after_min = 1", clock=clock)
    first, second = Participant(app), Participant(app)
    first.enrol()
    second.enrol()
    first.rate(*first.trial(), 3)  # the first has rated: counts for good
    third = Participant(app)
    assert third.first.status_code == 403
    assert "This study is full" in third.first.get_data(as_text=True)
    token = Participant.csrf(third.first.get_data(as_text=True))
    late = third.client.post("/consent", data={"agree": "yes", "csrf_token": token})
    assert late.status_code == 403 and started(app) == 2
    assert first.trial() is not None  # enrolled participants carry on
    # the second never rated: after release_unrated_after_min its place is free again
    clock.advance(59)  # within the minute: still counted
    assert Participant(app).first.status_code == 403
    clock.advance(61)  # two minutes on for the one who rated nothing
    fourth = Participant(app)
    assert fourth.first.status_code == 200
    fourth.enrol()
    assert started(app) == 3
    dispose(app)


def admin_client(app, token="secret-token"):
    client = app.test_client()
    page = client.get("/admin").get_data(as_text=True)
    csrf = Participant.csrf(page)
    return client, csrf, client.post("/admin/login", data={"token": token, "csrf_token": csrf})


def test_sign_out_ends_the_session_for_a_copied_cookie_too(tmp_path):
    app = make(tmp_path)
    client, csrf, login = admin_client(app)
    assert login.status_code == 302
    assert client.get("/admin/results.csv").status_code == 200
    cookie = client.get_cookie("m2p_session").value
    thief = app.test_client()
    thief.set_cookie("m2p_session", cookie)
    assert thief.get("/admin/results.csv").status_code == 200  # a copy works while signed in
    page = client.get("/admin").get_data(as_text=True)
    assert (
        client.post("/admin/logout", data={"csrf_token": Participant.csrf(page)}).status_code == 302
    )
    assert client.get("/admin/results.csv").status_code == 403
    assert thief.get("/admin/results.csv").status_code == 403  # ended on the server
    dispose(app)


def test_a_new_admin_token_ends_every_session(tmp_path):
    app = make(tmp_path)
    client, _, login = admin_client(app)
    assert login.status_code == 302 and client.get("/admin/results.csv").status_code == 200
    cookie = client.get_cookie("m2p_session").value
    secret = app.config["SECRET_KEY"]
    dispose(app)
    restarted = create_app(
        tmp_path / "study.toml",
        f"sqlite:///{tmp_path / 'h.db'}",
        admin_token="a-new-token",
        secret_key=secret,
        announce=False,
    )
    same = restarted.test_client()
    same.set_cookie("m2p_session", cookie)
    assert same.get("/admin/results.csv").status_code == 403
    again, _, login = admin_client(restarted, "a-new-token")
    assert login.status_code == 302 and again.get("/admin/results.csv").status_code == 200
    dispose(restarted)


def test_admin_sign_in_is_limited_per_address(tmp_path):
    app = make(tmp_path)
    client = app.test_client()
    csrf = Participant.csrf(client.get("/admin").get_data(as_text=True))
    for _ in range(LOGIN_FAILURES):
        assert (
            client.post("/admin/login", data={"token": "guess", "csrf_token": csrf}).status_code
            == 403
        )
    blocked = client.post("/admin/login", data={"token": "secret-token", "csrf_token": csrf})
    assert blocked.status_code == 429 and "Too many wrong tokens" in blocked.get_data(as_text=True)
    other = app.test_client()  # another address is not blocked
    csrf = Participant.csrf(
        other.get("/admin", environ_base={"REMOTE_ADDR": "10.0.0.9"}).get_data(as_text=True)
    )
    ok = other.post(
        "/admin/login",
        data={"token": "secret-token", "csrf_token": csrf},
        environ_base={"REMOTE_ADDR": "10.0.0.9"},
    )
    assert ok.status_code == 302
    dispose(app)


def test_old_login_failures_and_ended_admin_sessions_are_pruned(tmp_path):
    """Failures older than the window no longer count and are deleted; so are admin sessions
    ended over a day ago; the recent ones stay."""
    import sqlalchemy as sa

    from m2p_eval.survey.admin import LOGIN_WINDOW_S
    from m2p_eval.survey.storage import admin_sessions, login_failures

    app = make(tmp_path)
    store = survey_state(app).store
    with store.engine.begin() as conn:
        conn.execute(
            sa.insert(login_failures),
            [{"address": "10.0.0.1", "at": store.stamp_before(LOGIN_WINDOW_S + 60)}] * 5
            + [{"address": "10.0.0.2", "at": store.stamp_before(10)}],
        )
        conn.execute(
            sa.insert(admin_sessions),
            [
                {
                    "session_id": "old",
                    "token_sha256": "x",
                    "started_at": store.stamp_before(3 * 86400),
                    "ended_at": store.stamp_before(2 * 86400),
                },
                {
                    "session_id": "recent",
                    "token_sha256": "x",
                    "started_at": store.stamp_before(600),
                    "ended_at": store.stamp_before(300),
                },
            ],
        )
    client = app.test_client()
    csrf = Participant.csrf(client.get("/admin").get_data(as_text=True))
    client.post("/admin/login", data={"token": "secret-token", "csrf_token": csrf})
    with store.engine.connect() as conn:
        left = conn.execute(sa.select(login_failures.c.address)).scalars().all()
        sessions = set(conn.execute(sa.select(admin_sessions.c.session_id)).scalars().all())
    assert left == ["10.0.0.2"]
    assert "old" not in sessions and "recent" in sessions and len(sessions) == 2
    dispose(app)


@pytest.mark.parametrize("status", [409])
def test_a_second_tab_is_told_its_clip_was_already_answered(tmp_path, status):
    app = make(tmp_path)
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    assert person.rate(position, clip, 2).status_code == 200
    other_tab = person.rate(position, clip, 5)  # the same trial answered differently elsewhere
    assert other_tab.status_code == status and other_tab.get_json()["kind"] == "already_rated"
    page = person.client.get("/trial").get_data(as_text=True)
    assert 'data-text-already-answered="This clip was already answered' in page
    dispose(app)
