"""The participant's way through the survey in the three browser engines participants arrive
with: Chromium (Chrome, Edge), Firefox ESR (Gecko) and WebKitGTK (Safari's engine; on iOS every
browser is WebKit). From consent to the completion code, each clip played to its end at 1x for
real (H.264/AAC), a pause, a reload that resumes, keys and clicks; at five window sizes the
video, the play control and all five answers fit without scrolling. The server is the real
``m2p-eval serve``; results.csv holds exactly what was answered."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study.manifest import read_manifest
from tests.helpers import tiny_survey_study
from tests.survey.browsers import DOCS, ENGINES, SIZES, check_fits, open_page, serve, update_docs

pytestmark = [
    pytest.mark.slow,
    # Selenium's own WebKitGTK driver still passes an address its RemoteConnection deprecates
    pytest.mark.filterwarnings("ignore:setting remote_server_addr:DeprecationWarning"),
]

CLIP_S = 1.5


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    root = tmp_path_factory.mktemp("engines")
    study = tiny_survey_study(
        root,
        pieces=2,
        clip_s=CLIP_S,
        practices=1,
        checks=1,
        survey="min_watch_fraction = 1.0\nbreak_every = 3",
    )
    with serve(study) as base:
        yield study, base


#: The boxes that must not move while a participant watches and answers (CSS px, rounded).
BOXES = """
const round = r => [r.left, r.top, r.width, r.height].map(v => Math.round(v * 2) / 2);
const q = s => Array.from(document.querySelectorAll(s));
return Object.fromEntries([['video', q('#frame')], ['question', q('#rating legend')],
  ['answers', q('#rating .answer')], ['halves', q('.halves canvas')]]
  .map(([k, es]) => [k, es.map(e => round(e.getBoundingClientRect()))]));
"""


#: The contrast (WCAG 2) of an element's text against its own background, from computed style.
CONTRAST = """
const s = getComputedStyle(document.querySelector(arguments[0]));
const lum = c => { const [r, g, b] = c.match(/[\\d.]+/g).slice(0, 3).map(v => {
  v = v / 255; return v <= 0.03928 ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4); });
  return 0.2126 * r + 0.7152 * g + 0.0722 * b; };
const [a, b] = [lum(s.color), lum(s.backgroundColor)].sort((x, y) => y - x);
return (a + 0.05) / (b + 0.05);
"""


def _play_to_the_end(page, size: str = "") -> None:
    """Press play; the answers unlock when the clip has ended, which is said and focused; at
    ``size`` (a window size of SIZES), nothing moves: the video, the question and every answer
    keep their boxes from before Play, through the playing, to the unlocked answers."""
    assert page.disabled(".answer[data-rating='1']")  # locked before the clip has played
    assert page.js(CONTRAST, ".answer[data-rating='1']") >= 4.5  # locked, still readable
    before = page.js(BOXES)
    page.click("#play")
    page.wait("return document.getElementById('clip').currentTime > 0.2", 10)
    # the pressed button hides: its focus goes to the answers, not to the page
    assert page.js("return document.activeElement.id") == "rating", page.engine
    if size:
        during = page.js(BOXES)
    page.wait("return !document.querySelector(\".answer[data-rating='1']\").disabled", 20)
    # the question inside the answers' box, below its (now coloured) border, on one line or two
    assert page.js(
        "const f = document.getElementById('rating'), a = f.getBoundingClientRect();"
        "const b = f.querySelector('legend').getBoundingClientRect();"
        "return b.top >= a.top + parseFloat(getComputedStyle(f).borderTopWidth) - 0.5"
        " && b.bottom <= a.bottom"
    ), (page.engine, size)
    if size:
        after = page.js(BOXES)
        where = f"{page.engine} at {size}"
        for moment, boxes in (("Play", during), ("the unlocking", after)):
            moved = {k: (before[k], boxes[k]) for k in before if boxes[k] != before[k]}
            assert not moved, (where, f"{moment} moved", moved)
    assert page.js("return document.getElementById('clip').ended")
    assert page.text("#status") == "Now choose an answer."
    assert page.js("return document.getElementById('status').getAttribute('aria-live')") == "polite"
    assert page.js("return document.activeElement.id") == "rating"  # focus on the answers
    assert page.js("return document.getElementById('rating').classList.contains('ready')")


#: The selected answer's solid blue (survey.css's --accent).
ACCENT = "rgb(31, 95, 191)"
STYLE = "const s = getComputedStyle(document.querySelector(arguments[0])); return [s.backgroundColor, s.boxShadow]"


def _hover_is_not_a_choice(page) -> None:
    """The answer under a resting pointer gets a light ring, not the chosen answer's blue."""
    page.hover(".answer[data-rating='2']")
    page.wait("return document.querySelector(\".answer[data-rating='2']\").matches(':hover')", 5)
    background, ring = page.js(STYLE, ".answer[data-rating='2']")
    resting = page.js(STYLE, ".answer[data-rating='1']")  # one not under the pointer
    assert background != ACCENT and background == resting[0], (page.engine, background)
    assert ring != resting[1] and "3px" in ring, (page.engine, ring, resting)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_participant_takes_the_survey(served, engine, tmp_path):
    study, base = served
    pid = f"engine-{engine}"
    answered = {}
    with open_page(engine, "laptop") as page:
        page.goto(f"{base}/?lang=en&PROLIFIC_PID={pid}")
        page.wait_for("#consent-continue")
        page.click("#consent-continue")  # not agreed: said, as a problem
        page.wait_for(".error")
        page.click("#agree")
        page.submit("#consent-continue", "/about")
        for index, question in enumerate(
            ("age_group", "instrument_experience", "piano_experience")
        ):
            page.select(f"#q-{question}", index + 1)
        page.submit("#about-continue", "/instructions")
        page.submit("#start", "/trial")
        page.wait("return document.getElementById('clip').readyState >= 2")
        for size, (width, height) in SIZES.items():  # the first clip's page at every size
            page.resize(width, height)
            page.wait("return document.getElementById('frame').getBoundingClientRect().width > 0")
            check_fits(page, size)
            page.screenshot(tmp_path / f"{engine}-{size}.png")
        update_docs(tmp_path, [f"{engine}-{size}.png" for size in SIZES], DOCS / "engines")
        page.resize(*SIZES["laptop"])
        assert page.text("#label") == "Practice"
        assert page.visible("#progress") and page.visible("#time-left")
        assert page.text("#time-left").startswith(("About", "Less than"))
        trial = page.trial()
        _play_to_the_end(page)
        _hover_is_not_a_choice(page)
        page.press("3")  # keys 1-5 answer
        page.wait_next(trial["position"])
        answered[trial["clip"]] = 3
        position = page.trial()["position"]
        page.reload()  # in mid-study: the same trial again, locked again
        page.wait_path("/trial")
        assert page.trial()["position"] == position
        assert page.disabled(".answer[data-rating='1']")
        assert page.text("#label") == "Video 1 of 5"
        pauses = 0
        sizes = iter(SIZES)  # each clip after the practice at another window size
        while True:
            path = page.js("return location.pathname")
            if path == "/break":
                pauses += 1
                assert "You have finished 2 of 5 videos" in page.text("#break-body")
                page.submit("#end-break", "/trial")
                continue
            if path != "/trial":
                break
            trial = page.trial()
            size = next(sizes, "")
            if size:
                page.resize(*SIZES[size])
                page.wait(
                    "return document.getElementById('frame').getBoundingClientRect().width > 0"
                )
            _play_to_the_end(page, size)
            page.click(".answer[data-rating='4']")
            page.wait_next(trial["position"])
            answered[trial["clip"]] = 4
        assert pauses == 1  # after the third of six clips
        assert page.js("return location.pathname") == "/done"
        code = page.text("#completion-code")
        assert code.startswith("M2P-")
        # the code on one line: one line box, no taller than one line of its font
        assert page.js(
            "const e = document.getElementById('completion-code');"
            "return e.getClientRects().length === 1 &&"
            " e.getBoundingClientRect().height < 2 * parseFloat(getComputedStyle(e).fontSize)"
        )
        page.click("#copy-code")
        page.wait("return document.getElementById('copy-status').textContent === 'Copied'", 5)
        page.resize(*SIZES["phone"])
        assert page.js("return document.documentElement.scrollWidth") <= SIZES["phone"][0]
        assert (
            page.js("return document.getElementById('completion-code').getClientRects().length")
            == 1
        )
    out = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(out)]) == 0
    frame = pd.read_csv(out, comment="#")
    rows = frame[frame.prolific_pid == pid]
    stimuli = {
        r.stimulus_id
        for r in read_manifest(study.parent / "stimuli" / "manifest.csv")
        if r.kind == "stimulus"
    }
    assert sorted(rows.stimulus_id) == sorted(stimuli)
    assert dict(zip(rows.stimulus_id, rows.rating, strict=True)) == {
        clip: rating for clip, rating in answered.items() if clip in stimuli
    }
    assert (rows.plays == 1).all()
    # the engine's player asks for every clip as a media element does, with a Range header or
    # Sec-Fetch-Dest: video (the screening's download rule flags clips fetched otherwise)
    assert (rows.clip_plain_requests == 0).all(), rows.clip_plain_requests.tolist()
    assert rows.watched_s.between(CLIP_S - 0.25, CLIP_S + 0.25).all(), rows.watched_s.tolist()
    assert (rows.server_watch_s >= CLIP_S - 0.5).all() and (rows.early_ratings == 0).all()
    assert set(
        rows.user_agent.str.contains(
            {"chromium": "Chrome", "firefox": "Firefox", "webkit": "AppleWebKit"}[engine]
        )
    ) == {True}
    shutil.rmtree(tmp_path, ignore_errors=True)


@pytest.fixture(scope="module")
def side_by_side(tmp_path_factory):
    """A preference study (two pieces, each pair in both arrangements, a practice clip)."""
    root = tmp_path_factory.mktemp("side-by-side")
    study = tiny_survey_study(
        root,
        pieces=2,
        clip_s=CLIP_S,
        practices=1,
        design="preference",
        survey="min_watch_fraction = 1.0\nbreak_every = 0",
    )
    with serve(study) as base:
        yield study, base


def _check_letters_px() -> int:
    """The height (pixels, first to last row of letters) of a side-by-side check's instruction
    over one 720 x 480 half, as render draws it (tests/stimuli/test_banner.py: render does)."""
    import numpy as np

    from m2p_eval.stimuli.banner import Banner, draw_banner
    from m2p_eval.stimuli.clip import HALF_BANNER_SHARE

    half = np.zeros((480, 720, 3), np.uint8)
    banner = Banner("Please answer: Right, probably", "en", 0, 1, HALF_BANNER_SHARE)
    rows = np.flatnonzero((next(draw_banner(iter([half]), banner)) > 200).all(axis=2).any(axis=1))
    return int(rows[-1] - rows[0] + 1)


#: The stacked halves' boxes, whether they show, the video's opacity, each answer's overflow
#: and the words of its label broken across lines, and each canvas's pixels of either
#: condition's square (tests/helpers.py: human's yellow, generated's cyan): what it drew.
HALVES = """
const box = e => { const r = e.getBoundingClientRect(); return [r.left, r.top, r.width, r.height]; };
const lit = c => { const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const n = {human: 0, generated: 0};
  for (let i = 0; i < d.length; i += 4) {
    if (d[i] > 200 && d[i + 1] > 140 && d[i + 2] < 100) n.human++;
    if (d[i] < 100 && d[i + 1] > 140 && d[i + 2] > 200) n.generated++; }
  return n; };
const broken = e => { const text = e.querySelector('.text').firstChild, range = document.createRange();
  const words = []; let at = 0;
  for (const word of text.data.split(' ')) {
    range.setStart(text, at); range.setEnd(text, at + word.length); at += word.length + 1;
    if (new Set(Array.from(range.getClientRects()).map(r => Math.round(r.top))).size > 1) words.push(word); }
  return words; };
const canvases = Array.from(document.querySelectorAll('.halves canvas'));
return {
  shown: getComputedStyle(document.getElementById('halves')).display !== 'none',
  halves: canvases.map(box), lit: canvases.map(lit),
  captions: Array.from(document.querySelectorAll('.halves .caption')).map(e => e.textContent),
  opacity: getComputedStyle(document.getElementById('clip')).opacity,
  frame: box(document.getElementById('frame')),
  answers: Array.from(document.querySelectorAll('#rating .answer')).map(
    e => [...box(e), e.scrollWidth - e.clientWidth, broken(e)])
};
"""


def _assert_fills_the_phone(page, size: str, left: str, right: str) -> None:
    """Upright: the halves stacked, each the screen's width (300 CSS px or more, or 40 % of
    its area), captioned, the check's letters 14 CSS px high; sideways: the pair 80 % of the
    width or more over one row of five answers 44 px tall; the labels inside their answers, no
    word broken across two lines."""
    width, height = SIZES[size]
    where = f"{page.engine} at {size}"
    seen = page.js(HALVES)
    upright = height > width
    assert seen["shown"] == upright, (where, seen)
    for answer in seen["answers"]:
        assert answer[4] <= 0, (where, "a label overflows its answer", answer)
        assert not answer[5], (where, "a word broken across lines", answer)
    if upright:
        top, bottom = seen["halves"]
        assert top[1] + top[3] <= bottom[1] and seen["opacity"] == "0", (where, seen)
        for half in (top, bottom):
            assert half[2] >= 300 or half[2] * half[3] >= 0.4 * width * height, (where, half)
            assert _check_letters_px() * half[2] / 720 >= 14, (where, "the check's text", half)
        assert seen["captions"] == ["Left", "Right"]
        # each canvas drew its own half: the left condition's square above, the right's below
        for counts, condition in zip(seen["lit"], (left, right), strict=True):
            other = next(c for c in counts if c != condition)
            assert counts[condition] > 500 and counts[other] < 50, (where, seen["lit"])
    else:
        assert seen["frame"][2] >= 0.8 * width, (where, seen["frame"])
        rows = {round(a[1]) for a in seen["answers"]}
        assert len(rows) == 1 and min(a[3] for a in seen["answers"]) >= 44, (where, seen)


@pytest.mark.parametrize("engine", ENGINES)
def test_side_by_side_clips_fill_a_phone_upright_and_sideways(side_by_side, engine, tmp_path):
    """On a phone held upright (390 x 844 and 390 x 664) and sideways (844 x 390): the two
    figures as large as the screen allows, and nothing moves while a clip plays and unlocks."""
    study, base = side_by_side
    rows = {r.stimulus_id: r for r in read_manifest(study.parent / "stimuli" / "manifest.csv")}
    with open_page(engine, "phone") as page:
        page.goto(f"{base}/?lang=en&PROLIFIC_PID=sides-{engine}")
        page.click("#agree")
        page.submit("#consent-continue", "/about")
        for index, question in enumerate(
            ("age_group", "instrument_experience", "piano_experience")
        ):
            page.select(f"#q-{question}", index + 1)
        page.submit("#about-continue", "/instructions")
        page.submit("#start", "/trial")
        names = []
        for size in ("phone-tall", "phone", "phone-landscape"):  # a clip at each size
            page.resize(*SIZES[size])
            page.wait("return document.getElementById('clip').readyState >= 2")
            check_fits(page, size)
            trial = page.trial()
            row = rows[trial["clip"]]
            left, right = (row.condition, row.right_condition or row.condition)
            _play_to_the_end(page, size)
            _assert_fills_the_phone(page, size, left, right)
            names.append(f"{engine}-side-by-side-{size}.png")
            page.screenshot(tmp_path / names[-1])
            page.click(".answer[data-rating='2']")
            page.wait_next(trial["position"])
        update_docs(tmp_path, names, DOCS / "designs")
