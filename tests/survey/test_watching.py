"""Watching enforced by the server's clock: a rating sooner than its clip is long after the
server served the trial is refused and not stored; reloads are counted; honest answers pass.

The store's clock is a ManualClock the tests move (``watch``), so nothing here sleeps."""

from __future__ import annotations

import pandas as pd
import pytest
import sqlalchemy as sa

from m2p_eval.errors import InputError
from m2p_eval.survey.app import create_app
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import make_engine, ratings, trials
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant, watch_check_app

CLIP_S = 1.0  # tiny clips: the server asks for 1.0 s - 0.5 s tolerance = 0.5 s


@pytest.fixture()
def app(tmp_path):
    with watch_check_app(tmp_path, CLIP_S) as made:
        yield made


def watch(app, seconds: float) -> None:
    """Let ``seconds`` pass on the server's clock (the participant watches)."""
    survey_state(app).store.clock.advance(seconds)


def stored(app) -> int:
    with survey_state(app).store.engine.connect() as conn:
        return conn.execute(sa.select(sa.func.count()).select_from(ratings)).scalar()


def test_the_script_that_rated_without_watching_is_refused_every_time(app):
    """What the cheating script did: load the trial page, post at once with forged client
    timings (a long watch, a slow answer); and post for trials whose page it never loaded."""
    person = Participant(app)
    person.enrol()
    refused = 0
    position, clip = person.trial()
    for _ in range(3):
        answer = person.rate(position, clip, 4, watched_s=15.0, response_ms=2500, plays=1)
        assert answer.status_code == 425, answer.get_data(as_text=True)
        assert "watch the whole clip" in answer.get_json()["error"]
        assert answer.get_json()["wait_s"] == 0.5  # the clock stood still: all of it
        assert answer.get_json()["kind"] == "too_early"
        refused += 1
    # the next trial's page was never served: that answer is refused too (not the current one)
    config = survey_state(app).config
    other = next(c for c in config.clips if c != clip)
    assert person.rate(position + 1, other, 4, watched_s=15.0).status_code in (403, 409)
    assert stored(app) == 0
    with survey_state(app).store.engine.connect() as conn:
        early = conn.execute(sa.select(trials.c.early_ratings).where(trials.c.position == 0))
        assert early.scalar() == refused  # logged against the trial
    assert person.client.get("/done").status_code == 302  # no completion code


def test_an_honest_participant_who_waits_is_stored_with_the_servers_timings(app):
    person = Participant(app)
    person.enrol()
    seen = 0
    while (current := person.trial()) is not None:
        if seen == 1:
            person.trial()  # a reload of the second trial: the page is served again
        person.download(current[1])
        watch(app, 0.55)
        answer = person.rate(*current, 3, watched_s=1.0, response_ms=400)
        assert answer.status_code == 200, answer.get_data(as_text=True)
        seen += 1
    text, _ = results_csv(survey_state(app).store)
    table = pd.read_csv(__import__("io").StringIO(text), comment="#")
    assert len(table) == 4 and table.presented_at.notna().all()
    assert (table.server_watch_s >= 0.5).all() and (table.early_ratings == 0).all()
    # the second trial shown was the practice's successor: the first analysed row
    assert sorted(table.page_loads.tolist()) == [1, 1, 1, 2]


def test_fraction_zero_lets_a_fast_client_through(tmp_path):
    study = tiny_survey_study(tmp_path, pieces=2, clip_s=CLIP_S)  # the helper's 0.0
    app = create_app(study, f"sqlite:///{tmp_path / 'z.db'}", admin_token="t", announce=False)
    person = Participant(app)
    person.enrol()
    assert len(person.finish()) == 5
    survey_state(app).store.engine.dispose()


def test_a_database_from_before_the_watch_check_is_refused_clearly(tmp_path):
    study = tiny_survey_study(tmp_path, pieces=2)
    url = f"sqlite:///{tmp_path / 'old.db'}"
    engine = make_engine(url)
    with engine.begin() as conn:  # the trials table as older versions made it
        conn.execute(
            sa.text(
                "CREATE TABLE trials (participant_id VARCHAR(32), position INTEGER, "
                "clip_id VARCHAR(32), presented_at VARCHAR(32))"
            )
        )
    engine.dispose()
    with pytest.raises(InputError, match="made by an older m2p-eval .*early_ratings, page_loads"):
        create_app(study, url, admin_token="t", announce=False)


@pytest.mark.slow
def test_analyze_flags_from_the_servers_clock(app, tmp_path, capsys):
    """A rater who tried to answer early, then reloaded and answered at once after the clip's
    end, is flagged from the server's timings, the browser's claims shown beside."""
    from m2p_eval.cli import main

    honest, hasty = Participant(app), Participant(app)
    for person in (honest, hasty):
        person.enrol(clock=survey_state(app).store.clock)
    while (current := honest.trial()) is not None:
        honest.download(current[1])
        watch(app, 1.5)  # half a second after the clip's end
        assert honest.rate(*current, 1 + current[0] % 4, response_ms=800).status_code == 200
    while (current := hasty.trial()) is not None:
        rating = 2 + current[0] % 4
        hasty.download(current[1])
        assert hasty.rate(*current, rating, response_ms=2500).status_code == 425
        hasty.trial()  # a reload: the clip is shown again
        watch(app, 0.55)
        assert hasty.rate(*current, rating, response_ms=2500, plays=2).status_code == 200
    text, _ = results_csv(survey_state(app).store)
    results = tmp_path / "results.csv"
    results.write_text(text)
    assert main(["analyze", str(results), "-o", str(tmp_path / "a"), "--format", "md"]) == 0
    flags = pd.read_csv(tmp_path / "a" / "flags.csv", comment="#")
    reasons = dict(zip(flags.participant_id, flags.reasons, strict=True))
    table = pd.read_csv(results, comment="#")
    hasty_id = table.loc[table.early_ratings > 0, "participant_id"].iloc[0]
    assert set(reasons) == {hasty_id}
    assert "tried 4 time(s) to answer before a clip ended" in reasons[hasty_id]
    assert "shown 4 trial page(s) again" in reasons[hasty_id]
    assert "server clock" in reasons[hasty_id] and "the browser said 2500 ms" in reasons[hasty_id]
    assert set(table.replays_allowed) == {0}  # the study's, recorded with every rating
    assert "played 4 clip(s) more often than the study allows" in reasons[hasty_id]


def test_downloads_from_the_first_byte_are_counted_against_the_trial(app):
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    for headers in ({"Range": "bytes=0-"}, {"Range": "bytes=100-"}, {}, {"If-None-Match": '"x"'}):
        with person.client.get(f"/clips/{clip}.mp4", headers=headers) as response:
            assert response.status_code in (200, 206, 304)
    watch(app, 0.55)
    assert person.rate(position, clip, 3).status_code == 200
    position, clip = person.trial()
    # a revalidation that the server answers in full: the clip is served, not counted a download
    assert person.download(clip, {"If-None-Match": '"x"'}).status_code == 200
    watch(app, 0.55)
    assert person.rate(position, clip, 4).status_code == 200
    text, _ = results_csv(survey_state(app).store)
    table = pd.read_csv(__import__("io").StringIO(text), comment="#")
    # the first analysed trial was not downloaded at all here (the practice was, twice)
    assert table.clip_downloads.tolist() == [0]
    with survey_state(app).store.engine.connect() as conn:
        counts = dict(conn.execute(sa.select(trials.c.position, trials.c.clip_downloads)).all())
    assert counts[0] == 2  # from the first byte: the start and the plain request, not the rest
    with survey_state(app).store.engine.connect() as conn:
        first = conn.execute(
            sa.select(trials.c.presented_at, trials.c.clip_first_requested_at).where(
                trials.c.position == 0
            )
        ).one()
    assert first.presented_at <= first.clip_first_requested_at  # the page, then its clip
    assert table.clip_first_requested_at.isna().all()  # never fetched: no time


def test_the_watch_is_timed_to_the_millisecond_by_the_servers_clock(app):
    """A millisecond short of the watch the server asks for is refused, and says how long to
    wait; the full watch is accepted."""
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    person.download(clip)
    watch(app, 0.499)
    early = person.rate(position, clip, 4)
    assert early.status_code == 425 and early.get_json()["wait_s"] == 0.001
    watch(app, 0.001)
    assert person.rate(position, clip, 4).status_code == 200
    assert stored(app) == 1


def test_only_requests_no_media_element_makes_count_as_plain(app):
    """A whole-file answer counts as a plain request unless it came from a media element: one
    with a Range header (Chromium, Firefox, Safari) or ``Sec-Fetch-Dest: video`` or ``audio``
    (WebKitGTK's player asks for the whole file); a 304 sends nothing."""
    person = Participant(app)
    person.enrol()
    _, clip = person.trial()
    requests = (
        ({}, 1),
        ({"Sec-Fetch-Dest": "empty"}, 1),  # fetch() from a page: not a player's request
        ({"Sec-Fetch-Dest": "document"}, 1),  # the clip opened as a page of its own
        ({"Sec-Fetch-Dest": "video"}, 0),
        ({"Sec-Fetch-Dest": "Audio"}, 0),
        ({"Range": "bytes=0-"}, 0),
        ({"Range": "bytes=0-", "Sec-Fetch-Dest": "empty"}, 0),
    )
    store = survey_state(app).store
    for headers, counted in requests:
        with store.engine.connect() as conn:
            before = conn.execute(sa.select(sa.func.sum(trials.c.clip_plain_requests))).scalar()
        assert person.download(clip, headers).status_code in (200, 206)
        with store.engine.connect() as conn:
            after = conn.execute(sa.select(sa.func.sum(trials.c.clip_plain_requests))).scalar()
        assert after - before == counted, headers
