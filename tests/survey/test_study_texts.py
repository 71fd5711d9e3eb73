"""What a participant reads that depends on the study: the consent page's length (the study's
own, rounded up) and task (the design's), in both languages and for each design; the sound
check that says it is locked, and what one more wrong answer does; the screened-out page's code;
and a study that would screen people out with no code is refused before it starts."""

from __future__ import annotations

import html
import math
import re

import pytest

from m2p_eval.cli import main
from m2p_eval.errors import InputError
from m2p_eval.study import read_manifest
from m2p_eval.survey.app import create_app
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant

#: A sentence of each design's task at consent, by language.
TASKS = {
    "rating": {
        "en": "whether you think its motion was recorded from a real pianist",
        "ja": "実際のピアニストから記録されたものか",
    },
    "preference": {
        "en": "which of the two motions looks more like a real pianist's",
        "ja": "左右どちらの動作がより実際のピアニストらしく見えるか",
    },
    "appropriateness": {
        "en": "which of the two motions fits the music better",
        "ja": "左右どちらの動作が音楽により合っているか",
    },
}
LENGTH = {"en": "It takes about {} minutes.", "ja": "所要時間は約{}分です。"}


def _expected_minutes(study, per_participant: int) -> int:
    """The length computed here from the manifest: two minutes of first pages, then each clip
    a participant sees, watched and answered (6 s an answer), rounded up to whole minutes."""
    rows = read_manifest(study.parent / "stimuli" / "manifest.csv")
    stimuli = [r for r in rows if r.kind == "stimulus"]
    practice = [r for r in rows if r.kind == "practice"]
    clip_s = sum(r.duration_s for r in stimuli) / len(stimuli)
    return math.ceil((120 + (per_participant + len(practice)) * (clip_s + 6.0)) / 60)


@pytest.mark.parametrize("design", ["rating", "preference", "appropriateness"])
def test_consent_says_the_designs_task_and_the_studys_length(tmp_path, design):
    conditions = ("human", "beats", "nobeats")
    study = tiny_survey_study(tmp_path, pieces=3, conditions=conditions, design=design, practices=1)
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    cells = 9  # 3 pieces x 3 conditions (or 3 pairs of them)
    minutes = _expected_minutes(study, cells)
    assert minutes == math.ceil((120 + 10 * 7.0) / 60) == 4  # not the 15 it used to say
    for language in ("en", "ja"):
        page = html.unescape(Participant(app, f"?lang={language}").first.get_data(as_text=True))
        assert LENGTH[language].format(minutes) in page
        assert "15" not in re.sub(r"<[^>]+>", "", page)
        assert TASKS[design][language] in page
        for other in set(TASKS) - {design}:
            assert TASKS[other][language] not in page


def test_a_study_that_replaces_the_consent_keeps_its_own(tmp_path):
    study = tiny_survey_study(
        tmp_path,
        design="preference",
        conditions=("human", "generated"),
        survey='[survey.text.en]\nconsent_body = "Our own words, {minutes} min."',
    )
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    page = html.unescape(Participant(app, "?lang=en").first.get_data(as_text=True))
    assert f"Our own words, {_expected_minutes(study, 2)} min." in page
    assert TASKS["preference"]["en"] not in page


def _sound_study(tmp_path, screened: str):
    return tiny_survey_study(
        tmp_path, sounds=2, survey=f"sound_check = true\n{screened}", name="sound"
    )


@pytest.mark.parametrize("language", ["en", "ja"])
def test_the_sound_check_is_locked_then_warns_then_gives_the_code(tmp_path, language):
    app = create_app(
        _sound_study(tmp_path, 'screened_code = "SC-42"'),
        "sqlite://",
        admin_token="t",
        announce=False,
    )
    person = Participant(app, f"?lang={language}")
    person.client.post("/consent", data={"agree": "yes", "csrf_token": person.token})
    answers = {"age_group": "30s", "instrument_experience": "none", "piano_experience": "none"}
    person.client.post("/about", data={"csrf_token": person.token, **answers})
    person.client.post("/instructions", data={"csrf_token": person.token})
    first = person.client.get("/sound").get_data(as_text=True)
    locked = {"en": "The answers open when the notes have played.", "ja": "音が鳴り終わると"}
    last_try = {"en": "If this answer is wrong too, the study ends here", "ja": "この回答も違って"}
    assert locked[language] in first and last_try[language] not in first
    assert len(re.findall(r'class="answer" name="count" value="\d" disabled', first)) == 6
    person.client.post("/sound", data={"count": "9", "csrf_token": person.token})
    again = person.client.get("/sound").get_data(as_text=True)
    assert last_try[language] in again and 'role="alert"' in again
    person.client.post("/sound", data={"count": "9", "csrf_token": person.token})
    screened = person.client.get("/screened").get_data(as_text=True)
    assert 'id="screened-code">SC-42<' in screened


def test_a_sound_check_without_a_screened_code_is_refused_in_one_sentence(tmp_path, capsys):
    study = _sound_study(tmp_path, "")
    with pytest.raises(InputError, match="screened_code and screened_url are empty"):
        create_app(study, "sqlite://", admin_token="t", announce=False)
    assert main(["serve", str(study), "--db", "sqlite://"]) == 2
    said = capsys.readouterr().err
    assert said.count("\n") == 1 and "sound_check = true" in said and "Traceback" not in said
    # a screened-out address instead of a code will do
    url = 'screened_url = "https://example.org/screened"'
    study.write_text(study.read_text().replace("sound_check = true", f"sound_check = true\n{url}"))
    create_app(study, "sqlite://", admin_token="t", announce=False)


def test_every_page_names_its_icon_and_the_browsers_guess_is_answered(tmp_path):
    app = create_app(tiny_survey_study(tmp_path), "sqlite://", admin_token="t", announce=False)
    client = app.test_client()
    for path in ("/", "/admin"):
        assert 'rel="icon" href="/static/favicon.svg"' in client.get(path).get_data(as_text=True)
    with client.get("/favicon.ico") as icon:  # asked for by browsers whatever the page says
        assert icon.status_code == 200 and icon.mimetype == "image/svg+xml"
        assert icon.get_data(as_text=True).startswith("<svg")
    with client.get("/static/favicon.svg") as named:
        assert named.status_code == 200


@pytest.mark.parametrize(
    ("design", "ratio"), [("rating", 64 / 48), ("preference", (2 * 360 + 8) / 240)]
)
def test_the_trial_page_gives_the_videos_box_the_clips_shape(tmp_path, design, ratio):
    """Before its first frame: the study's frame size (the tiny study's 64 x 48; side by side,
    two 360 x 240 and the divider), and a side-by-side clip's stacked halves theirs."""
    study = tiny_survey_study(tmp_path, design=design, conditions=("human", "generated"))
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    person = Participant(app)
    person.enrol()
    page = person.client.get("/trial").get_data(as_text=True)
    assert float(re.search(r'id="frame" data-ratio="([\d.]+)"', page)[1]) == pytest.approx(
        ratio, abs=1e-5
    )
    halves = re.findall(r'<canvas id="half-(\w+)" width="(\d+)" height="(\d+)">', page)
    if design == "rating":
        assert not halves and 'id="halves"' not in page
    else:
        assert halves == [("left", "360", "240"), ("right", "360", "240")]
        assert 'data-divider="8"' in page and ">Left</span>" in page and ">Right</span>" in page
