"""Simulated participants: programs that take the survey over its real HTTP interface.

Used by the load test, the survey benchmark and the demo. A simulated participant goes through
every page as a browser would (cookies, CSRF tokens, the trial page's data attributes) and, for
each clip, asks a ``rater`` for its answer. It retries a request that failed in transit (a
server worker killed mid-run), which the survey answers idempotently. Nothing here is a
participant: every rating it makes comes from its rater and is labelled as simulated by whoever
uses it.
"""

from __future__ import annotations

import html
import random
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import requests

Rater = Callable[[str, bytes | None], int]
_CSRF = re.compile(r'<meta name="csrf-token" content="([^"]+)"')
#: Refusal kinds after which a participant goes on (answered in another tab, or already on).
MOVED_ON = ("already_rated", "out_of_order")
_TRIAL = re.compile(r'<section id="trial"[^>]*? data-position="(\d+)" data-clip="(\w+)"')


@dataclass
class SimulatedParticipant:
    """One simulated participant; ``run()`` takes the whole survey and returns what it did."""

    base_url: str
    rater: Rater
    prolific_pid: str = ""
    resubmit: float = 0.0  # chance of posting an answer twice (a double tap, a retried request)
    reload: float = 0.0  # chance of reloading the trial page before answering
    fetch_clips: bool = False  # download each clip (for a rater that looks at it)
    seed: int = 0
    timeout_s: float = 30.0
    retries: int = 20
    answers: dict[str, int] = field(default_factory=dict)
    rating_latencies_s: list[float] = field(default_factory=list)
    failures: int = 0
    failure_reasons: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.session = requests.Session()
        self.random = random.Random(self.seed)

    def _request(self, method: str, path: str, **kwargs) -> requests.Response:
        for attempt in range(self.retries):
            try:
                response = self.session.request(
                    method, self.base_url + path, timeout=self.timeout_s, **kwargs
                )
                if response.status_code < 500:
                    return response
                reason = f"{method} {path}: HTTP {response.status_code}"
            except requests.RequestException as error:  # refused, reset, cut short, timed out
                reason = f"{method} {path}: {type(error).__name__}"
            self.failures += 1
            self.failure_reasons.append(reason)
            time.sleep(min(0.05 * 2**attempt, 2.0))
        raise RuntimeError(
            f"{method} {path} failed {self.retries} times; last: {self.failure_reasons[-1]}"
        )

    def _token(self, page: str) -> str:
        match = _CSRF.search(page)
        if not match:
            raise RuntimeError("no CSRF token on the page")
        return html.unescape(match.group(1))

    def run(self) -> dict[str, int]:
        """Consent, questions, instructions, every trial (and pause); returns {clip id: rating}."""
        query = ""
        if self.prolific_pid:
            query = f"?PROLIFIC_PID={self.prolific_pid}&STUDY_ID=sim&SESSION_ID={self.seed}"
        page = self._request("GET", "/" + query)
        token = self._token(page.text)
        page = self._request("POST", "/consent", data={"agree": "yes", "csrf_token": token})
        if "/about" in page.url:
            answers = {"csrf_token": token}
            for name, values in re.findall(
                r'<select name="(\w+)"[^>]*>(.*?)</select>', page.text, re.S
            ):
                options = [v for v in re.findall(r'<option value="([^"]+)"', values)]
                answers[name] = self.random.choice(options)
            page = self._request("POST", "/about", data=answers)
        if "/instructions" in page.url:
            page = self._request("POST", "/instructions", data={"csrf_token": token})
        while "/trial" in page.url or "/break" in page.url:
            if "/break" in page.url:  # a pause screen: ended at once
                page = self._request("POST", "/break", data={"csrf_token": token})
                continue
            if self.random.random() < self.reload:
                page = self._request("GET", "/trial")
            match = _TRIAL.search(page.text)
            if not match:
                raise RuntimeError(f"unexpected trial page at {page.url}")
            position, clip = int(match.group(1)), match.group(2)
            video = self._request("GET", f"/clips/{clip}.mp4").content if self.fetch_clips else None
            rating = self.rater(clip, video)
            body = {
                "position": position,
                "clip": clip,
                "rating": rating,
                "plays": 1,
                "watched_s": 15.0,
                "response_ms": self.random.randint(400, 3000),
            }
            headers = {"X-CSRFToken": token}
            for _ in range(2 if self.random.random() < self.resubmit else 1):
                started = time.perf_counter()
                answer = self._request("POST", "/rate", json=body, headers=headers)
                self.rating_latencies_s.append(time.perf_counter() - started)
                if answer.status_code != 200 and _kind(answer) not in MOVED_ON:
                    raise RuntimeError(f"rating refused: {answer.status_code} {answer.text[:200]}")
            self.answers[clip] = rating
            page = self._request("GET", answer.json()["next"])
        if "/done" not in page.url:
            raise RuntimeError(f"ended at {page.url}, not the thank-you page")
        return self.answers


def _kind(response) -> str:
    """The error kind of a refused request (``survey.web``), or "" for an answer without one."""
    try:
        return str(response.json().get("kind", ""))
    except ValueError:
        return ""
