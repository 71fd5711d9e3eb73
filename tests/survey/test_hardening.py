"""Enrolment and the experimenter's door: Prolific-only studies, a participant cap, admin
sessions the server ends, sign-in limited per address."""

from __future__ import annotations

import time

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


#: An id of Prolific's form (24 hexadecimal digits).
PID = "5f3a9c0b1d2e4f6a7b8c9d0e"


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
    recruited = Participant(app, f"?PROLIFIC_PID={PID}&STUDY_ID=s&SESSION_ID=x")
    assert recruited.first.status_code == 200
    recruited.enrol()
    assert len(recruited.finish()) == 5
    assert started(app) == 1
    dispose(app)


def started(app) -> int:
    from m2p_eval.survey.monitor import overview

    survey = survey_state(app)
    return overview(survey.store, survey.config)["counts"]["started"]


def test_max_participants_counts_those_who_rated_a_clip(tmp_path):
    app = make(tmp_path, "max_participants = 2")
    first, second = Participant(app), Participant(app)
    first.enrol()
    second.enrol()
    first.rate(*first.trial(), 3)  # the first has rated: counts for good
    third = Participant(app)  # the second has rated nothing: no place taken yet
    assert third.first.status_code == 200
    third.enrol()
    second.rate(*second.trial(), 3)  # two have rated: full
    fourth = Participant(app)
    assert fourth.first.status_code == 403
    assert "This study is full" in fourth.first.get_data(as_text=True)
    token = Participant.csrf(fourth.first.get_data(as_text=True))
    late = fourth.client.post("/consent", data={"agree": "yes", "csrf_token": token})
    assert late.status_code == 403 and started(app) == 3
    assert third.trial() is not None and first.trial() is not None  # the enrolled carry on
    assert third.rate(*third.trial(), 3).status_code == 200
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


def _random_pid(rng) -> str:
    return "".join(rng.choice("0123456789abcdef") for _ in range(24))


def _consent(client, query: str = ""):
    """Open the study's link and agree: the answer to the agreement."""
    page = client.get("/" + query)
    token = Participant.csrf(page.get_data(as_text=True))
    return client.post("/consent", data={"agree": "yes", "csrf_token": token})


@pytest.mark.parametrize(
    "pid", ["abc123", "z" * 24, PID + "0", PID[:-1], PID[:12] + "-" + PID[13:]]
)
def test_a_prolific_id_without_prolifics_form_enrols_nobody(tmp_path, pid):
    app = make(tmp_path, "require_prolific = true")
    stranger = Participant(app, f"?PROLIFIC_PID={pid}&STUDY_ID=s&SESSION_ID=x")
    assert stranger.first.status_code == 403
    assert "Please start from Prolific" in stranger.first.get_data(as_text=True)
    token = Participant.csrf(stranger.first.get_data(as_text=True))
    refused = stranger.client.post("/consent", data={"agree": "yes", "csrf_token": token})
    assert refused.status_code == 403 and started(app) == 0
    # a good id first, then a bad one on the same browser: the bad one replaces it
    same = Participant(app, f"?PROLIFIC_PID={PID.upper()}")
    assert same.first.status_code == 200
    assert same.client.get(f"/?PROLIFIC_PID={pid}").status_code == 403
    assert _consent(same.client).status_code == 403 and started(app) == 0
    dispose(app)


def test_an_enrolment_flood_from_one_address_neither_fills_the_study_nor_lasts(tmp_path):
    """The attack: five made-up Prolific ids fill a study of max_participants = 5 at once."""
    import random

    import sqlalchemy as sa

    from m2p_eval.survey.storage import enrolments

    clock = ManualClock()
    app = make(tmp_path, "require_prolific = true\nmax_participants = 5", clock=clock)
    rng = random.Random(3)
    attacker = app.test_client()
    attacker.environ_base["REMOTE_ADDR"] = "203.0.113.7"
    for _ in range(5):  # enrolments_per_minute's default: five a minute from one address
        attacker.delete_cookie("m2p_session")
        assert _consent(attacker, f"?PROLIFIC_PID={_random_pid(rng)}").status_code == 302
    attacker.delete_cookie("m2p_session")
    sixth = _consent(attacker, f"?PROLIFIC_PID={_random_pid(rng)}")
    assert sixth.status_code == 429 and "Please wait a minute" in sixth.get_data(as_text=True)
    # a minute on, the address may enrol again, and the older enrolments' addresses are gone
    clock.advance(61)
    attacker.delete_cookie("m2p_session")
    assert _consent(attacker, f"?PROLIFIC_PID={_random_pid(rng)}").status_code == 302
    store = survey_state(app).store
    with store.engine.connect() as conn:
        assert conn.execute(sa.select(enrolments.c.address)).scalars().all() == ["203.0.113.7"]
    # six enrolled and rated nothing: the study is not full for the real participants
    for k in range(5):
        real = Participant(app, f"?PROLIFIC_PID={k:024x}")
        assert real.first.status_code == 200
        real.enrol()
        real.rate(*real.trial(), 3)
    assert started(app) == 11
    full = Participant(app, f"?PROLIFIC_PID={9:024x}")  # five have rated: now it is full
    assert full.first.status_code == 403 and "This study is full" in full.first.get_data(True)
    dispose(app)


def _code_of(app, pid: str) -> str:
    import sqlalchemy as sa

    from m2p_eval.survey.storage import participants

    with survey_state(app).store.engine.connect() as conn:
        query = sa.select(participants.c.completion_code)
        return conn.execute(query.where(participants.c.prolific_pid == pid)).scalar_one()


def test_a_prolific_id_alone_resumes_the_trials_but_never_shows_the_code(tmp_path):
    """The attack: whoever knows a participant's Prolific id opens their session in a fresh
    browser and reads the finisher's completion code."""
    prolific = 'completion_url = "https://app.prolific.com/submissions/complete?cc={code}"'
    app = make(tmp_path, f"require_prolific = true\n{prolific}")
    early = Participant(app, f"?PROLIFIC_PID={PID}")  # opened the link before the participant
    person = Participant(app, f"?PROLIFIC_PID={PID}")
    person.enrol()
    current = person.trial()
    other = Participant(app, f"?PROLIFIC_PID={PID}")  # another browser: the trials resume
    assert other.first.headers["Location"] == "/trial" and other.trial() == current
    person.finish()
    code = _code_of(app, PID)
    own = person.client.get("/done").get_data(as_text=True)  # the participant's own cookie
    assert code in own and f"cc={code}" in own
    stranger = Participant(app, f"?PROLIFIC_PID={PID}")
    assert stranger.first.headers["Location"] == "/done?again=1"
    for client in (stranger.client, other.client):
        for path in ("/done", "/done?again=1", "/"):
            page = client.get(path, follow_redirects=True).get_data(as_text=True)
            assert code not in page and "cc=" not in page and "completion-code" not in page
        assert "shown only in the browser in which you started" in page
    # agreeing on a consent page opened before the enrolment finds the enrolled one: no code
    late = early.client.post("/consent", data={"agree": "yes", "csrf_token": early.token})
    assert late.status_code == 302
    page = early.client.get("/done").get_data(as_text=True)
    assert code not in page and "already completed" in page
    assert person.client.get("/done").status_code == 200 and code in person.client.get(
        "/done"
    ).get_data(as_text=True)
    dispose(app)


def test_bearer_token_guesses_are_counted_as_failed_sign_ins(tmp_path):
    """The attack: 1,316 Bearer-token guesses at /admin/progress.json in 5 s, none counted."""
    import sqlalchemy as sa

    from m2p_eval.survey.storage import login_failures

    app = make(tmp_path)
    guesser = app.test_client()
    for k in range(LOGIN_FAILURES):
        guess = guesser.get("/admin/progress.json", headers={"Authorization": f"Bearer g{k}"})
        assert guess.status_code == 403 and guess.get_json()["kind"] == "not_admin"
    right = {"Authorization": "Bearer secret-token"}
    blocked = guesser.get("/admin/progress.json", headers=right)
    assert blocked.status_code == 429 and blocked.get_json()["kind"] == "rate_limited"
    assert guesser.get("/admin/results.csv", headers=right).status_code == 429
    assert guesser.get("/admin", headers=right).status_code == 429
    csrf = Participant.csrf(guesser.get("/admin").get_data(as_text=True))
    form = guesser.post("/admin/login", data={"token": "secret-token", "csrf_token": csrf})
    assert form.status_code == 429  # one count for the form and the header
    store = survey_state(app).store
    with store.engine.connect() as conn:
        assert len(conn.execute(sa.select(login_failures)).all()) == LOGIN_FAILURES
    other = app.test_client()  # another address, the right token: let through
    ok = other.get("/admin/progress.json", headers=right, environ_base={"REMOTE_ADDR": "10.9.9.9"})
    assert ok.status_code == 200
    dispose(app)


def test_form_and_header_guesses_add_up(tmp_path):
    app = make(tmp_path)
    client = app.test_client()
    csrf = Participant.csrf(client.get("/admin").get_data(as_text=True))
    for k in range(LOGIN_FAILURES // 2):
        client.post("/admin/login", data={"token": f"g{k}", "csrf_token": csrf})
    for k in range(LOGIN_FAILURES - LOGIN_FAILURES // 2):
        client.get("/admin/progress.json", headers={"Authorization": f"Bearer h{k}"})
    right = client.post("/admin/login", data={"token": "secret-token", "csrf_token": csrf})
    assert right.status_code == 429
    dispose(app)


def _token_issued_ago(app, client, seconds: float) -> str:
    """A CSRF token as Flask-WTF signs it, for this client's session, ``seconds`` ago."""
    from itsdangerous import TimestampSigner, URLSafeTimedSerializer

    class Earlier(TimestampSigner):
        def get_timestamp(self) -> int:
            return int(time.time() - seconds)

    with client.session_transaction() as stored:
        raw = stored["csrf_token"]
    signing = URLSafeTimedSerializer(app.secret_key, salt="wtf-csrf-token", signer=Earlier)
    return signing.dumps(raw)


def test_csrf_tokens_expire_with_the_session(tmp_path):
    """The attack: a CSRF token, once seen, works for ever. Now it lasts as long as the
    session cookie, and an admin's ends at sign-out."""
    from m2p_eval.survey.app import SESSION_LIFETIME

    app = make(tmp_path)
    person = Participant(app)
    lifetime_s = SESSION_LIFETIME.total_seconds()
    stale = _token_issued_ago(app, person.client, lifetime_s + 60)
    refused = person.client.post("/consent", data={"agree": "yes", "csrf_token": stale})
    assert refused.status_code == 400 and "security token" in refused.get_data(as_text=True)
    assert started(app) == 0
    recent = _token_issued_ago(app, person.client, lifetime_s - 3600)
    agreed = person.client.post("/consent", data={"agree": "yes", "csrf_token": recent})
    assert agreed.status_code == 302 and started(app) == 1
    # an admin's tokens end with the admin session
    admin, csrf, login = admin_client(app)
    assert login.status_code == 302
    page = admin.get("/admin").get_data(as_text=True)
    signed_in = Participant.csrf(page)
    assert admin.post("/admin/logout", data={"csrf_token": signed_in}).status_code == 302
    for token in (csrf, signed_in):
        again = admin.post("/admin/login", data={"token": "secret-token", "csrf_token": token})
        assert again.status_code == 400
    fresh = Participant.csrf(admin.get("/admin").get_data(as_text=True))
    again = admin.post("/admin/login", data={"token": "secret-token", "csrf_token": fresh})
    assert again.status_code == 302
    dispose(app)
