"""A participant driven through Flask's test client, for the survey's view tests."""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import sqlalchemy as sa

from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import participants, ratings

_addresses = itertools.count(1)
#: Seconds a test participant given the clock spends on each reading page (the consent, the
#: instructions): together over the screening's reading floor of the default texts.
READ_S = 12.0


@contextmanager
def watch_check_app(root: Path, clip_s: float) -> Iterator:
    """A survey app over a tiny two-piece study of ``clip_s``-second clips with the watch
    check on (``min_watch_fraction = 1.0``), its store on a ManualClock, in ``root``."""
    from m2p_eval.survey.app import create_app
    from m2p_eval.survey.storage import ManualClock
    from tests.helpers import tiny_survey_study

    study = tiny_survey_study(root, pieces=2, clip_s=clip_s, survey="min_watch_fraction = 1.0")
    url = f"sqlite:///{root / 'survey.db'}"
    app = create_app(study, url, admin_token="t", announce=False, clock=ManualClock())
    try:
        yield app
    finally:
        survey_state(app).store.engine.dispose()


def own_address(client) -> str:
    """Give a test client a network address of its own, as each participant's browser has
    (``enrolments_per_minute`` counts per address); returns it."""
    n = next(_addresses)
    address = f"10.{n >> 16 & 255}.{n >> 8 & 255}.{n & 255}"
    client.environ_base["REMOTE_ADDR"] = address
    return address


class Participant:
    def __init__(
        self, app, query: str = "", headers: dict | None = None, address: str = ""
    ) -> None:
        self.app = app
        self.client = app.test_client()
        if address:
            self.client.environ_base["REMOTE_ADDR"] = address
        else:
            own_address(self.client)
        self.headers = headers or {}
        self.first = self.client.get("/" + query, headers=self.headers)
        page = self.first.get_data(as_text=True)
        self.token = self.csrf(page) if self.first.status_code == 200 else ""
        self.clip_src = ""  # the current trial page's clip

    @staticmethod
    def csrf(page: str) -> str:
        return re.search(r'name="csrf-token" content="([^"]+)"', page).group(1)

    def enrol(self, answers: dict | None = None, clock=None) -> None:
        """Consent, questions, instructions; with the server's ``clock`` (a ManualClock), each
        reading page is given :data:`READ_S`, as a reader takes (else they took no time)."""
        if clock is not None:
            clock.advance(READ_S)
        response = self.client.post("/consent", data={"agree": "yes", "csrf_token": self.token})
        assert response.status_code == 302 and response.headers["Location"] == "/about"
        fields = answers or {
            "age_group": "30s",
            "instrument_experience": "over_10y",
            "piano_experience": "1_5y",
        }
        response = self.client.post("/about", data={"csrf_token": self.token, **fields})
        assert response.status_code == 302, response.get_data(as_text=True)
        if clock is not None:
            self.client.get("/instructions")
            clock.advance(READ_S)
        response = self.client.post("/instructions", data={"csrf_token": self.token})
        assert response.headers["Location"] == "/trial"

    def trial(self) -> tuple[int, str] | None:
        """The current trial (position, clip id); a pause screen is ended on the way; None when
        the page sends the participant elsewhere."""
        response = self.client.get("/trial")
        if response.status_code == 302 and response.headers["Location"] == "/break":
            ended = self.client.post("/break", data={"csrf_token": self.token})
            assert ended.status_code == 302 and ended.headers["Location"] == "/trial"
            response = self.client.get("/trial")
        if response.status_code == 302:
            return None
        page = response.get_data(as_text=True)
        self.clip_src = re.search(r'<video id="clip" src="([^"]+)"', page).group(1)
        match = re.search(r'data-position="(\d+)" data-clip="(\w+)"', page)
        return int(match.group(1)), match.group(2)

    def download(self, clip: str | None = None, headers: dict | None = None):
        """Fetch the clip (the current trial page's when None) as a browser's player does, from
        ``Range: bytes=0-`` unless ``headers`` say otherwise (``{}``: a plain GET), its whole
        body read; returns the response."""
        url = self.clip_src if clip is None else f"/clips/{clip}.mp4"
        asked = {"Range": "bytes=0-"} if headers is None else headers
        with self.client.get(url, headers=asked) as response:
            response.get_data()
            return response

    def rate(self, position: int, clip: str, rating, token: str | None = None, **extra):
        headers = {"X-CSRFToken": self.token if token is None else token}
        body = {"position": position, "clip": clip, "rating": rating, "plays": 1, **extra}
        return self.client.post("/rate", json=body, headers=headers)

    def finish(self, rating_of=lambda clip: 3) -> list[tuple[int, str]]:
        seen = []
        while (current := self.trial()) is not None:
            position, clip = current
            assert self.rate(position, clip, rating_of(clip)).status_code == 200
            seen.append(current)
        return seen


def snapshot(app) -> tuple[list, list]:
    """Every rating and every participant's place: what a refused request must not change."""
    engine = survey_state(app).store.engine
    with engine.connect() as conn:
        stored = conn.execute(
            sa.select(ratings).order_by(ratings.c.participant_id, ratings.c.position)
        ).all()
        places = conn.execute(
            sa.select(
                participants.c.participant_id, participants.c.position, participants.c.step
            ).order_by(participants.c.participant_id)
        ).all()
    return [tuple(r) for r in stored], [tuple(p) for p in places]
