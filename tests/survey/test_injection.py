"""Hostile values from a participant's link and requests: a control character in a URL
parameter is refused, a formula in one is exported as text in its own row, and JSON nested
deeply or sent oversized is refused with one sentence, never a server error."""

from __future__ import annotations

import io
import json

import pandas as pd
import pytest

from m2p_eval.survey.export import results_csv
from m2p_eval.survey.state import survey_state
from tests.survey.test_hardening import dispose, make
from tests.survey_client import Participant


@pytest.mark.parametrize("character", ["%0D", "%0A", "%09", "%1B", "%00", "%E2%80%AE", "%C2%85"])
def test_a_control_character_in_the_link_is_refused(tmp_path, character):
    app = make(tmp_path)
    person = Participant(app, f"?PROLIFIC_PID=abc{character}def&lang=en")
    assert person.first.status_code == 400
    assert "exactly as you were given it" in person.first.get_data(as_text=True)
    json_answer = person.client.get(f"/admin/progress.json?x={character}")
    assert json_answer.status_code == 400 and json_answer.get_json()["kind"] == "invalid"
    dispose(app)


def test_formulas_in_the_link_are_exported_as_text_each_in_its_row(tmp_path):
    app = make(tmp_path, "min_watch_fraction = 0.0")  # answers at once
    hostile = ["=1+2", "+1+1", "-2+3", "@SUM(A1)", " =1+2", "\uff1d1+2", "\uff20x"]
    for pid in hostile:
        person = Participant(app, "?PROLIFIC_PID=" + pid.replace("+", "%2B").replace(" ", "%20"))
        person.enrol()
        person.finish(lambda clip: 4)
    text, counts = results_csv(survey_state(app).store)
    table = pd.read_csv(io.StringIO(text), comment="#", dtype=str)
    assert counts["rows"] == len(table) == 4 * len(hostile)  # 2 pieces x 2 conditions each
    assert sorted(set(table["prolific_pid"])) == sorted("'" + pid for pid in hostile)
    assert set(table["rating"]) == {"4"}  # no cell moved into another column
    dispose(app)


def test_deep_or_oversized_json_gets_one_sentence(tmp_path):
    app = make(tmp_path)
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    headers = {"X-CSRFToken": person.token, "Content-Type": "application/json"}
    for body in (
        "[" * 30_000 + "]" * 30_000,  # 60,000 characters: deeper than the parser's stack
        json.dumps({"position": position, "clip": clip, "rating": [[[[[4]]]]]}),
        "{" + '"a":' * 3 + "1" + "}" * 3,  # malformed
    ):
        answer = person.client.post("/rate", data=body, headers=headers)
        assert answer.status_code == 400, body[:40]
        message = answer.get_json()["error"]
        assert answer.get_json()["kind"] == "invalid" and message.count(".") == 1
    big = json.dumps({"position": position, "clip": clip, "rating": 4, "x": "a" * 70_000})
    answer = person.client.post("/rate", data=big, headers=headers)
    assert answer.status_code == 413 and answer.get_json()["kind"] == "too_large"
    # and the participant's answer still counts afterwards
    assert person.rate(position, clip, 4, response_ms=2000).status_code == 200
    dispose(app)
