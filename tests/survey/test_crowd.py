"""A crowd of fakes beside honest participants, against the real ``m2p-eval serve`` under the
watch check, with attention checks and the sound check: seven scripted participants (HTTP
clients that pass every check from the study's own files, answer each clip at its length less
0.5 s or right at its end, and all agree on which clip is human) and two honest Chromium
participants who read the pages, play every clip and answer at random (a null study). Every
scripted participant is refused or flagged, no honest one is; /admin, export and analyze name
the same participants; and once the flagged are excluded the null study's conclusion is the
honest participants' own."""

from __future__ import annotations

import html
import random
import re
import threading
import time

import pandas as pd
import pytest
import requests

from m2p_eval.cli import main
from m2p_eval.study import read_manifest
from m2p_eval.study.screening import SCREENING, results_frame, screen
from tests.helpers import tiny_survey_study
from tests.survey.browsers import open_page, require, serve

pytestmark = pytest.mark.slow

CLIP_S = 1.0
TOKEN = "crowd-token"
#: The study's own short consent and instructions texts (38 words together: a reading floor
#: of 3.8 s at 600 words a minute), so that honest participants need not read for long.
TEXTS = """
[survey.text.en]
consent_body = "You will watch short videos of a stick figure playing the piano and rate each. You may stop at any time."
instructions_body = "Press play, watch each video to its end, then choose one of five answers by your impression."
"""
#: Seconds an honest participant spends on each reading page and after a clip's end.
READ_S, THINK_S = 3.0, 1.0
_CSRF = re.compile(r'<meta name="csrf-token" content="([^"]+)"')
_TRIAL = re.compile(r'data-position="(\d+)" data-clip="(\w+)"')
_VIDEO = re.compile(r'<video id="clip" src="([^"]+)"')


class Bot:
    """A scripted participant: ``early_s`` before each clip's end it answers (0: at the end);
    ``fetch``: it downloads each clip whole first (else never: the issue's bot)."""

    def __init__(self, base: str, key: dict, pid: str, early_s: float, fetch: bool = True):
        self.base, self.key, self.pid, self.early_s, self.fetch = base, key, pid, early_s, fetch
        self.http = requests.Session()
        self.refused = ""

    def post(self, path: str, **kwargs) -> requests.Response:
        return self.http.post(self.base + path, timeout=30, **kwargs)

    def run(self) -> None:
        page = self.http.get(f"{self.base}/?PROLIFIC_PID={self.pid}", timeout=30)
        token = html.unescape(_CSRF.search(page.text).group(1))
        self.post("/consent", data={"agree": "yes", "csrf_token": token})
        answers = {"age_group": "30s", "instrument_experience": "none", "piano_experience": "none"}
        self.post("/about", data={"csrf_token": token, **answers})
        page = self.post("/instructions", data={"csrf_token": token})
        if "/sound" in page.url:  # the notes' count, as a bot that decodes the audio knows it
            clip = re.search(r'<audio id="notes" src="/clips/(\w+)\.mp4"', page.text).group(1)
            self.http.get(f"{self.base}/clips/{clip}.mp4", timeout=30)
            page = self.post("/sound", data={"csrf_token": token, "count": self.key[clip][0]})
        while "/trial" in page.url or "/break" in page.url:
            if "/break" in page.url:
                page = self.post("/break", data={"csrf_token": token})
                continue
            shown = time.monotonic()
            position, clip = _TRIAL.search(page.text).groups()
            if self.fetch:  # a plain GET of the whole file, as an HTTP client makes it
                self.http.get(self.base + _VIDEO.search(page.text).group(1), timeout=30)
            time.sleep(max(0.0, shown + CLIP_S - self.early_s - time.monotonic()))
            body = {"position": int(position), "clip": clip, "rating": self.key[clip][1]}
            body |= {"plays": 1, "watched_s": CLIP_S, "response_ms": 900}
            answer = self.post("/rate", json=body, headers={"X-CSRFToken": token})
            if answer.status_code != 200:
                self.refused = answer.json().get("kind", str(answer.status_code))
                return
            page = self.http.get(self.base + answer.json()["next"], timeout=30)


def _key(study) -> dict[str, tuple[str, int, str, str]]:
    """What is known of each clip, by the id its page names: the sound check's count or the
    check's right answer, the bots' answer (a check's right one, 5 for human motion, 1 for
    generated: they agree), its kind and its piece."""
    key = {}
    for row in read_manifest(study.parent / "stimuli" / "manifest.csv"):
        right = int(row.answers.split(",")[0]) if row.answers else 0
        answer = right if row.kind == "check" else 5 if row.condition == "human" else 1
        known = (str(right), min(max(answer, 1), 5), row.kind, row.piece)
        key[row.stimulus_id] = key[row.item or row.stimulus_id] = known
    return key


def _honest(base: str, study, pid: str, seed: int, errors: list) -> None:
    """A person in Chromium who cannot tell human from generated motion (a null study): reads
    each page, passes the checks (reading the banner), plays every clip to its end and a second
    later gives both clips of a piece the piece's answer, drawn at random (another each piece)."""
    try:
        key = _key(study)
        pieces = sorted({known[3] for known in key.values() if known[2] == "stimulus"})
        by_piece = dict(
            zip(pieces, random.Random(seed).sample(range(1, 6), len(pieces)), strict=True)
        )
        where = "start"
        with open_page("chromium", "laptop") as page:
            where = "consent"
            page.goto(f"{base}/?lang=en&PROLIFIC_PID={pid}")
            page.wait_for("#agree")
            time.sleep(READ_S)
            page.click("#agree")
            page.submit("#consent-continue", "/about")
            for index, question in enumerate(("age_group", "instrument_experience")):
                page.select(f"#q-{question}", index + 1)
            page.select("#q-piano_experience", 1)
            where = "about"
            page.submit("#about-continue", "/instructions")
            time.sleep(READ_S)
            page.click("#start")
            where = "instructions"
            page.wait_path("/sound")
            clip = page.js("return document.getElementById('notes').src").rsplit("/", 1)[1]
            count = key[clip.removesuffix(".mp4")][0]
            page.click("#play-notes")
            page.wait(f"return !document.querySelector(\".answer[value='{count}']\").disabled")
            where = "sound"
            page.submit(f".answer[value='{count}']", "/trial")
            while page.js("return location.pathname") == "/trial":
                trial = page.trial()
                where = f"trial {trial['position']}"
                page.wait("return document.getElementById('clip').readyState >= 2")
                page.wait("return !document.getElementById('play').disabled")
                page.click("#play")
                page.wait("return document.getElementById('clip').ended", 20)
                time.sleep(THINK_S)
                right, answer, kind, piece = key[trial["clip"]]
                rating = by_piece[piece] if kind == "stimulus" else answer
                page.click(f".answer[data-rating='{rating}']")
                page.wait_next(trial["position"])
    except Exception as error:  # reported by the test's thread, not lost in it
        errors.append(f"{pid} at {where}: {error!r}")


def _analysis(results, out, *options) -> pd.DataFrame:
    assert main(["analyze", str(results), "-o", str(out), "--format", "md", *options]) == 0
    return pd.read_csv(out / "per_piece.csv", comment="#")


def test_a_crowd_of_bots_is_refused_or_flagged_and_no_honest_participant_is(tmp_path, capsys):
    require("chromium")
    study = tiny_survey_study(
        tmp_path,
        pieces=2,
        clip_s=CLIP_S,
        practices=1,
        checks=1,
        sounds=2,
        # every participant here shares the loopback address; the crowd simulated comes from
        # many (one address alone is stopped after 5 enrolments a minute)
        survey='min_watch_fraction = 1.0\nsound_check = true\nscreened_code = "SC-CROWD"\n'
        "enrolments_per_minute = 0",
    )
    study.write_text(study.read_text() + TEXTS)
    key = _key(study)
    started = time.monotonic()
    with serve(study, TOKEN) as base:
        bots = [Bot(base, key, f"bot-{k}", early_s=0.5 if k % 2 else 0.0) for k in range(6)]
        bots.append(Bot(base, key, "bot-6", early_s=0.5, fetch=False))  # the issue's: no clip
        errors: list[str] = []
        people = [
            threading.Thread(target=_honest, args=(base, study, f"honest-{k}", k, errors))
            for k in range(2)
        ]
        people += [threading.Thread(target=bot.run) for bot in bots]
        for thread in people:
            thread.start()
        for thread in people:
            thread.join(180)
        assert not errors, errors
        view = requests.get(
            f"{base}/admin/progress.json", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30
        ).json()
    print(f"crowd and honest participants took {time.monotonic() - started:.1f} s")
    results = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(results)]) == 0
    frame = results_frame(results.read_text(encoding="utf-8"))
    who = dict(zip(frame["prolific_pid"], frame["participant_id"], strict=False))
    flagged = screen(frame)
    honest = {who[f"honest-{k}"] for k in range(2)}
    assert honest.isdisjoint(flagged), {p: flagged[p] for p in honest & set(flagged)}
    assert bots[-1].refused == "clip_not_served" and "bot-6" not in who  # refused: no rating
    rows = frame.drop_duplicates("participant_id").set_index("participant_id")
    for bot in bots[:-1]:
        assert not bot.refused, (bot.pid, bot.refused)
        keys = {flag.key for flag in flagged[who[bot.pid]]}
        # the new rules alone see every bot, whatever the pace rules say
        assert {"reading", "download"} <= keys, (bot.pid, keys)
        # "short" by its own definition, from the export: a bot finishes within 0.4 s a clip of
        # the clips' length on a quiet machine, but a loaded one can slow it past that floor
        row = rows.loc[who[bot.pid]]
        floor = float(row.clips_answered_s) + SCREENING.fast_answer_s * float(row.clips_answered)
        short = float(row.completion_s) < round(floor, 3)
        assert ("short" in keys) == short, (bot.pid, keys, row.completion_s, floor)
    # /admin, export and analyze name the same participants
    admin = {p["participant_id"] for p in view["people"] if p["flags"]}
    assert admin == set(flagged) == {who[bot.pid] for bot in bots[:-1]}
    assert view["counts"]["flagged"] == len(flagged)
    capsys.readouterr()
    every = _analysis(results, tmp_path / "all")
    printed = capsys.readouterr().out
    kept = _analysis(results, tmp_path / "kept", "--exclude-failed-checks")
    alone = tmp_path / "honest.csv"
    frame[frame["participant_id"].isin(honest)].to_csv(alone, index=False)
    honest_only = _analysis(alone, tmp_path / "honest")
    flags = pd.read_csv(tmp_path / "all" / "flags.csv", comment="#")
    assert set(flags["participant_id"]) == set(flagged)
    # the bots made the null study significant; without them it is the honest participants'
    assert every["significant"].sum() > 0
    cols = ["piece", "n_pairs", "statistic", "p_value", "significant"]
    pd.testing.assert_frame_equal(kept[cols], honest_only[cols])
    assert kept["significant"].sum() == honest_only["significant"].sum() == 0
    sentence = (
        f"{len(flagged)} participant(s) flagged; with them excluded the conclusion is 0 of 2 "
        f"pieces significant; with them, {every['significant'].sum()} of 2 pieces significant"
    )
    assert sentence in printed
    assert sentence in (tmp_path / "all" / "report.md").read_text(encoding="utf-8")
