"""One rule decides who is flagged: a study with careless, fast, reloading and honest
participants, taken over the survey's routes, is screened alike by /admin's monitor, by
``m2p-eval export`` and by ``m2p-eval analyze`` (flags.csv); and each rule on its own."""

from __future__ import annotations

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study.screening import FLAG_KEYS, SCREENING, flag_participants, screen
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage.clock import ManualClock
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant


def _take(
    app, clock: ManualClock, rating_of, fast: bool = False, reloads: int = 0, said: int = 0
) -> str:
    """One participant through every trial (the clip watched to its end, unless ``fast``:
    then answered as it starts), the first trial's page served ``reloads`` times more, of
    which the page says ``said`` were reloads; returns their participant id."""
    person = Participant(app)
    person.enrol(clock=clock)
    while (current := person.trial()) is not None:
        position, clip = current
        for _ in range(reloads if position == 0 else 0):
            assert person.client.get("/trial").status_code == 200  # the page served again
        clock.advance(0.0 if fast else 60.0)
        told = {"reloads": said} if position == 0 and said else {}
        response = person.rate(position, clip, rating_of(position), watched_s=1.0, **told)
        assert response.status_code == 200, response.get_data(as_text=True)
    with person.client.session_transaction() as session:
        return session["pid"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """Six participants: two honest, one careless (3 to everything), one fast (answers as
    the clip starts), one who reloads a trial page five times, one whose trial page is shown
    five more times by Back and other tabs (none a reload)."""
    from m2p_eval.survey.app import create_app

    root = tmp_path_factory.mktemp("screening")
    path = tiny_survey_study(root, pieces=3, practices=0)
    clock = ManualClock()
    app = create_app(path, admin_token="t", announce=False, clock=clock)
    people = {
        "honest": _take(app, clock, lambda k: 1 + k % 5),
        "honest too": _take(app, clock, lambda k: 5 - k % 4),
        "careless": _take(app, clock, lambda k: 3),
        "fast": _take(app, clock, lambda k: 2 + k % 3, fast=True),
        "reloading": _take(app, clock, lambda k: 1 + (k * 2) % 5, reloads=5, said=5),
        "tabs": _take(app, clock, lambda k: 1 + (k * 3) % 5, reloads=5),
    }
    admin = app.test_client()
    admin_view = admin.get("/admin/progress.json", headers={"Authorization": "Bearer t"})
    page = admin.get("/admin", headers={"Authorization": "Bearer t"}).get_data(as_text=True)
    survey_state(app).store.engine.dispose()
    return path, people, admin_view.get_json(), page


def _monitor_flags(view: dict) -> dict[str, list[str]]:
    return {p["participant_id"]: [k for k, _ in p["flags"]] for p in view["people"] if p["flags"]}


def test_admin_export_and_analyze_flag_the_same_participants(study, tmp_path, capsys):
    path, people, view, page = study
    expected = {
        people["careless"]: ["same"],
        people["fast"]: ["before_end", "fast"],  # answers as the 1 s clip starts
        people["reloading"]: ["reloads"],
        people["tabs"]: ["reloads"],
    }
    assert _monitor_flags(view) == expected
    assert view["counts"]["flagged"] == 4
    # shown again counted by the server, reloads by the browser's word: each as it was
    told = {p["participant_id"]: dict(p["flags"]) for p in view["people"]}
    assert told[people["reloading"]]["reloads"] == {"n": 5, "reloads": 5}
    assert told[people["tabs"]]["reloads"] == {"n": 5, "reloads": 0}
    assert "5 trial pages shown again (5 reloaded)" in page
    assert "5 trial pages shown again (0 reloaded)" in page
    careless = next(p for p in view["people"] if p["participant_id"] == people["careless"])
    assert careless["flags"][0][1]["answer"] == 3  # a number in /admin's JSON, as before
    results = tmp_path / "results.csv"
    assert main(["export", str(path), "-o", str(results)]) == 0
    printed = capsys.readouterr().out
    for who, keys in expected.items():
        line = next(line for line in printed.splitlines() if line.strip().startswith(who))
        assert {"same": "same answer", "before_end": "before the clip", "reloads": "again"}[
            keys[0]
        ] in line
    assert "4 participant(s) flagged" in printed
    for honest in (people["honest"], people["honest too"]):
        assert honest not in printed
    assert main(["analyze", str(results), "-o", str(tmp_path / "analysis")]) == 0
    flags = pd.read_csv(tmp_path / "analysis" / "flags.csv", comment="#")
    assert sorted(flags["participant_id"]) == sorted(expected)
    by_id = dict(zip(flags["participant_id"], flags["reasons"], strict=True))
    assert "the same answer (3)" in by_id[people["careless"]]
    assert "shown 5 trial page(s) again" in by_id[people["reloading"]]
    assert "5 of them reloads" in by_id[people["reloading"]]
    assert "0 of them reloads, the rest Back" in by_id[people["tabs"]]


def test_the_admin_page_shows_each_reason_in_its_words(study):
    from m2p_eval.survey.admin_texts import ADMIN_TEXTS

    for texts in ADMIN_TEXTS.values():
        for key in FLAG_KEYS:  # every reason the screening gives has its words in each language
            assert f"flag_{key}" in texts, key
            texts[f"flag_{key}"].format(n=2, s="+0.1", answer=3, fraction="100%", reloads=1)


def _rows(**columns) -> pd.DataFrame:
    frame = pd.DataFrame(columns)
    frame.insert(0, "participant_id", [f"p{k // 4}" for k in range(len(frame))])
    return frame


def test_each_rule_at_its_limit():
    n = 8  # two participants of four ratings each
    base = dict(rating=[1, 2, 3, 4] * 2, clip_s=["2.000"] * n, stimulus_id=list("abcd") * 2)
    limit = SCREENING.fast_answer_s
    # p0's median answer just under the limit after the clip's end, p1's at it
    watch = [2 + limit - 0.01] * 4 + [2 + limit] * 4
    flagged = screen(_rows(**base, server_watch_s=watch))
    assert list(flagged) == ["p0"] and flagged["p0"][0].key == "fast"
    # watched: the whole clip less the tolerance is watched, a hair less is not
    tolerance = SCREENING.watch_tolerance_s
    watched = [2 - tolerance] * 4 + [2 - tolerance - 0.01] + [2.0] * 3
    assert [f.key for f in screen(_rows(**base, watched_s=watched))["p1"]] == ["watched"]
    assert list(screen(_rows(**base, watched_s=watched))) == ["p1"]
    # reloads: three extra page loads pass, four do not
    loads = [2, 2, 2, 1] + [2, 2, 2, 2]
    assert list(screen(_rows(**base, page_loads=loads))) == ["p1"]
    # the same answer needs four clips; three are not enough
    same = pd.DataFrame({"participant_id": ["a"] * 3 + ["b"] * 4, "rating": [3] * 7})
    assert list(flag_participants(same)["participant_id"]) == ["b"]


def test_the_survey_and_the_screening_agree_on_watching():
    from m2p_eval.study.schema import WATCH_TOLERANCE_S, SurveySettings

    assert SurveySettings().min_watch_fraction == SCREENING.watched_fraction
    assert SCREENING.watch_tolerance_s == WATCH_TOLERANCE_S


def test_rater_flags_name_each_problem():
    rows = []
    for participant, ratings, response_ms, watched, failed in [
        ("fine", [1, 4, 2, 5, 3, 2], 1500, 15.0, 0),
        ("same", [3, 3, 3, 3, 3, 3], 1500, 15.0, 0),
        ("quick", [1, 4, 2, 5, 3, 2], 120, 15.0, 0),
        ("skipped", [1, 4, 2, 5, 3, 2], 1500, 6.0, 0),
        ("careless", [1, 4, 2, 5, 3, 2], 1500, 15.0, 1),
    ]:
        for k, rating in enumerate(ratings):
            rows.append(
                {
                    "participant_id": participant,
                    "piece": f"P{k // 2}",
                    "condition": ("human", "generated")[k % 2],
                    "stimulus_id": f"s{k}",
                    "rating": rating,
                    "response_ms": response_ms,
                    "watched_s": watched if k == 0 else 15.0,
                    "checks_failed": failed,
                    "checks_total": 2,
                }
            )
    flags = flag_participants(pd.DataFrame(rows)).set_index("participant_id")["reasons"]
    assert set(flags.index) == {"same", "quick", "skipped", "careless"}
    assert "same answer (3)" in flags["same"] and "120 ms" in flags["quick"]
    assert (
        "1 clip(s) less than 100% through" in flags["skipped"]
        and "failed 1 of 2 attention" in flags["careless"]
    )


def test_the_reading_completion_and_download_rules_at_their_limits():
    from m2p_eval.study.screening import reading_floor_s

    n = 8  # two participants of four ratings each
    base = dict(rating=[1, 2, 3, 4] * 2, clip_s=["2.000"] * n, stimulus_id=list("abcd") * 2)
    floor = reading_floor_s(160, "en")
    assert floor == 16.0  # 160 words at 600 a minute
    assert reading_floor_s(240, "ja") == 12.0  # 240 characters at 1200 a minute
    # reading: the two pages together; p0 a hair under the floor, p1 at it
    reading = dict(reading_words=[160] * n, language=["en"] * n, instructions_s=[6.0] * n)
    read = screen(_rows(**base, **reading, consent_s=[floor - 6.01] * 4 + [floor - 6] * 4))
    assert list(read) == ["p0"] and read["p0"][0].key == "reading"
    # short: four clips of 2 s and 0.4 s an answer take 9.6 s
    pace = dict(clips_answered=[4] * n, clips_answered_s=[8.0] * n)
    short = screen(_rows(**base, **pace, completion_s=[9.59] * 4 + [9.6] * 4))
    assert list(short) == ["p0"] and short["p0"][0].key == "short"
    # download: over half the clips fetched plainly; half is not enough
    plain = screen(_rows(**base, clip_plain_requests=[1, 1, 0, 0] + [1, 1, 1, 0]))
    assert list(plain) == ["p1"] and plain["p1"][0].key == "download"


def test_reading_units_count_words_and_japanese_characters():
    from m2p_eval.study.screening import reading_units

    assert reading_units("Don't reload the page, please.", "en") == 5
    assert (
        reading_units("動画を最後まで、ご覧ください。", "ja") == 13
    )  # 7 + 6, punctuation left out
