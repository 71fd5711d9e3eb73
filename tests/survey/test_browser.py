"""A participant takes the survey in a real browser (Debian's Chromium, driven by Playwright),
on a laptop-sized and a phone-sized window, in English and in Japanese: consent, questions, the
sound check, clips played to their end, the unlock said aloud and focused, a pause, a failed
save retried, a video reported as not playing, a reload and a closed tab in mid-study, the code
copied; then the export holds exactly those rows. The experimenter's page at both sizes too.

The clips are a real rendered study (``m2p-eval study init`` + ``m2p-eval render``) served by the
real ``m2p-eval serve`` command. Screenshots of every page go to the test's folder, and to
``docs/screenshots/`` when ``M2P_UPDATE_SCREENSHOTS=1`` (``make screenshots``). The same flow in
Firefox and WebKit, at five window sizes, is ``test_engines.py``.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study.manifest import read_manifest
from tests.conftest import small_study_copy
from tests.survey.browsers import SIZES, PlaywrightPage, check_fits, open_page, serve, update_docs

pytestmark = pytest.mark.slow  # the whole module: make test-quick leaves it out

TEXTS = {
    "en": {
        "choose": "Now choose an answer.",
        "blocked": "Your browser did not start the video. Please press Play again.",
        "failed": "Your answer could not be saved. Check your connection and try again.",
        "reported": "Thank you for telling us. This video is skipped.",
        "copied": "Copied",
        "watch_whole": "Please watch the whole clip before you answer.",
    },
    "ja": {
        "choose": "回答を選んでください。",
        "blocked": "ブラウザが動画を再生しませんでした。もう一度「再生」を押してください。",
        "failed": "回答を保存できませんでした。接続を確認してもう一度お試しください。",
        "reported": "ご報告ありがとうございます。この動画はとばします。",
        "copied": "コピーしました",
        "watch_whole": "動画を最後までご覧になってからお答えください（まだ終わっていません）。",
    },
}
#: The sound check after a wrong count, and before the notes have played.
WRONG = {
    "en": "That was not right. Please check your sound and listen to these notes. If this "
    "answer is wrong too, the study ends here, and you are given a code to return to the "
    "recruiting site.",
    "ja": "正しくありませんでした。音量を確認して、こちらの音を聞いてください。"
    "この回答も違っていた場合、調査はここで終わります。募集サイトに戻るためのコードが表示されます。",
}
SOUND_LOCKED = {
    "en": "The answers open when the notes have played.",
    "ja": "音が鳴り終わると回答を選べるようになります。",
}
#: The background of a locked answer (survey.css's --locked).
LOCKED_GREY = "rgb(236, 238, 242)"
#: Each run shoots every page in its language, and again in the other (the page's own switch).
RUNS = [("laptop", "en"), ("phone", "ja")]
#: The clips' length (seconds): every clip is played to its end in real time.
CLIP_S = 1.5


@pytest.fixture(scope="module")
def served_study(tmp_path_factory, small_study_template):
    from tests.survey.browsers import require

    require("chromium")
    study = small_study_copy(small_study_template, tmp_path_factory.mktemp("browser"))
    text = re.sub(
        r'screened_code = "SCREENED-[0-9A-F]{8}"',
        'screened_code = "SCREENED-TEST"',
        study.read_text(),
    )
    text = text.replace("clip_s = 3.0 ", f"clip_s = {CLIP_S} ")  # played at 1x: short clips
    text = text.replace("# break_every = 14 ", "break_every = 4   ")
    text = text.replace("target_participants = 0 ", "target_participants = 6 ")
    text = text.replace("generated_checks = 2 ", "generated_checks = 1 ")  # one is enough here
    study.write_text(text)
    assert "break_every = 4" in study.read_text() and f"clip_s = {CLIP_S} " in study.read_text()
    assert main(["render", str(study)]) == 0
    with serve(study) as base:
        yield study, base


class Shots:
    """Screenshots named ``<size>-<language>-<n>-<page>.png``, numbered in the order taken;
    ``both``: the page again in the other language, through its language switch, then back."""

    def __init__(self, page: PlaywrightPage, folder: Path, size: str, language: str) -> None:
        self.page, self.folder, self.size, self.language = page, folder, size, language
        self.names: list[str] = []
        self.count = 0
        # the switch is tried in the first run; for docs/screenshots/ every run shoots both
        self.switch = language == RUNS[0][1] or os.environ.get("M2P_UPDATE_SCREENSHOTS") == "1"

    def __call__(self, name: str, both: bool = False) -> None:
        self.count += 1
        self._shoot(self.language, name)
        if both and self.switch:
            other = "ja" if self.language == "en" else "en"
            path = self.page.js("return location.pathname")
            for language in (other, self.language):
                self.page.goto(f"{self.page.js('return location.origin')}{path}?lang={language}")
                assert self.page.js("return document.documentElement.lang") == language
                self.page.wait(
                    "const v = document.getElementById('clip'); return !v || v.readyState >= 2"
                )
                if language == other:
                    self._shoot(other, name)

    def _shoot(self, language: str, name: str) -> None:
        file = f"{self.size}-{language}-{self.count:02d}-{name}.png"
        self.page.screenshot(self.folder / file)
        self.names.append(file)


def _sound_check(page, study: Path, wrong: bool = False) -> None:
    """Listen to the notes and count them as a person would (the answer from the manifest, the
    experimenter's key); ``wrong``: count wrong."""
    assert page.js("return location.pathname") == "/sound"
    source = page.js("return document.getElementById('notes').src")
    clip = source.rsplit("/", 1)[1].removesuffix(".mp4")
    answers = {
        r.stimulus_id: r.answers for r in read_manifest(study.parent / "stimuli/manifest.csv")
    }
    count = int(answers[clip]) + (1 if wrong else 0)
    assert page.disabled(f".answer[value='{count}']")  # locked until the notes have played
    look = "return getComputedStyle(document.querySelector('#sound .answer')).backgroundColor"
    assert page.js(look) == LOCKED_GREY  # and looks it, as on the trial page
    page.click("#play-notes")
    assert page.js("return document.getElementById('sound').classList.contains('playing')")
    page.wait(f"return !document.querySelector(\".answer[value='{count}']\").disabled")
    assert page.js(look) != LOCKED_GREY
    assert page.js("return document.activeElement.id") == "sound-answers"  # focus: the answers
    with page.page.expect_navigation():
        page.click(f".answer[value='{count}']")


def _enter(
    page,
    study: Path,
    pid: str,
    language: str,
    base: str,
    shots: Shots | None = None,
    loaded: bool = True,
):
    """Consent, questions, instructions and the sound check (with ``shots``, counted wrong
    first): to the first trial, its clip loaded (unless not ``loaded``)."""
    page.goto(f"{base}/?lang={language}&PROLIFIC_PID={pid}&STUDY_ID=browser&SESSION_ID=s1")
    assert page.js("return document.documentElement.lang") == language
    if shots:
        shots("consent", both=True)
    page.click("#consent-continue")
    page.wait_for(".error")  # must agree
    page.click("#agree")
    page.click("#consent-continue")
    page.wait_path("/about")
    if shots:
        shots("about", both=True)
    page.click("#about-continue")  # unanswered: each question says so, until it is answered
    page.wait_for(".question.invalid .error")
    page.page.select_option("#q-age_group", "30s")
    assert not page.visible("#q-age_group ~ .error")
    assert page.visible("#q-piano_experience ~ .error")
    page.page.select_option("#q-instrument_experience", "over_10y")
    page.page.select_option("#q-piano_experience", "5_10y")
    page.click("#about-continue")
    page.wait_path("/instructions")
    if shots:
        shots("instructions", both=True)
    page.click("#start")
    page.wait_path("/sound")
    if shots:
        _sound_check(page, study, wrong=True)  # a wrong count first: another version, said so
        page.wait_path("/sound")
        # said, with what one more wrong answer does; the answers locked again, said so
        assert page.visible("#sound-wrong") and page.text("#sound-wrong") == WRONG[language]
        assert page.text("#sound-status") == SOUND_LOCKED[language]
        shots("sound-check", both=True)
    _sound_check(page, study)
    page.wait_path("/trial")
    if loaded:
        page.wait("return document.getElementById('clip').readyState >= 2")


def _play_and_answer(page, rating: int, key: bool = False) -> dict:
    trial = page.trial()
    assert page.disabled(".answer[data-rating='3']")  # locked before the clip has played
    page.click("#play")  # at 1x: the server refuses an answer sooner than the clip
    page.wait("return !document.querySelector(\".answer[data-rating='1']\").disabled")
    if key:
        page.press(str(rating))
    else:
        page.click(f".answer[data-rating='{rating}']")
    page.wait_next(trial["position"])
    return trial


def _end_pause(page, shots: Shots | None = None, seen: list | None = None) -> None:
    if page.js("return location.pathname") == "/break":
        if shots and not any("pause" in n for n in shots.names):
            shots("pause", both=True)
        if seen is not None:
            seen.append(page.text("#break-body"))
        page.click("#end-break")
        page.wait_path("/trial")


@pytest.mark.parametrize(("size", "language"), RUNS)
def test_a_participant_takes_the_whole_survey(served_study, size, language, tmp_path):
    study, base = served_study
    words = TEXTS[language]
    pid = f"browser-{size}-{language}"
    answers, pauses = {}, []
    with open_page("chromium", size, language) as page:
        page.page.context.grant_permissions(["clipboard-read", "clipboard-write"], origin=base)
        shots = Shots(page, tmp_path, size, language)
        _enter(page, study, pid, language, base, shots)
        check_fits(page, size)
        shots("trial", both=True)  # the clip's first frame is shown
        assert page.trial()["replays"] == "0"
        assert (
            page.visible("#progress")
            and page.js("return document.getElementById('progress').getAttribute('aria-hidden')")
            is None
        )
        assert (
            page.js("return document.getElementById('progress').getBoundingClientRect().height")
            >= 6
        )
        # the answer's moment: a message, a clear change, focus on the answers, a live region
        page.click("#play")
        page.wait("return !document.querySelector(\".answer[data-rating='1']\").disabled")
        assert page.text("#status") == words["choose"]
        assert page.js("return document.activeElement.id") == "rating"
        assert page.js("return document.getElementById('status').getAttribute('role')") == "status"
        colours = page.js(
            "const a = document.querySelector('.answer'); const s = getComputedStyle(a);"
            "return [s.borderTopColor, s.backgroundColor]"
        )
        assert colours[0] == "rgb(31, 95, 191)"  # the accent, where the locked ones are grey
        assert not page.visible("#play")  # no replay by default
        check_fits(page, size)
        shots("trial-answer")
        page.press("2")  # the practice, answered with a key
        page.wait_next("0")
        label = page.text("#label")
        assert re.fullmatch(r"(Video|動画) 1 (of|/) \d+", label)
        # a browser that refuses to play (as Safari may): said in the alert box, recorded
        page.js(
            "const play = HTMLMediaElement.prototype.play; let once = true;"
            "HTMLMediaElement.prototype.play = function () {"
            "  if (once) { once = false; return Promise.reject(new DOMException('no', 'NotAllowedError')); }"
            "  return play.call(this); };"
        )
        page.click("#play")
        page.wait("return !document.getElementById('play').disabled")
        assert page.visible("#problem") and page.text("#problem-text") == words["blocked"]
        # a save that fails (the network drops the answer): an alert with a retry that works
        page.page.route("**/rate", lambda route: route.abort())
        page.click("#play")
        page.wait("return !document.querySelector(\".answer[data-rating='1']\").disabled")
        blocked = page.trial()
        page.click(".answer[data-rating='5']")
        page.wait(
            "return !document.getElementById('problem').hidden && !document.getElementById('retry').hidden"
        )
        assert page.text("#problem-text") == words["failed"]
        assert page.js("return document.getElementById('problem').getAttribute('role')") == "alert"
        assert (
            page.js("return getComputedStyle(document.getElementById('problem')).color")
            == "rgb(164, 32, 26)"
        )
        shots("save-failed")
        page.page.unroute("**/rate")
        page.click("#retry")
        page.wait_next(blocked["position"])
        answers[blocked["clip"]] = 5
        _end_pause(page, shots, pauses)
        # "the video does not play": recorded, said, skipped
        reported = page.trial()
        page.click("#report")  # asked first: it skips the clip
        assert (
            page.visible("#report-ask")
            and page.js("return document.activeElement.id") == "report-yes"
        )
        shots("report-ask")
        page.click("#report-no")
        assert not page.visible("#report-ask") and page.trial() == reported
        page.click("#report")
        page.click("#report-yes")
        page.wait(f"return document.getElementById('status').textContent === {words['reported']!r}")
        shots("video-reported")
        page.wait_next(reported["position"])
        _end_pause(page, shots, pauses)
        before = page.trial()["position"]
        page.reload()  # in mid-study: the same trial again, locked again
        page.wait_path("/trial")
        assert page.trial()["position"] == before
        assert page.disabled(".answer[data-rating='1']")
        page.page.close()  # a closed tab: the study's address leads back to the same trial
        page = PlaywrightPage(page.page.context.new_page())
        shots.page = page
        page.goto(base + "/")
        page.wait_path("/trial")
        assert page.trial()["position"] == before
        while page.js("return location.pathname") in ("/trial", "/break"):
            _end_pause(page, shots, pauses)
            if page.js("return location.pathname") != "/trial":
                break
            trial = _play_and_answer(page, 4)
            answers[trial["clip"]] = 4
        assert page.js("return location.pathname") == "/done"
        code = page.text("#completion-code")
        assert code.startswith("M2P-")
        page.click("#copy-code")
        page.wait(
            f"return document.getElementById('copy-status').textContent === {words['copied']!r}"
        )
        assert page.page.evaluate("navigator.clipboard.readText()") == code
        assert (
            page.js("return document.getElementById('completion-code').getClientRects().length")
            == 1
        )
        shots("done", both=True)
        page.goto(f"{base}/no-such-page")
        shots("not-found", both=True)
        assert page.text("#error-message") in (
            "This page does not exist.",
            "このページは存在しません。",
        )
        update_docs(tmp_path, shots.names)
    assert pauses  # a pause every 4 clips
    out = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(out)]) == 0
    frame = pd.read_csv(out, comment="#")
    rows = frame[frame.prolific_pid == pid]
    manifest = {
        row.stimulus_id: row
        for row in read_manifest(study.parent / "stimuli" / "manifest.csv")
        if row.kind == "stimulus"
    }
    skipped = reported["clip"]
    assert sorted(rows.stimulus_id) == sorted(set(manifest) - {skipped})  # one row a stimulus
    shown = {clip: rating for clip, rating in answers.items() if clip in manifest}
    assert dict(zip(rows.stimulus_id, rows.rating, strict=True)) == shown
    assert set(rows.language) == {language} and set(rows.clips_reported) == {1}
    for row in rows.itertuples():
        assert (row.piece, row.condition) == (
            manifest[row.stimulus_id].piece,
            manifest[row.stimulus_id].condition,
        )
        assert row.plays == 1 and CLIP_S - 0.5 <= row.watched_s <= CLIP_S + 0.2
        assert row.response_ms >= 0
        assert row.server_watch_s >= row.clip_s - 0.5 and row.early_ratings == 0
        assert row.clip_downloads >= 1 and row.page_loads >= 1
        assert row.completed == "yes" and row.age_group == "30s"
    played = rows.set_index("stimulus_id")
    # the trial reloaded, then its tab closed and the study opened again in a new one: served
    # three times, one of them a reload (a new tab is none); no other page was reloaded
    counts = _served_and_reloaded(study, pid)
    assert counts[int(before)] == (3, 1), counts
    assert all(reloads == 0 for at, (_, reloads) in counts.items() if at != int(before)), counts
    if blocked["clip"] in played.index:
        assert played.loc[blocked["clip"], "play_error"] == "NotAllowedError"


def _served_and_reloaded(study: Path, pid: str) -> dict[int, tuple[int, int]]:
    """Each answered trial's (pages served, reloads the page said) for ``pid``, from the
    survey's database (practice and checks too, which results.csv leaves out)."""
    import sqlalchemy as sa

    from m2p_eval.survey.storage import participants, ratings, trials

    engine = sa.create_engine(f"sqlite:///{study.parent / 'survey' / 'survey.sqlite'}")
    try:
        with engine.connect() as conn:
            rows = conn.execute(
                sa.select(trials.c.position, trials.c.page_loads, ratings.c.reloads)
                .join(participants, participants.c.participant_id == trials.c.participant_id)
                .join(
                    ratings,
                    sa.and_(
                        ratings.c.participant_id == trials.c.participant_id,
                        ratings.c.position == trials.c.position,
                    ),
                )
                .where(participants.c.prolific_pid == pid)
            ).all()
    finally:
        engine.dispose()
    return {row.position: (row.page_loads, row.reloads) for row in rows}


def test_a_faked_player_is_refused_by_the_server(served_study, tmp_path):
    """A participant who fires the video's ``ended`` at once and claims the whole clip was played
    is refused: the page says to watch the whole clip and stays; nothing is stored. The trial
    page's clips are held unsent (as a script that never fetches them would leave them), so the
    server refuses however slowly the machine gets the answer to it: too early, or not all of
    the clip sent."""
    study, base = served_study
    pid = "browser-cheat"
    names = []
    held = []

    def hold_trial_clips(route):
        if "/trial" in route.request.frame.url:
            held.append(route)  # neither sent nor refused: the clip stays loading
        else:
            route.continue_()  # the sound check's notes

    for language in ("en",):
        with open_page("chromium", "laptop", language) as page:
            page.page.route("**/clips/*.mp4", hold_trial_clips)
            _enter(page, study, f"{pid}-{language}", language, base, loaded=False)
            position = page.trial()["position"]
            # forge what the page measures, then pretend the clip has ended
            page.js(
                "const real = window.fetch;"
                "window.fetch = (url, options) => { const body = JSON.parse(options.body);"
                "  body.watched_s = 3.0; body.plays = 1; body.response_ms = 1500;"
                "  return real(url, {...options, body: JSON.stringify(body)}); };"
                "document.getElementById('clip').dispatchEvent(new Event('ended'));"
            )
            page.click(".answer[data-rating='5']")
            page.wait(
                f"return document.getElementById('problem-text').textContent === {TEXTS[language]['watch_whole']!r}"
            )
            assert page.js("return location.pathname") == "/trial"
            assert page.trial()["position"] == position
            names.append(f"laptop-{language}-too-early.png")
            page.screenshot(tmp_path / names[-1])
            # once an answer may come, the message goes, and so does the refused choice
            page.wait("return document.getElementById('problem').hidden", 10)
            assert not page.js("return !!document.querySelector('#rating .answer.chosen')")
            assert page.text("#status") == TEXTS[language]["choose"]
            assert held, "the trial's clip was never requested"
            for route in held:
                route.abort()
    update_docs(tmp_path, names)
    out = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(out)]) == 0
    frame = pd.read_csv(out, comment="#")
    assert not set(frame.prolific_pid.dropna()) & {f"{pid}-en", f"{pid}-ja"}  # nothing stored


def test_two_wrong_sound_checks_screen_a_participant_out_politely(served_study, tmp_path):
    study, base = served_study
    language = "ja"
    with open_page("chromium", "phone", language) as page:
        page.goto(f"{base}/?lang={language}&PROLIFIC_PID=browser-deaf-{language}")
        page.click("#agree")
        page.click("#consent-continue")
        page.wait_path("/about")
        for question in ("age_group", "instrument_experience", "piano_experience"):
            page.page.select_option(f"#q-{question}", index=1)
        page.click("#about-continue")
        page.wait_path("/instructions")
        page.click("#start")
        page.wait_path("/sound")
        _sound_check(page, study, wrong=True)
        page.wait_path("/sound")
        _sound_check(page, study, wrong=True)
        page.wait_path("/screened")
        assert page.text("#screened-code") == "SCREENED-TEST"
        shots = Shots(page, tmp_path, "phone", language)
        shots("screened-out", both=True)
        page.goto(base + "/trial")  # no way back to the trials
        page.wait_path("/screened")
    update_docs(tmp_path, shots.names)


@pytest.mark.parametrize("size", ["laptop", "phone"])
def test_the_experimenters_page_in_a_browser(served_study, size, tmp_path):
    """Signed in on a laptop and a phone, in both languages: the page never scrolls sideways
    (its tables scroll in their own boxes), carries no participant chrome, shows the means only
    when asked, and closes and reopens enrolment."""
    study, base = served_study
    names = []
    for language in ("en", "ja"):
        with open_page("chromium", size, language) as page:
            page.goto(f"{base}/admin?lang={language}")
            name = f"{size}-{language}-admin-sign-in.png"
            page.screenshot(tmp_path / name)
            names.append(name)
            page.page.fill("#token", "browser-test-token")
            page.click("button[type=submit]")
            page.wait_for("#participants")  # the table itself needs the earlier tests' participants
            width = SIZES[size][0]
            assert page.js("return document.documentElement.scrollWidth") <= width
            # every column of the participants' table readable without scrolling its box
            # (on a phone: a card a participant)
            table = "const t = document.getElementById('people'); return "
            if page.js(table + "!!t"):
                inner = page.js(table + "[t.scrollWidth, t.parentElement.clientWidth]")
                assert inner[0] <= inner[1] + 1, (size, language, inner)
            assert not page.js(
                "return !!document.querySelector('.language + .title, header .title')"
                " && document.querySelector('header .title').textContent.includes('Piano motion')"
            )
            assert not page.visible("#condition-means")
            page.click("#show-means")
            page.wait_for("#condition-means")
            assert (
                page.js("return document.querySelectorAll('#condition-means tbody tr').length") == 2
            )
            page.click("#enrolment-switch")
            page.wait("return document.getElementById('enrolment-state').className === 'alert'")
            fresh = page.page.context.browser.new_context(  # a new participant now
                viewport=page.page.viewport_size, device_scale_factor=2 if size == "phone" else 1
            )
            newcomer = PlaywrightPage(fresh.new_page())
            newcomer.goto(f"{base}/?lang={language}")
            assert newcomer.js("return document.querySelector('h1').textContent") in (
                "This study is not open right now",
                "現在、この調査は受け付けていません",
            )
            names.append(f"{size}-{language}-enrolment-closed.png")
            newcomer.screenshot(tmp_path / names[-1])
            fresh.close()
            page.click("#enrolment-switch")
            page.wait("return document.getElementById('enrolment-state').className === 'ok'")
            page.click("#hide-means")
            page.wait_for("#means-hidden")
            name = f"{size}-{language}-admin.png"
            page.screenshot(tmp_path / name)
            names.append(name)
    update_docs(tmp_path, names)
