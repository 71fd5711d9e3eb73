"""The admin view against a study with participants at every step (about you, instructions, in
the clips, on a pause, done, screened out, dropped, flagged): its table, funnel, completion
times, complete pairs per piece (against results.csv), hidden means and the enrolment switch."""

from __future__ import annotations

import io
import re
from datetime import datetime, timedelta

import pandas as pd
import pytest
import sqlalchemy as sa

from m2p_eval.survey.app import create_app
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import (
    ManualClock,
    admin_events,
    participants,
    stamp,
    stamp_before,
)
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant, own_address

IPHONE = (
    "Mozilla/5.0 (iPhone; CPU iPhone OS 17_5 like Mac OS X) AppleWebKit/605.1.15 "
    "(KHTML, like Gecko) Version/17.5 Mobile/15E148 Safari/604.1"
)
FIREFOX = "Mozilla/5.0 (X11; Linux x86_64; rv:140.0) Gecko/20100101 Firefox/140.0"
SURVEY = "min_watch_fraction = 1.0\nbreak_every = 3\nmax_video_reports = 1\ntarget_participants = 4"


def _pid(person: Participant) -> str:
    with person.client.session_transaction() as session:
        return session["pid"]


def _set(app, person, **values) -> None:
    with survey_state(app).store.engine.begin() as conn:
        conn.execute(
            sa.update(participants)
            .where(participants.c.participant_id == _pid(person))
            .values(**values)
        )


def _rate(clock: ManualClock, person, rating_of, count: int | None = None) -> int:
    """Rate up to ``count`` trials (all when None), each clip downloaded whole and rated 2 s
    after its page on the server's clock (tiny_survey_study's clips last 1 s: answered 1 s
    after the end, not fast); returns how many."""
    done = 0
    while count is None or done < count:
        current = person.trial()
        if current is None:
            break
        person.download()  # as the player does: the whole clip
        clock.advance(2.0)
        assert person.rate(*current, rating_of(current)).status_code == 200
        done += 1
    return done


def _person(app, agent: str = FIREFOX, query: str = "") -> Participant:
    client = app.test_client()
    client.environ_base["HTTP_USER_AGENT"] = agent
    own_address(client)
    person = Participant.__new__(Participant)
    person.app, person.client, person.headers = app, client, {}
    person.first = client.get("/" + query)
    person.token = Participant.csrf(person.first.get_data(as_text=True))
    return person


@pytest.fixture
def running(tmp_path):
    """A running study: participants at every step, their expected status and step."""
    study = tiny_survey_study(tmp_path, pieces=3, checks=1, survey=SURVEY)
    clock = ManualClock()
    url = f"sqlite:///{tmp_path / 'survey.sqlite'}"
    app = create_app(study, url, admin_token="t", announce=False, clock=clock)
    config = survey_state(app).config
    check = next(c.clip_id for c in config.of_kind("check"))
    answer = {c.clip_id: c.answers[0] for c in config.clips.values() if c.kind == "check"}
    honest = lambda current: answer.get(current[1], 1 + current[0] % 5)  # noqa: E731
    people = {}

    at_about = _person(app, IPHONE, "?PROLIFIC_PID=pp-about")
    at_about.client.post("/consent", data={"agree": "yes", "csrf_token": at_about.token})
    people["about"] = (at_about, "active", "about")

    at_instructions = _person(app)
    at_instructions.client.post(
        "/consent", data={"agree": "yes", "csrf_token": at_instructions.token}
    )
    at_instructions.client.post(
        "/about",
        data={
            "csrf_token": at_instructions.token,
            "age_group": "30s",
            "instrument_experience": "none",
            "piano_experience": "none",
        },
    )
    people["instructions"] = (at_instructions, "active", "instructions")

    in_clips = _person(app)
    in_clips.enrol(clock=clock)
    _rate(clock, in_clips, honest, 2)
    people["clips"] = (in_clips, "active", "trials")

    paused = _person(app)
    paused.enrol(clock=clock)
    _rate(clock, paused, honest, 3)  # a pause comes before the fourth clip
    assert paused.client.get("/trial").headers["Location"] == "/break"
    people["break"] = (paused, "active", "break")

    done = _person(app, IPHONE, "?PROLIFIC_PID=pp-done")
    done.enrol(clock=clock)
    assert _rate(clock, done, honest) == config.n_trials
    people["done"] = (done, "completed", "done")

    careless = _person(app)  # the same answer everywhere, the check failed, one early answer
    careless.enrol(clock=clock)
    # the early answer on a stimulus (results.csv, which the screening reads, holds only those):
    # the practice trials and a check placed before it are answered first
    while config.media(careless.trial()[1]).kind != "trial":
        _rate(clock, careless, lambda current: 1 if current[1] == check else 3, 1)
    position, clip = careless.trial()
    assert careless.rate(position, clip, 3).status_code == 425  # sooner than the clip: refused
    _rate(clock, careless, lambda current: 1 if current[1] == check else 3)
    people["careless"] = (careless, "completed", "done")

    dropped = _person(app)
    dropped.enrol(clock=clock)
    _rate(clock, dropped, honest, 1)
    people["dropped"] = (dropped, "dropped", "trials")

    screened = _person(app)
    screened.enrol(clock=clock)
    people["screened"] = (screened, "screened", "screened")

    reporter = _person(app)
    reporter.enrol(clock=clock)
    position, clip = reporter.trial()
    reported = reporter.client.post(
        "/report",
        json={"position": position, "clip": clip, "details": "readyState 0"},
        headers={"X-CSRFToken": reporter.token},
    )
    assert reported.status_code == 200 and reported.get_json()["left"] == 0
    _rate(clock, reporter, honest)
    people["reporter"] = (reporter, "completed", "done")

    expected_s = config.expected_s
    _set(app, dropped, last_seen_at=stamp_before(2.5 * expected_s, clock))  # twice: out
    _set(app, in_clips, last_seen_at=stamp_before(1.5 * expected_s, clock))  # not yet
    _set(app, screened, step="screened")
    for key, minutes in (("done", 10), ("careless", 20), ("reporter", 30)):
        person = people[key][0]
        with survey_state(app).store.engine.begin() as conn:
            completed = conn.execute(
                sa.select(participants.c.completed_at).where(
                    participants.c.participant_id == _pid(person)
                )
            ).scalar()
        finished = datetime.fromisoformat(completed.replace("Z", "+00:00"))
        began = finished - timedelta(minutes=minutes)  # the consent read a minute before
        _set(
            app,
            person,
            started_at=stamp(began),
            consent_shown_at=stamp(began - timedelta(minutes=1)),
        )
    admin = app.test_client()
    token = Participant.csrf(admin.get("/admin").get_data(as_text=True))
    assert admin.post("/admin/login", data={"token": "t", "csrf_token": token}).status_code == 302
    yield app, admin, token, people, config
    survey_state(app).store.engine.dispose()


def _rows(page: str) -> dict[str, dict]:
    rows = {}
    for match in re.finditer(
        r'<tr data-participant="(\w+)" data-status="([^"]+)" data-step="(\w+)"[^>]*>(.*?)</tr>',
        page,
        re.S,
    ):
        cells = [
            re.sub(r"<[^>]+>", "", c).strip()
            for c in re.findall(r"<td[^>]*>(.*?)</td>", match[4], re.S)
        ]
        rows[match[1]] = {"status": match[2], "step": match[3], "cells": cells}
    return rows


def test_the_table_shows_everyone_where_they_are_with_the_servers_flags(running):
    app, admin, _token, people, config = running
    page = admin.get("/admin").get_data(as_text=True)
    rows = _rows(page)
    assert len(rows) == len(people)
    for key, (person, status, step) in people.items():
        row = rows[_pid(person)]
        assert (row["status"], row["step"]) == (status, step), key
    # the clip as the participant's page names it ("Video 1 of n": the practice not counted)
    practice, n = config.n_practice, config.n_trials - config.n_practice
    assert practice == 1
    assert rows[_pid(people["clips"][0])]["cells"][5] == f"2 / {n}"  # its third clip
    assert rows[_pid(people["break"][0])]["cells"][5] == f"2 / {n}"  # 3 done, a pause
    assert rows[_pid(people["dropped"][0])]["cells"][5] == f"1 / {n}"  # on its second
    assert rows[_pid(people["about"][0])]["cells"][5] == "–"
    assert rows[_pid(people["about"][0])]["cells"][1] == "pp-about"
    assert "phone, Mobile Safari 17; en" in rows[_pid(people["done"][0])]["cells"][8]
    assert "desktop, Firefox 140" in rows[_pid(people["clips"][0])]["cells"][8]
    code = rows[_pid(people["done"][0])]["cells"][9]
    assert re.fullmatch(r"M2P-[0-9A-F]{8}", code)
    flags = rows[_pid(people["careless"][0])]["cells"][3]
    assert "1 answer(s) refused as sooner than the clip" in flags
    assert "failed 1 attention check(s)" in flags
    assert "the same answer (3) to all 6 clips" in flags
    assert "1 video(s) reported as not playing" in rows[_pid(people["reporter"][0])]["cells"][3]
    assert rows[_pid(people["done"][0])]["cells"][3] == ""  # the honest one is not flagged
    counts = {k: int(v) for k, v in re.findall(r'<strong id="([\w-]+)">(\d+)</strong>', page)}
    assert counts == {
        "started": 9,
        "completed": 3,
        "in-progress": 4,  # about, instructions, in the clips (not silent long enough), paused
        "dropped": 1,
        "screened-out": 1,
        "flagged": 2,
        "ratings": sum(1 for _ in survey_state(app).store.rating_rows()),
    }
    minutes = round(2 * config.expected_s / 60, 1)
    assert f"silent for over {minutes} min counts as dropped" in page
    started = _person(app)  # a new participant, on the practice clip
    started.enrol()
    page = admin.get("/admin").get_data(as_text=True)
    assert _rows(page)[_pid(started)]["cells"][5] == "practice"


def test_the_funnel_and_completion_times(running):
    app, admin, _token, people, config = running
    view = admin.get("/admin/progress.json").get_json()
    funnel = {row["step"]: (row["reached"], row["dropped"]) for row in view["funnel"]}
    # about: all 9; instructions: all but one; trials: those who started the clips (7, the
    # screened one stopped before them); done: 3; the dropped one left in the clips
    assert funnel == {
        "about": (9, 0),
        "instructions": (8, 0),
        "trials": (6, 1),
        "done": (3, 0),
    }
    positions = {row["clip"]: (row["reached"], row["dropped"]) for row in view["positions"]}
    # the dropped one left on its second clip: it reached it, no one after it did
    assert positions[1] == (6, 0) and positions[2] == (6, 1) and positions[3] == (5, 0)
    assert positions[config.n_trials] == (3, 0)
    durations = view["durations"]
    assert durations["minutes"] == pytest.approx([10, 20, 30], abs=0.05)
    assert durations["median"] == pytest.approx(20, abs=0.05)
    assert sum(b["count"] for b in durations["bins"]) == 3
    page = admin.get("/admin").get_data(as_text=True)
    assert page.count("<rect ") == len(durations["bins"])


def test_complete_pairs_per_piece_match_the_results_file(running):
    app, admin, _token, _people, _config = running
    text, _ = results_csv(survey_state(app).store)
    frame = pd.read_csv(io.StringIO(text), comment="#")
    conditions = frame.groupby("piece")["condition"].unique().map(set)
    expected = {
        piece: sum(
            set(group.condition) >= conditions[piece]
            for _, group in frame[frame.piece == piece].groupby("participant_id")
        )
        for piece in conditions.index
    }
    view = admin.get("/admin/progress.json").get_json()
    assert {row["piece"]: row["complete"] for row in view["pairs"]} == expected
    assert {row["target"] for row in view["pairs"]} == {4}
    assert sorted(expected.values())[-1] == 3  # the three who finished (one skipped a clip)
    page = admin.get("/admin").get_data(as_text=True)
    for piece, complete in expected.items():
        row = re.search(rf'<tr data-piece="{piece}">(.*?)</tr>', page, re.S)[1]
        assert f'<td class="num">{complete}</td>' in row


def test_means_stay_hidden_until_asked_for_and_each_look_is_logged(running):
    app, admin, token, _people, _config = running
    page = admin.get("/admin").get_data(as_text=True)
    assert 'id="means-hidden"' in page and 'id="condition-means"' not in page
    assert all(row["mean"] is None for row in admin.get("/admin/progress.json").get_json()["clips"])
    assert admin.post("/admin/means", data={"show": "1"}).status_code == 400  # no CSRF token
    shown = admin.post("/admin/means", data={"show": "1", "csrf_token": token})
    assert shown.status_code == 302
    page = admin.get("/admin").get_data(as_text=True)
    text, _ = results_csv(survey_state(app).store)
    frame = pd.read_csv(io.StringIO(text), comment="#")
    for condition, mean in frame.groupby("condition")["rating"].mean().items():
        assert re.search(
            rf'<td translate="no">{condition}</td><td class="num">\d+</td><td class="num">{mean:.2f}</td>',
            page,
        )
    assert "showed the mean ratings" in page
    with survey_state(app).store.engine.connect() as conn:
        assert conn.execute(sa.select(admin_events.c.action)).scalars().all() == ["means_shown"]
    admin.post("/admin/means", data={"show": "0", "csrf_token": token})
    assert 'id="means-hidden"' in admin.get("/admin").get_data(as_text=True)
    other = app.test_client()  # another admin session: hidden again for them
    assert (
        other.get("/admin/progress.json", headers={"Authorization": "Bearer t"}).get_json()[
            "clips"
        ][0]["mean"]
        is None
    )


def test_enrolment_closes_and_reopens_and_those_in_carry_on(running):
    app, admin, token, people, _config = running
    assert admin.post("/admin/enrolment", data={"open": "0"}).status_code == 400  # no CSRF
    assert (
        admin.post("/admin/enrolment", data={"open": "0", "csrf_token": token}).status_code == 302
    )
    newcomer = app.test_client().get("/")
    assert newcomer.status_code == 403
    assert "This study is not open right now" in newcomer.get_data(as_text=True)
    assert people["clips"][0].trial() is not None  # already in: carries on
    page = admin.get("/admin").get_data(as_text=True)
    assert 'id="enrolment-switch">Reopen enrolment<' in page and "closed enrolment" in page
    admin.post("/admin/enrolment", data={"open": "1", "csrf_token": token})
    assert app.test_client().get("/").status_code == 200
    assert "reopened enrolment" in admin.get("/admin").get_data(as_text=True)
    assert app.test_client().post("/admin/enrolment", data={"open": "0"}).status_code in (400, 403)


def test_the_admin_pages_carry_no_participant_chrome(running):
    app, admin, _token, _people, config = running
    page = admin.get("/admin").get_data(as_text=True)
    assert config.survey.texts["en"]["title"] not in page  # "Piano motion study": the participants'
    assert "survey.css" not in page and "admin.css" in page
    assert re.search(r'<meta http-equiv="refresh" content="\d+">', page)
    assert re.search(r'id="as-of">As of \d\d:\d\d:\d\d UTC', page)
    japanese = admin.get("/admin?lang=ja").get_data(as_text=True)
    assert "参加者" in japanese and "離脱の位置" in japanese


def test_show_means_from_the_start(tmp_path):
    study = tiny_survey_study(tmp_path, pieces=2, survey=SURVEY)
    clock = ManualClock()
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    app = create_app(study, url, admin_token="t", announce=False, show_means=True, clock=clock)
    person = _person(app)
    person.enrol()
    _rate(clock, person, lambda current: 4)
    view = app.test_client().get("/admin/progress.json", headers={"Authorization": "Bearer t"})
    means = view.get_json()["condition_means"]
    assert means == {"generated": {"ratings": 2, "mean": 4.0}, "human": {"ratings": 2, "mean": 4.0}}
    admin = app.test_client()
    token = Participant.csrf(admin.get("/admin").get_data(as_text=True))
    admin.post("/admin/login", data={"token": "t", "csrf_token": token})
    page = admin.get("/admin").get_data(as_text=True)
    assert 'id="condition-means"' in page and 'id="hide-means"' not in page  # the server's choice
    assert "started the server with --show-means" in page
    admin.get("/admin/results.csv")
    assert "downloaded results.csv" in admin.get("/admin").get_data(as_text=True)
    survey_state(app).store.engine.dispose()


def test_a_participant_is_dropped_once_silent_for_longer_than_allowed(tmp_path):
    """The dropping rule by the server's clock, moved by the test: active until silent for
    ``dropped_after_min``, dropped after, active again once seen."""
    study = tiny_survey_study(tmp_path, pieces=2, survey="dropped_after_min = 5")
    clock = ManualClock()
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    app = create_app(study, url, admin_token="t", announce=False, clock=clock)
    person = _person(app)
    person.enrol()
    admin = app.test_client()

    def status() -> str:
        view = admin.get("/admin/progress.json", headers={"Authorization": "Bearer t"})
        return view.get_json()["people"][0]["status"]

    clock.advance(300)  # silent for exactly the five minutes: not yet
    assert status() == "active"
    clock.advance(0.001)
    assert status() == "dropped"
    assert person.trial() is not None  # seen again: back among the active
    assert status() == "active"
    survey_state(app).store.engine.dispose()


def _clip_rows(page: str) -> dict[str, list[str]]:
    """The clips table's rows by clip id: their cells' text."""
    rows = {}
    for clip, body in re.findall(r'<tr data-stimulus="(\w+)"[^>]*>(.*?)</tr>', page, re.S):
        rows[clip] = [
            re.sub(r"<[^>]+>", "", c).strip()
            for c in re.findall(r"<td[^>]*>(.*?)</td>", body, re.S)
        ]
    return rows


def test_the_clips_table_and_the_flags_count_the_same_refusals(running):
    """An answer refused on a stimulus is in the clips table and the flags alike; one refused
    on a practice clip in neither (the practice is not analysed), and the page says so."""
    app, admin, _token, people, config = running
    clock = survey_state(app).store.clock
    early = _person(app)
    early.enrol(clock=clock)
    position, clip = early.trial()
    assert config.media(clip).kind == "practice"
    assert early.rate(position, clip, 3).status_code == 425  # sooner than the clip: refused
    page = admin.get("/admin").get_data(as_text=True)
    clips = _clip_rows(page)
    assert clip not in clips and "an answer refused on a practice clip is not counted" in page
    refused = sum(int(cells[8]) for cells in clips.values())
    flagged = re.findall(r"(\d+) answer\(s\) refused as sooner than the clip", page)
    assert refused == sum(int(n) for n in flagged) == 1  # the careless one's, on a stimulus
    assert _rows(page)[_pid(early)]["cells"][3] == ""  # not flagged for the practice's


def test_a_side_by_side_clip_is_listed_with_both_halves(tmp_path):
    study = tiny_survey_study(
        tmp_path, pieces=2, conditions=("human", "beats", "nobeats"), design="preference"
    )
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    config = survey_state(app).config
    person = Participant(app)
    person.enrol()
    person.finish()
    admin = app.test_client()
    token = Participant.csrf(admin.get("/admin").get_data(as_text=True))
    admin.post("/admin/login", data={"token": "t", "csrf_token": token})
    page = admin.get("/admin").get_data(as_text=True)
    rows = _clip_rows(page)
    stimuli = [clip for clip in rows if clip in config.clips and config.clips[clip].kind == "trial"]
    assert len(stimuli) == 6  # one participant: each of 2 pieces x 3 pairs once
    for clip in stimuli:
        shown = config.clips[clip]
        assert rows[clip][3] == f"{shown.condition} | {shown.right_condition}"
        assert shown.condition != shown.right_condition
    assert "Condition (left | right)" in page
    survey_state(app).store.engine.dispose()


def test_the_histograms_tallest_count_is_inside_the_picture(running):
    _app, admin, _token, _people, _config = running
    page = admin.get("/admin").get_data(as_text=True)
    top = min(float(y) for y in re.findall(r'<text x="[\d.]+" y="([\d.]+)" class="count">', page))
    assert top >= 11  # the count's 11 px text ends at its baseline: all of it shown


def test_serve_help_explains_the_admin_page(capsys):
    from m2p_eval.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["serve", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for needed in (
        "/admin",
        "admin token",
        "M2P_ADMIN_TOKEN",
        "PROLIFIC_PID",
        "--show-means",
        "M2P_SECURE_COOKIES=1",
        "--workers 4 --db postgresql+psycopg://",
        "progress.json",
    ):
        assert needed in text, needed
