"""A participant takes the survey in a real browser (Debian's Chromium, driven by Playwright) on
a laptop-sized and a phone-sized window: consent, questions, clips played to their end, ratings,
a reload and a closed tab in mid-study, completion; then the export holds exactly those rows.

The clips are a real rendered study (``m2p-eval study init`` + ``m2p-eval render``) served by the
real ``m2p-eval serve`` command. Screenshots of every page go to the test's folder, and to
``docs/screenshots/`` when ``M2P_UPDATE_SCREENSHOTS=1`` (``make screenshots``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study.manifest import read_manifest
from m2p_eval.survey.server import free_port, wait_for_http
from tests.conftest import small_study_copy
from tests.helpers import CHROMIUM, CHROMIUM_FLAGS

pytestmark = pytest.mark.slow  # the whole module: make test-quick leaves it out

DOCS = Path(__file__).resolve().parents[2] / "docs" / "screenshots"
VIEWPORTS = {
    "laptop": {"viewport": {"width": 1280, "height": 800}, "locale": "en-GB"},
    "phone": {
        "viewport": {"width": 390, "height": 844},
        "device_scale_factor": 2,
        "is_mobile": True,
        "has_touch": True,
        "locale": "ja-JP",
    },
}


@pytest.fixture(scope="module")
def served_study(tmp_path_factory, small_study_template):
    if os.environ.get("M2P_REQUIRE_BROWSER") and not Path(CHROMIUM).exists():
        raise RuntimeError(f"{CHROMIUM} is missing and M2P_REQUIRE_BROWSER is set")
    pytest.importorskip("playwright.sync_api")
    if not Path(CHROMIUM).exists():
        pytest.skip("Debian's chromium is not installed (make test installs it)")
    study = small_study_copy(small_study_template, tmp_path_factory.mktemp("browser"))
    text = study.read_text().replace('screened_code = ""', 'screened_code = "SCREENED-TEST"')
    study.write_text(text)
    assert main(["render", str(study)]) == 0
    port = free_port()
    environment = dict(os.environ, M2P_ADMIN_TOKEN="browser-test-token")
    server = subprocess.Popen(
        [sys.executable, "-m", "m2p_eval.cli", "serve", str(study), "--port", str(port)],
        env=environment,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(base + "/healthz", server)
        yield study, base
    finally:
        server.terminate()
        server.wait(timeout=30)
        banner = server.stdout.read()
        server.stdout.close()
        assert f"participants:  {base}/" in banner and "browser-test-token" in banner


def _shoot(page, folder: Path, name: str) -> None:
    path = folder / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    if os.environ.get("M2P_UPDATE_SCREENSHOTS") == "1":
        DOCS.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, DOCS / path.name)


def _sound_check(page, study: Path, wrong: bool = False) -> None:
    """Listen to the notes and count them as a person would (the answer from the manifest, the
    experimenter's key); ``wrong``: count wrong."""
    assert page.url.endswith("/sound")
    clip = page.eval_on_selector("#notes", "a => a.src").rsplit("/", 1)[1].removesuffix(".mp4")
    answers = {
        r.stimulus_id: r.answers for r in read_manifest(study.parent / "stimuli/manifest.csv")
    }
    count = int(answers[clip]) + (1 if wrong else 0)
    assert page.is_disabled(f".answer[value='{count}']")  # locked until the notes have played
    page.click("#play-notes")
    page.wait_for_selector(f".answer[value='{count}']:not([disabled])", timeout=20_000)
    with page.expect_navigation():
        page.click(f".answer[value='{count}']")


def _play_to_end_and_rate(page, rating: int) -> dict:
    """Press play, wait for the answers to unlock at the clip's end, answer; returns the trial."""
    trial = page.eval_on_selector("#trial", "e => ({...e.dataset})")
    assert page.is_disabled(".answer[data-rating='3']")  # locked before the clip has played
    page.click("#play")  # at 1x: the server refuses an answer sooner than the clip
    page.wait_for_selector(".answer[data-rating='1']:not([disabled])", timeout=20_000)
    assert page.eval_on_selector("#clip", "v => v.ended")
    with page.expect_navigation():
        page.click(f".answer[data-rating='{rating}']")
    return trial


@pytest.mark.parametrize("device", list(VIEWPORTS))
def test_a_participant_takes_the_whole_survey(served_study, device, tmp_path):
    from playwright.sync_api import sync_playwright

    study, base = served_study
    pid = f"browser-{device}"
    answers = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        try:
            context = browser.new_context(**VIEWPORTS[device])
            page = context.new_page()
            page.goto(f"{base}/?PROLIFIC_PID={pid}&STUDY_ID=browser&SESSION_ID=s1")
            japanese = device == "phone"
            assert page.locator("html").get_attribute("lang") == ("ja" if japanese else "en")
            _shoot(page, tmp_path, f"{device}-1-consent")
            page.click("#consent-continue")
            assert page.locator(".error").is_visible()  # must agree
            page.check("#agree")
            page.click("#consent-continue")
            page.select_option("#q-age_group", "30s")
            page.select_option("#q-instrument_experience", "over_10y")
            page.select_option("#q-piano_experience", "5_10y")
            _shoot(page, tmp_path, f"{device}-2-about")
            page.click("#about-continue")
            _shoot(page, tmp_path, f"{device}-3-instructions")
            page.click("#start")
            if device == "phone":  # a wrong count first: another version, said so, then right
                _sound_check(page, study, wrong=True)
                assert page.url.endswith("/sound") and page.locator(".error").is_visible()
            _shoot(page, tmp_path, f"{device}-4-sound-check")
            _sound_check(page, study)
            page.wait_for_function("() => document.getElementById('clip').readyState >= 2")
            _shoot(page, tmp_path, f"{device}-5-trial")  # the clip's first frame is shown
            trial = page.eval_on_selector("#trial", "e => ({...e.dataset})")
            assert trial["replays"] == "0"
            page.click("#play")
            page.wait_for_selector(".answer[data-rating='1']:not([disabled])", timeout=20_000)
            assert page.is_hidden("#play")  # no replay by default
            with page.expect_navigation():
                page.click(".answer[data-rating='2']")
            first = trial
            assert first["position"] == "0"  # the practice clip
            # a browser that refuses to play (as Safari may) is told so, and it is recorded
            page.evaluate(
                """() => { const play = HTMLMediaElement.prototype.play; let once = true;
                   HTMLMediaElement.prototype.play = function () {
                     if (once) { once = false; return Promise.reject(new DOMException('no', 'NotAllowedError')); }
                     return play.call(this); }; }"""
            )
            page.click("#play")
            page.wait_for_selector("#play:not([disabled])")
            assert page.text_content("#status").strip() in (
                "Your browser did not start the video. Please press Play again.",
                "ブラウザが動画を再生しませんでした。もう一度「再生」を押してください。",
            )
            page.click("#play")
            page.wait_for_selector(".answer[data-rating='1']:not([disabled])", timeout=20_000)
            _shoot(page, tmp_path, f"{device}-6-trial-answer")
            blocked = page.eval_on_selector("#trial", "e => e.dataset.clip")
            with page.expect_navigation():
                page.click(".answer[data-rating='5']")
            answers[blocked] = 5
            before = page.eval_on_selector("#trial", "e => e.dataset.position")
            page.reload()  # in mid-study: the same trial again, locked again
            assert page.eval_on_selector("#trial", "e => e.dataset.position") == before
            assert page.is_disabled(".answer[data-rating='1']")
            page.close()  # a closed tab: the study's address leads back to the same trial
            page = context.new_page()
            page.goto(base + "/")
            assert page.url.endswith("/trial")
            assert page.eval_on_selector("#trial", "e => e.dataset.position") == before
            while page.url.endswith("/trial"):
                trial = _play_to_end_and_rate(page, 4)
                answers[trial["clip"]] = 4
            assert page.url.endswith("/done")
            code = page.text_content("#completion-code")
            assert code.startswith("M2P-")
            _shoot(page, tmp_path, f"{device}-7-done")
        finally:
            browser.close()
    out = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(out)]) == 0
    frame = pd.read_csv(out, comment="#")
    rows = frame[frame.prolific_pid == pid]
    manifest = {
        row.stimulus_id: row
        for row in read_manifest(study.parent / "stimuli" / "manifest.csv")
        if row.kind == "stimulus"
    }
    assert sorted(rows.stimulus_id) == sorted(manifest)  # exactly one row per stimulus
    shown = {clip: rating for clip, rating in answers.items() if clip in manifest}
    assert len(shown) == len(answers) - 2  # the others were render's two attention checks
    assert dict(zip(rows.stimulus_id, rows.rating, strict=True)) == shown
    assert set(rows.language) == {"ja" if device == "phone" else "en"}
    for row in rows.itertuples():
        assert (row.piece, row.condition) == (
            manifest[row.stimulus_id].piece,
            manifest[row.stimulus_id].condition,
        )
        assert row.plays == 1 and 2.5 <= row.watched_s <= 3.2 and row.response_ms >= 0
        assert row.server_watch_s >= row.clip_s - 0.5 and row.early_ratings == 0
        assert row.clip_downloads >= 1 and row.page_loads >= 1
        assert str(row.clip_first_requested_at).endswith("Z")  # the server sent it: when
        assert row.completed == "yes" and row.age_group == "30s"
        assert row.checks_total == 2  # render's two attention checks
    assert list(rows.play_error.fillna("")) == ["NotAllowedError"] + [""] * (len(rows) - 1)


def test_a_faked_player_is_refused_by_the_server(served_study, tmp_path):
    """A participant who fires the video's ``ended`` at once and claims the whole clip was played
    is refused: the page says to watch the whole clip and stays; nothing is stored."""
    from playwright.sync_api import sync_playwright

    study, base = served_study
    pid = "browser-cheat"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_context(**VIEWPORTS["laptop"]).new_page()
            page.goto(f"{base}/?PROLIFIC_PID={pid}")
            page.check("#agree")
            page.click("#consent-continue")
            for question, value in (("age_group", "30s"), ("instrument_experience", "none")):
                page.select_option(f"#q-{question}", value)
            page.select_option("#q-piano_experience", "none")
            page.click("#about-continue")
            page.click("#start")
            _sound_check(page, study)
            position = page.eval_on_selector("#trial", "e => e.dataset.position")
            # forge what the page measures, then pretend the clip has ended
            page.evaluate(
                """() => { const real = window.fetch;
                   window.fetch = (url, options) => { const body = JSON.parse(options.body);
                     body.watched_s = 3.0; body.plays = 1; body.response_ms = 1500;
                     return real(url, {...options, body: JSON.stringify(body)}); };
                   document.getElementById('clip').dispatchEvent(new Event('ended')); }"""
            )
            page.click(".answer[data-rating='5']")
            page.wait_for_function(
                "() => document.getElementById('status').textContent.includes('watch the whole')"
            )
            assert page.url.endswith("/trial")
            assert page.eval_on_selector("#trial", "e => e.dataset.position") == position
            _shoot(page, tmp_path, "laptop-8-too-early")
        finally:
            browser.close()
    out = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(out)]) == 0
    frame = pd.read_csv(out, comment="#")
    assert pid not in set(frame.prolific_pid.dropna())  # the refused answer was not stored


def test_two_wrong_sound_checks_screen_a_participant_out_politely(served_study, tmp_path):
    from playwright.sync_api import sync_playwright

    study, base = served_study
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_context(**VIEWPORTS["phone"]).new_page()
            page.goto(f"{base}/?PROLIFIC_PID=browser-deaf")
            page.check("#agree")
            page.click("#consent-continue")
            for question in ("age_group", "instrument_experience", "piano_experience"):
                page.select_option(f"#q-{question}", index=1)
            page.click("#about-continue")
            page.click("#start")
            _sound_check(page, study, wrong=True)
            _sound_check(page, study, wrong=True)
            assert page.url.endswith("/screened")
            assert page.text_content("#screened-code") == "SCREENED-TEST"
            _shoot(page, tmp_path, "phone-9-screened-out")
            page.goto(base + "/trial")  # no way back to the trials
            assert page.url.endswith("/screened")
        finally:
            browser.close()
