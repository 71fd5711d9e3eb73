"""The survey's pages and rating endpoint through Flask's test client, on SQLite and on a real
PostgreSQL server: the flow, resuming, idempotent ratings, refusals, and what must not leak."""

from __future__ import annotations

import csv
import io
import itertools
import re

import pytest
import sqlalchemy as sa

from m2p_eval.survey.app import create_app
from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.export import FIRST, results_csv
from m2p_eval.survey.order import draw_sequence, participant_id_for
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import trials
from m2p_eval.survey.web import STATUS
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant, snapshot

_databases = itertools.count()


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    return tiny_survey_study(tmp_path_factory.mktemp("survey"), pieces=3)


@pytest.fixture(params=["sqlite", "postgresql"])
def database(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'survey.sqlite'}"
    import psycopg
    import sqlalchemy as sa

    server = request.getfixturevalue("postgres_url")
    name = f"views_{next(_databases)}"
    url = sa.engine.make_url(server)
    with psycopg.connect(
        host=url.host, port=url.port, user=url.username, dbname="postgres", autocommit=True
    ) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return url.set(database=name).render_as_string(hide_password=False)


@pytest.fixture
def make_app(database):
    made = []

    def make(study, token="right-token"):
        made.append(create_app(study, database, admin_token=token, announce=False))
        return made[-1]

    yield make
    for app in made:
        survey_state(app).store.engine.dispose()


@pytest.fixture
def app(study, make_app):
    return make_app(study)


def _export(app) -> list[dict]:
    text, _ = results_csv(survey_state(app).store)
    return list(csv.DictReader(line for line in io.StringIO(text) if not line.startswith("#")))


def test_whole_flow_gives_one_row_per_stimulus_in_the_stored_order(app):
    person = Participant(app, "?PROLIFIC_PID=p-1&STUDY_ID=st&SESSION_ID=se")
    cookie = person.first.headers["Set-Cookie"]
    assert "HttpOnly" in cookie and "SameSite=Lax" in cookie
    person.enrol()
    page = person.client.get("/trial").get_data(as_text=True)
    preloaded = re.search(r'<video class="preload" src="/clips/(\w+)\.mp4"', page).group(1)
    seen = person.finish(rating_of=lambda clip: 1 + int(clip, 16) % 5)
    assert seen[1][1] == preloaded  # the next clip is preloaded while this one plays
    config = survey_state(app).config
    participant_id = _export(app)[0]["participant_id"]
    assert [clip for _, clip in seen] == [c.clip_id for c in draw_sequence(config, participant_id)]
    assert [p for p, _ in seen] == list(range(7))  # 1 practice + 6 stimuli
    rows = _export(app)
    assert list(rows[0])[: len(FIRST)] == list(FIRST)
    stimuli = {c.clip_id: c for c in config.of_kind("trial")}
    assert sorted(r["stimulus_id"] for r in rows) == sorted(stimuli)
    for row in rows:
        clip = stimuli[row["stimulus_id"]]
        assert (row["piece"], row["condition"]) == (clip.piece, clip.condition)
        assert int(row["rating"]) == 1 + int(clip.clip_id, 16) % 5
        assert (row["prolific_pid"], row["study_id"], row["session_id"]) == ("p-1", "st", "se")
        assert (row["age_group"], row["piano_experience"], row["completed"]) == (
            "30s",
            "1_5y",
            "yes",
        )
        assert row["presented_at"] <= row["rated_at"]
    assert [int(r["trial_index"]) for r in rows] == list(range(1, 7))
    done = person.client.get("/done").get_data(as_text=True)
    assert re.search(r'id="completion-code">M2P-[0-9A-F]{8}<', done)


@pytest.mark.parametrize("derived", [False, True])
def test_ids_from_prolific_only_when_the_study_asks(tmp_path, derived):
    """With ``ids_from_prolific`` the id (and so the order) of a participant who came with a
    Prolific id is derived from it and the study, the same when the study runs again on a new
    database; otherwise, and for one who came without, the id is random."""
    survey = "ids_from_prolific = true\n" if derived else ""
    study = tiny_survey_study(tmp_path / "study", survey=survey)
    runs = []
    for run in range(2):
        app = create_app(study, f"sqlite:///{tmp_path / f'run{run}.sqlite'}", announce=False)
        for query in ("?PROLIFIC_PID=rerun-1", ""):
            person = Participant(app, query)
            person.enrol()
            person.finish()
        rows = _export(app)
        survey_state(app).store.engine.dispose()
        recruited = [r for r in rows if r["prolific_pid"] == "rerun-1"]
        runs.append(
            (
                {r["participant_id"] for r in recruited},
                {r["participant_id"] for r in rows if not r["prolific_pid"]},
                [r["stimulus_id"] for r in recruited],
            )
        )
    config = read_survey_config(study)
    (first, anonymous, order), (again, anonymous_again, order_again) = runs
    assert all(re.fullmatch(r"[0-9a-f]{16}", i) for i in first | again | anonymous)
    assert anonymous != anonymous_again  # no Prolific id: random in every run
    derived_id = {participant_id_for(config, "rerun-1")}
    if derived:
        assert first == again == derived_id and order == order_again
    else:
        assert first != again and first != derived_id


def test_reload_and_a_new_tab_return_to_the_same_trial(app):
    person = Participant(app, "?PROLIFIC_PID=p-2")
    person.enrol()
    first = person.trial()
    assert person.rate(*first, 4).status_code == 200
    current = person.trial()
    assert person.trial() == current and current[0] == 1  # a reload
    tab = person.client.get("/?PROLIFIC_PID=p-2")  # a new tab: the same cookie
    assert tab.status_code == 302 and tab.headers["Location"] == "/trial"
    again = Participant(app, "?PROLIFIC_PID=p-2")  # another browser, same Prolific id
    assert again.first.status_code == 302 and again.first.headers["Location"] == "/trial"
    assert again.trial() == current
    # the page at "/" sends a returning participant to their place, not to consent
    assert person.client.get("/").headers["Location"] == "/trial"
    person.finish()
    assert person.client.get("/").headers["Location"] == "/done?again=1"
    page = person.client.get("/done?again=1").get_data(as_text=True)  # their own browser
    assert "already completed this study" in page and "completion-code" in page
    revisit = Participant(app, "?PROLIFIC_PID=p-2")  # the id alone: no code (test_hardening)
    assert revisit.first.headers["Location"] == "/done?again=1"
    page = revisit.client.get("/done?again=1").get_data(as_text=True)
    assert "already completed this study" in page and "completion-code" not in page
    again = person.client.post("/consent", data={"agree": "yes", "csrf_token": person.token})
    assert again.headers["Location"] == "/done?again=1"
    assert len({r["participant_id"] for r in _export(app)}) == 1


def test_a_resubmitted_rating_is_stored_once(app):
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    first = person.rate(position, clip, 2)
    before = snapshot(app)
    again = person.rate(position, clip, 2)
    assert (first.status_code, again.status_code) == (200, 200)
    assert again.get_json()["next"] == "/trial" and snapshot(app) == before
    changed = person.rate(position, clip, 5)
    assert changed.status_code == 409 and "first answer is kept" in changed.get_json()["error"]
    assert changed.get_json()["kind"] == "already_rated"
    assert snapshot(app) == before
    assert person.trial()[0] == position + 1


def _refusals(app):
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    while True:  # another participant whose first clip is not this one's
        other = Participant(app)
        other.enrol()
        other_position, other_clip = other.trial()
        if other_clip != clip:
            break
    config = survey_state(app).config
    engine = survey_state(app).store.engine
    with engine.connect() as conn:  # the participant's stored order, whatever drew it
        stored = conn.execute(
            sa.select(trials.c.participant_id, trials.c.position, trials.c.clip_id)
        ).all()
    mine = {r.participant_id for r in stored if r.position == position and r.clip_id == clip}
    # others drawn while looking for a different first clip can share it: avoid all their next
    shown = {r.clip_id for r in stored if r.participant_id in mine and r.position <= position + 1}
    next_clip = next(c for c in config.clips if c not in shown)  # neither this clip nor the next
    return [
        (
            "rating 0",
            person.rate(position, clip, 0),
            400,
            "rating must be a whole number from 1 to 5",
        ),
        ("rating 6", person.rate(position, clip, 6), 400, "from 1 to 5"),
        ("rating text", person.rate(position, clip, "3"), 400, "from 1 to 5"),
        ("rating 3.5", person.rate(position, clip, 3.5), 400, "from 1 to 5"),
        ("rating true", person.rate(position, clip, True), 400, "from 1 to 5"),
        (
            "no rating",
            person.client.post(
                "/rate",
                json={"position": position, "clip": clip},
                headers={"X-CSRFToken": person.token},
            ),
            400,
            "rating must be",
        ),
        (
            "not JSON",
            person.client.post("/rate", data="rating=3", headers={"X-CSRFToken": person.token}),
            400,
            "expected a JSON object",
        ),
        (
            "another's trial",
            person.rate(other_position, other_clip, 3),
            403,
            "not this participant's trial",
        ),
        (
            "out of order",
            person.rate(position + 1, next_clip, 3),
            403,
            "not this participant's trial",
        ),
        (
            "forged id",
            person.rate(position, "deadbeef0000", 3),
            403,
            "not this participant's trial",
        ),
        ("bad id", person.rate(position, "../../etc", 3), 400, "clip must be the id"),
        (
            "no CSRF",
            person.client.post("/rate", json={"position": position, "clip": clip, "rating": 3}),
            400,
            "CSRF",
        ),
        ("wrong CSRF", person.rate(position, clip, 3, token="x" + person.token[1:]), 400, "CSRF"),
        (
            "no session",
            app.test_client().post("/rate", json={"position": 0, "clip": clip, "rating": 3}),
            400,
            "CSRF",
        ),
    ]


def test_bad_ratings_are_refused_and_change_nothing(app):
    before = None
    for name, response, status, message in _refusals(app):
        if before is None:
            before = snapshot(app)
        assert response.status_code == status, name
        assert message in response.get_json()["error"], name
        assert STATUS[response.get_json()["kind"]] == status, name  # the kind says the status
    assert snapshot(app) == before and not before[0]


def test_a_trial_out_of_order_in_the_own_sequence_is_refused(app):
    person = Participant(app)
    person.enrol()
    config = survey_state(app).config
    participant_id = snapshot(app)[1][0][0]
    sequence = draw_sequence(config, participant_id)
    before = snapshot(app)
    response = person.rate(2, sequence[2].clip_id, 3)  # a later trial of this participant
    assert response.status_code == 409 and "not the current one" in response.get_json()["error"]
    assert response.get_json()["kind"] == "out_of_order"
    assert snapshot(app) == before


def test_consent_and_questions_must_be_answered(app):
    person = Participant(app)
    refused = person.client.post("/consent", data={"csrf_token": person.token})
    assert refused.status_code == 400 and "tick the box" in refused.get_data(as_text=True)
    assert person.client.post("/consent", data={"agree": "yes"}).status_code == 400  # no CSRF
    assert snapshot(app)[1] == []  # nobody enrolled
    assert person.client.get("/trial").headers["Location"] == "/"
    person.client.post("/consent", data={"agree": "yes", "csrf_token": person.token})
    bad = person.client.post(
        "/about",
        data={"csrf_token": person.token, "age_group": "<script>", "piano_experience": "none"},
    )
    page = bad.get_data(as_text=True)
    assert bad.status_code == 400 and page.count("Please answer this question.") == 2
    assert "<script>" not in page
    assert person.client.get("/trial").headers["Location"] == "/about"


def test_nothing_a_participant_receives_names_a_condition(app, study):
    config = read_survey_config(study)
    secrets_ = set()
    for clip in config.of_kind("trial"):
        secrets_ |= {clip.piece, clip.performer, clip.take}
    person = Participant(app, headers={"Accept-Language": "en"})
    received = [person.first]
    received.append(
        person.client.post("/consent", data={"agree": "yes", "csrf_token": person.token})
    )
    received.append(person.client.get("/about"))
    received.append(
        person.client.post(
            "/about",
            data={
                "csrf_token": person.token,
                "age_group": "20s",
                "instrument_experience": "none",
                "piano_experience": "none",
            },
        )
    )
    received.append(person.client.get("/instructions"))
    received.append(person.client.post("/instructions", data={"csrf_token": person.token}))
    while True:
        page = person.client.get("/trial")
        received.append(page)
        if page.status_code != 200:
            break
        position, clip = re.search(
            r'data-position="(\d+)" data-clip="(\w+)"', page.get_data(as_text=True)
        ).groups()
        received.append(person.client.get(f"/clips/{clip}.mp4", headers={"Range": "bytes=0-1023"}))
        received.append(person.rate(int(position), clip, 3))
    received += [
        person.client.get("/done"),
        person.client.get("/static/player.js"),
        person.client.get("/static/survey.css"),
        person.client.get("/healthz"),
    ]
    labels = [
        config.survey.texts[lang][f"rating_{k}"]
        for lang in config.survey.texts
        for k in range(1, 6)
    ]
    labels += [
        "recorded from a real pianist",
        "generated by a computer",
        "were recorded",
        "were generated",
        "recorded from a pianist, or generated",
        "clearly generated",
        "clearly human",
    ]
    for response in received:
        text = response.get_data(as_text=True) if not response.mimetype.startswith("video") else ""
        text += " ".join(f"{k}: {v}" for k, v in response.headers.items())
        response.close()
        for label in labels:
            text = text.replace(label, "")
        lowered = text.lower()
        assert "human" not in lowered and "generated" not in lowered, response.request.path
        for secret in secrets_:
            assert secret not in text, (secret, response.request.path)


def test_clips_support_range_requests_and_cache_headers(app, study):
    person = Participant(app)
    person.enrol()
    _, clip = person.trial()
    data = survey_state(app).config.clips[clip].path.read_bytes()
    part = person.client.get(f"/clips/{clip}.mp4", headers={"Range": "bytes=100-199"})
    assert part.status_code == 206 and part.data == data[100:200]
    assert part.headers["Content-Range"] == f"bytes 100-199/{len(data)}"
    assert part.headers["Accept-Ranges"] == "bytes" and "max-age" in part.headers["Cache-Control"]
    whole = person.client.get(f"/clips/{clip}.mp4")
    assert whole.data == data and whole.mimetype == "video/mp4"
    etag = whole.headers["ETag"]
    part.close()
    whole.close()
    with person.client.get(f"/clips/{clip}.mp4", headers={"If-None-Match": etag}) as cached:
        assert cached.status_code == 304
    with app.test_client().get(f"/clips/{clip}.mp4") as anonymous:
        assert anonymous.status_code == 404  # not without a session
    with person.client.get("/clips/ffffffffffff.mp4") as unknown:
        assert unknown.status_code == 404
    with person.client.get("/clips/manifest.mp4") as manifest:
        assert manifest.status_code == 404


def test_japanese_by_browser_language_and_by_switch(app):
    person = Participant(app, headers={"Accept-Language": "ja,en;q=0.5"})
    page = person.first.get_data(as_text=True)
    assert 'lang="ja"' in page and "ご協力のお願い" in page
    english = person.client.get("/?lang=en").get_data(as_text=True)
    assert 'lang="en"' in english and "Taking part" in english
    person.enrol()  # in English (the switch above)
    person.client.get("/trial?lang=ja")  # switched in mid-study
    trial = person.client.get("/trial").get_data(as_text=True)
    for label in (
        "明らかに生成データ",
        "おそらく生成データ",
        "分からない",
        "おそらく実演奏データ",
        "明らかに実演奏データ",
    ):
        assert label in trial.replace("\u200b", "")  # the labels' break hints aside
    person.finish()
    assert _export(app)[0]["language"] == "ja"


def test_admin_needs_the_token(app):
    participant = Participant(app)
    participant.enrol()
    participant.finish()
    admin = app.test_client()
    login = admin.get("/admin")
    token = Participant.csrf(login.get_data(as_text=True))
    assert "Admin token" in login.get_data(as_text=True)
    assert admin.get("/admin/results.csv").status_code == 403
    wrong = admin.post("/admin/login", data={"token": "wrong-token", "csrf_token": token})
    assert wrong.status_code == 403 and "Wrong or missing admin token" in wrong.get_data(
        as_text=True
    )
    assert admin.get("/admin/progress.json").status_code == 403
    assert admin.post("/admin/login", data={"token": "right-token"}).status_code == 400  # no CSRF
    assert (
        admin.post("/admin/login", data={"token": "right-token", "csrf_token": token}).status_code
        == 302
    )
    page = admin.get("/admin").get_data(as_text=True)
    assert re.search(r'id="started">1<', page) and re.search(r'id="completed">1<', page)
    download = admin.get("/admin/results.csv")
    assert download.data.decode() == results_csv(survey_state(app).store)[0]
    bearer = app.test_client().get(
        "/admin/progress.json", headers={"Authorization": "Bearer right-token"}
    )
    progress = bearer.get_json()
    assert progress["counts"]["completed"] == 1 and progress["counts"]["ratings"] == 7
    assert sum(row["ratings"] for row in progress["clips"]) == 6
    assert all(row["mean"] is None for row in progress["clips"])  # hidden unless asked for


def test_completion_redirect_and_attention_checks(tmp_path, make_app):
    study = tiny_survey_study(
        tmp_path,
        pieces=2,
        survey='completion_url = "https://app.prolific.com/submissions/complete?cc={code}"\n'
        'completion_code = "C0DE42"\npractice_trials = 0\n'
        '[[survey.attention_checks]]\nfile = "stimuli/check.mp4"\nanswers = [1]\n',
    )
    clip = next((tmp_path / "stimuli").glob("*.mp4"))
    (tmp_path / "stimuli" / "check.mp4").write_bytes(clip.read_bytes())
    app = make_app(study)
    config = survey_state(app).config
    check = config.of_kind("check")[0].clip_id
    person = Participant(app)
    person.enrol()
    person.finish(rating_of=lambda clip: 3)  # 3 is not the check's answer
    done = person.client.get("/done").get_data(as_text=True)
    assert 'href="https://app.prolific.com/submissions/complete?cc=C0DE42"' in done
    rows = _export(app)
    assert len(rows) == 4 and check not in {r["stimulus_id"] for r in rows}
    assert {(r["checks_total"], r["checks_failed"]) for r in rows} == {("1", "1")}


def test_a_study_given_by_a_relative_path_serves_its_clips(study, monkeypatch, make_app):
    monkeypatch.chdir(study.parent.parent)  # as 'm2p-eval serve demo/study.toml' from the project
    app = make_app(study.relative_to(study.parent.parent))
    person = Participant(app)
    person.enrol()
    _, clip = person.trial()
    with person.client.get(f"/clips/{clip}.mp4") as response:
        assert response.status_code == 200
        assert response.data == survey_state(app).config.clips[clip].path.read_bytes()


def test_every_refusal_of_the_store_has_its_own_kind_and_a_status():
    """The domain errors the store raises: each kind distinct, each with a 4xx status."""
    import m2p_eval.survey.storage.errors as errors

    refusals = [
        value
        for value in vars(errors).values()
        if isinstance(value, type) and issubclass(value, errors.SurveyRefusal)
    ]
    kinds = [refusal.kind for refusal in refusals if refusal is not errors.SurveyRefusal]
    assert len(kinds) == len(set(kinds)) == len(refusals) - 1 >= 8
    assert all(400 <= STATUS[kind] < 500 for kind in kinds)
    assert STATUS[errors.SurveyRefusal.kind] == 400  # a refusal of no more particular kind
