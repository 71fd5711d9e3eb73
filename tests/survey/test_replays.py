"""The clip served and the player's record, in the three engines (Chromium, Firefox ESR,
WebKitGTK) against the real ``m2p-eval serve`` under the watch check: a clip played and
replayed (the player's own seek to the start) records no stall; a clip played, the page
reloaded and the clip played again (from the browser's cache where it keeps one) is accepted;
"The video does not play" is gone from view, focus and the accessibility tree once the clip
has played; and an answer for a clip the server never sent gets the page's please-watch path."""

from __future__ import annotations

import pandas as pd
import pytest
import sqlalchemy as sa

from m2p_eval.cli import main
from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.storage import participants, trials
from tests.helpers import tiny_survey_study
from tests.survey.browsers import ENGINES, open_page, serve

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings("ignore:setting remote_server_addr:DeprecationWarning"),
]

CLIP_S = 1.5
REPORT = "The video does not play"


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    root = tmp_path_factory.mktemp("replays")
    study = tiny_survey_study(
        root, pieces=2, clip_s=CLIP_S, practices=0, survey="min_watch_fraction = 1.0\nreplays = 1"
    )
    with serve(study) as base:
        yield study, base


def _begin(page, base: str, pid: str) -> None:
    page.goto(f"{base}/?lang=en&PROLIFIC_PID={pid}")
    page.wait_for("#agree")
    page.click("#agree")
    page.submit("#consent-continue", "/about")
    for index, question in enumerate(("age_group", "instrument_experience", "piano_experience")):
        page.select(f"#q-{question}", index + 1)
    page.submit("#about-continue", "/instructions")
    page.submit("#start", "/trial")


def _play(page, times: int = 1) -> None:
    """Press play ``times`` times, each after the clip's end (a replay seeks to the start)."""
    page.wait("return document.getElementById('clip').readyState >= 2")
    page.js(
        "window.ends = 0;"
        "document.getElementById('clip').addEventListener('ended', () => window.ends++)"
    )
    for played in range(1, times + 1):
        page.wait(
            "return !document.getElementById('play').disabled && "
            "!document.getElementById('play').hidden"
        )
        page.click("#play")
        page.wait("return window.ends === arguments[0]", 20, played)


def _report_gone(page) -> None:
    """The report button: not shown (its place kept, so that nothing moves), not focusable, not
    in the accessibility tree."""
    assert page.js("return getComputedStyle(document.getElementById('report')).visibility") == (
        "hidden"
    )
    assert not page.visible("#report")
    assert not page.js(
        "const r = document.getElementById('report'); r.focus();return document.activeElement === r"
    )
    if page.engine == "chromium":  # Playwright reads roles from the accessibility tree
        assert page.page.get_by_role("button", name=REPORT).count() == 0


def _served(study, pid: str) -> dict[int, tuple]:
    """Each trial's (downloads from the first byte, bytes served, whole at) for ``pid``."""
    engine = sa.create_engine(f"sqlite:///{study.parent / 'survey' / 'survey.sqlite'}")
    try:
        with engine.connect() as conn:
            rows = conn.execute(
                sa.select(
                    trials.c.position,
                    trials.c.clip_downloads,
                    trials.c.clip_bytes_served,
                    trials.c.clip_served_at,
                )
                .join(participants, participants.c.participant_id == trials.c.participant_id)
                .where(participants.c.prolific_pid == pid)
            ).all()
    finally:
        engine.dispose()
    return {row.position: tuple(row)[1:] for row in rows}


@pytest.mark.parametrize("engine", ENGINES)
def test_replay_and_reload_are_recorded_as_what_happened(served, engine, tmp_path):
    study, base = served
    pid = f"replay-{engine}"
    with open_page(engine, "laptop") as page:
        _begin(page, base, pid)
        assert page.visible("#report")  # before the clip has played
        first = page.trial()
        _play(page, 2)  # played, then replayed from the start
        _report_gone(page)
        page.click(".answer[data-rating='2']")
        page.wait_next(first["position"])
        second = page.trial()
        _play(page)
        before = _served(study, pid)[int(second["position"])]
        page.reload()  # the same trial again: the clip from the browser's cache, if it kept it
        page.wait_path("/trial")
        assert page.trial()["position"] == second["position"]
        _play(page)
        _report_gone(page)
        page.click(".answer[data-rating='5']")
        page.wait_next(second["position"])
        after = _served(study, pid)[int(second["position"])]
    print(f"{engine}: before the reload {before}, after {after}")
    assert before[2] is not None  # served whole on the first play
    out = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(out)]) == 0
    frame = pd.read_csv(out, comment="#")
    rows = frame[frame.prolific_pid == pid].set_index("stimulus_id")
    assert rows.loc[first["clip"], "rating"] == 2 and rows.loc[first["clip"], "plays"] == 2
    assert rows.loc[second["clip"], "rating"] == 5  # accepted after the reload
    # the server served it twice, and the browser said the second was a reload
    assert rows.loc[second["clip"], ["page_loads", "reloads"]].tolist() == [2, 1], engine
    assert rows.loc[first["clip"], ["page_loads", "reloads"]].tolist() == [1, 0], engine
    assert (rows.stalls == 0).all(), rows.stalls.tolist()  # the player's seek is no stall
    assert (rows.early_ratings == 0).all()


def test_an_answer_for_a_clip_the_server_never_sent_gets_the_please_watch_path(served):
    """Chromium plays the clip from a copy the test hands it (the server sees no request for
    it): the answer is refused, the page says to watch the clip, the answers come back."""
    study, base = served
    config = read_survey_config(study)
    with open_page("chromium", "laptop") as page:

        def from_the_test(route) -> None:  # every clip, from the file, never from the server
            clip = route.request.url.rsplit("/", 1)[1].removesuffix(".mp4")
            body = config.media(clip).path.read_bytes()
            route.fulfill(status=200, body=body, headers={"Content-Type": "video/mp4"})

        page.page.route("**/clips/*.mp4", from_the_test)
        _begin(page, base, "replay-unsent")
        _play(page)
        page.click(".answer[data-rating='3']")
        page.wait("return !document.getElementById('problem').hidden")
        assert "watch the whole clip" in page.text("#problem-text").lower()
        assert page.js("return location.pathname") == "/trial"
        page.wait("return !document.querySelector(\".answer[data-rating='3']\").disabled", 5)
        position = int(page.trial()["position"])
    downloads, served_bytes, whole_at = _served(study, "replay-unsent")[position]
    assert (downloads, served_bytes, whole_at) == (0, "", None)
