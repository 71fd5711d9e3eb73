"""No answer without the clip: under the watch check a rating is accepted only once the server
has sent the participant every byte of the clip, over one request or several (the preload
counts). Forged Range requests through Flask's client: none, partial, overlapping, pieces that
sum to the whole, HEAD and 304 answers (which send nothing), another participant's download.

The store's clock is a ManualClock the tests move past the clip's length, so the server's
watch check alone never refuses here: what refuses is the missing bytes."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from m2p_eval.survey.app import create_app
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import trials
from m2p_eval.survey.storage.served import covers, format_ranges, merged, parse_ranges
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant, watch_check_app

CLIP_S = 1.0


@pytest.fixture()
def app(tmp_path):
    with watch_check_app(tmp_path, CLIP_S) as made:
        yield made


def _size(app, clip: str) -> int:
    """The clip's length in bytes."""
    return survey_state(app).config.media(clip).path.stat().st_size


def _trial(app, position: int) -> sa.Row:
    with survey_state(app).store.engine.connect() as conn:
        return conn.execute(sa.select(trials).where(trials.c.position == position)).one()


def _ready(app) -> tuple[Participant, int, str]:
    """An enrolled participant on their first trial, the clip's length watched."""
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    survey_state(app).store.clock.advance(CLIP_S + 0.5)
    return person, position, clip


def _refused(person: Participant, position: int, clip: str) -> None:
    answer = person.rate(position, clip, 3)
    assert answer.status_code == 425, answer.get_data(as_text=True)
    assert answer.get_json()["kind"] == "clip_not_served"
    assert "watch the whole clip" in answer.get_json()["error"]


def test_the_interval_set_merges_overlaps_and_neighbours():
    ranges: list[tuple[int, int]] = []
    for start, stop in ((100, 200), (0, 50), (150, 300), (50, 100), (400, 500)):
        ranges = merged(ranges, start, stop)
    assert ranges == [(0, 300), (400, 500)]
    assert not covers(ranges, 500) and covers(merged(ranges, 290, 410), 500)
    assert not covers([(1, 500)], 500) and not covers([], 0)
    text = format_ranges("abc", ranges)
    assert text == "abc:0-300,400-500" and parse_ranges(text, "abc") == ranges
    assert parse_ranges(text, "other") == [] and parse_ranges("", "abc") == []


def test_a_rating_without_any_download_is_refused_and_counted(app):
    """The bot of issue 25: it never fetched the clip and answered after the clip's length."""
    person, position, clip = _ready(app)
    for _ in range(2):
        _refused(person, position, clip)
    row = _trial(app, position)
    assert row.early_ratings == 2 and row.clip_served_at is None and row.clip_downloads == 0


def test_the_moov_alone_is_a_range_that_counts_but_not_the_clip(app):
    """``Range: bytes=1-65535`` (the sample tables, not the pictures) is recorded, not whole."""
    person, position, clip = _ready(app)
    size = _size(app, clip)
    part = person.download(clip, {"Range": "bytes=1-65535"})
    assert part.status_code == 206
    _refused(person, position, clip)
    row = _trial(app, position)
    assert row.clip_bytes_served == f"{clip}:1-{min(65536, size)}"
    assert row.clip_downloads == 0  # not from the first byte
    # the one byte missing, then accepted
    assert person.download(clip, {"Range": "bytes=0-0"}).status_code == 206
    if size > 65536:
        _refused(person, position, clip)
        person.download(clip, {"Range": "bytes=65536-"})
    assert person.rate(position, clip, 3).status_code == 200


def test_overlapping_pieces_that_sum_to_the_whole_are_accepted(app):
    person, position, clip = _ready(app)
    size = _size(app, clip)
    half, third = size // 2, size // 3
    pieces = [(half, size - 2), (0, third), (third - 10, half + 10)]  # inclusive ends
    for start, end in pieces:
        assert person.download(clip, {"Range": f"bytes={start}-{end}"}).status_code == 206
        _refused(person, position, clip)  # the last byte is still missing
    person.download(clip, {"Range": "bytes=-1"})  # a suffix range: the last byte
    assert _trial(app, position).clip_bytes_served == f"{clip}:0-{size}"
    assert person.rate(position, clip, 3).status_code == 200


def test_scattered_bytes_are_recorded_up_to_a_cap_and_the_whole_clip_still_counts(app):
    """A script asking for every other byte leaves a small record; then the whole clip counts."""
    from m2p_eval.survey.storage.served import MAX_RANGES

    person, position, clip = _ready(app)
    for k in range(MAX_RANGES + 20):
        assert person.download(clip, {"Range": f"bytes={2 * k + 1}-{2 * k + 1}"}).status_code == 206
    kept = parse_ranges(_trial(app, position).clip_bytes_served, clip)
    assert len(kept) == MAX_RANGES and kept[-1] == (2 * MAX_RANGES - 1, 2 * MAX_RANGES)
    _refused(person, position, clip)
    assert person.download(clip, {"Range": "bytes=0-"}).status_code == 206
    assert person.rate(position, clip, 3).status_code == 200


def test_head_304_and_unsatisfiable_ranges_send_nothing_and_count_nothing(app):
    person, position, clip = _ready(app)
    size = _size(app, clip)
    with person.client.head(f"/clips/{clip}.mp4") as head:
        assert head.status_code == 200
    etag = person.download(clip, {"Range": "bytes=0-9"}).headers["ETag"]
    assert person.download(clip, {"If-None-Match": etag}).status_code == 304
    assert person.download(clip, {"Range": f"bytes={size}-"}).status_code == 416
    _refused(person, position, clip)
    assert _trial(app, position).clip_bytes_served == f"{clip}:0-10"
    # once it was all served, the browser's cache (a 304) replays it: accepted
    assert person.download(clip, {}).status_code == 200
    assert person.download(clip, {"If-None-Match": etag}).status_code == 304
    assert person.rate(position, clip, 3).status_code == 200


def _pid(person: Participant) -> str:
    with person.client.session_transaction() as cookie:
        return cookie["pid"]


def test_another_participants_download_is_not_this_ones(app):
    person, position, clip = _ready(app)
    other = Participant(app)
    other.enrol()
    assert other.download(clip, {}).status_code == 200  # their trial of it, if they have one
    _refused(person, position, clip)
    with survey_state(app).store.engine.connect() as conn:
        served = dict(
            conn.execute(
                sa.select(trials.c.participant_id, trials.c.clip_bytes_served).where(
                    trials.c.clip_id == clip
                )
            ).all()
        )
    assert served[_pid(person)] == ""
    assert served.get(_pid(other), f"{clip}:0-{_size(app, clip)}") == f"{clip}:0-{_size(app, clip)}"


def test_the_preload_of_the_next_clip_counts(app):
    """The trial page preloads the next clip; its bytes are that trial's, so its rating needs
    no request of its own."""
    person, position, clip = _ready(app)
    page = person.client.get("/trial").get_data(as_text=True)
    following = page.split('<video class="preload" src="/clips/')[1].split(".mp4")[0]
    person.download(clip)
    person.download(following)  # the preload, while the first clip plays
    assert person.rate(position, clip, 3).status_code == 200
    position, shown = person.trial()
    assert shown == following
    survey_state(app).store.clock.advance(CLIP_S + 0.5)
    assert person.rate(position, shown, 4).status_code == 200


def test_a_whole_clip_costs_no_write_per_request_after_it(app):
    """One write a request until the clip is whole; after it, a range from within writes
    nothing (a download from the first byte is still counted)."""
    person, position, clip = _ready(app)
    writes: list[str] = []
    engine = survey_state(app).store.engine

    def seen(_conn, _cursor, statement, *_args) -> None:
        if statement.lstrip().upper().startswith("UPDATE TRIALS"):
            writes.append(statement)

    sa.event.listen(engine, "before_cursor_execute", seen)
    try:
        person.download(clip, {"Range": "bytes=10-"})
        person.download(clip, {"Range": "bytes=0-99"})
        assert len(writes) == 2
        for start in (5, 50, 500):
            person.download(clip, {"Range": f"bytes={start}-"})
        assert len(writes) == 2
        person.download(clip)  # a restart from the first byte: counted
        assert len(writes) == 3
    finally:
        sa.event.remove(engine, "before_cursor_execute", seen)
    row = _trial(app, position)
    assert row.clip_downloads == 2 and row.clip_served_at is not None


def test_without_the_watch_check_no_download_is_asked_for(tmp_path):
    study = tiny_survey_study(tmp_path, pieces=2, clip_s=CLIP_S)  # the helper's 0.0
    app = create_app(study, f"sqlite:///{tmp_path / 'z.db'}", admin_token="t", announce=False)
    person = Participant(app)
    person.enrol()
    assert len(person.finish()) == 5
    survey_state(app).store.engine.dispose()
