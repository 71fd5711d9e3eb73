"""The side-by-side designs in the survey: each pair once a participant in one arrangement
(left/right at random, both used), the design's question and answers on the trial page, and an
export that says what each half showed, which ``analyze`` reads."""

from __future__ import annotations

import io
from collections import Counter

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.survey.app import create_app
from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.state import survey_state
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant

CONDITIONS = ("human", "beats", "nobeats")


def _run(study, people: int, rating_of) -> tuple[object, pd.DataFrame]:
    app = create_app(study, "sqlite://", admin_token="t", announce=False)
    for _ in range(people):
        person = Participant(app)
        person.enrol()
        person.finish(rating_of)
    text, _ = results_csv(survey_state(app).store)
    return app, pd.read_csv(io.StringIO(text), comment="#", keep_default_na=False)


@pytest.mark.slow  # a study rendered for each design
@pytest.mark.parametrize("design", ["preference", "appropriateness"])
def test_each_pair_once_in_one_arrangement_and_the_page_asks_the_design_question(tmp_path, design):
    study = tiny_survey_study(
        tmp_path, pieces=3, conditions=CONDITIONS, design=design, survey="sound_check = false\n"
    )
    config = read_survey_config(study)
    # preference: 3 pieces x 3 pairs; appropriateness: 3 pieces x 3 conditions; each twice
    assert len(config.of_kind("trial")) == 18 and len(config.cells) == 9
    assert config.n_stimuli == 9
    app, table = _run(study, 12, lambda clip: 1 + int(clip, 16) % 5)
    assert len(table) == 12 * 9
    for _, answers in table.groupby("participant_id"):
        cells = Counter(
            (row.piece, " vs ".join(sorted((row.left_condition, row.right_condition))))
            if design == "preference"
            else (row.piece, row.condition)
            for row in answers.itertuples()
        )
        assert len(cells) == 9 and set(cells.values()) == {1}  # every pair once
    assert table["stimulus_id"].nunique() == 18  # both arrangements of every pair were given
    if design == "preference":
        assert (table["left_condition"] != table["right_condition"]).all()
        assert (table["matched_side"] == "").all()
    else:
        assert (table["left_condition"] == table["right_condition"]).all()
        assert set(table["matched_side"]) == {"left", "right"}
        matched = table["matched_side"] == "left"
        assert (table.loc[matched, "left_source"] == table.loc[matched, "piece"]).all()
        assert (table.loc[~matched, "right_source"] == table.loc[~matched, "piece"]).all()
    assert set(table["rating_label"]) <= {
        "left clearly",
        "left probably",
        "no preference",
        "right probably",
        "right clearly",
    }
    view = app.test_client().get("/admin/progress.json", headers={"Authorization": "Bearer t"})
    votes = view.get_json()["votes"]
    expected_cells = (
        ["beats vs human", "beats vs nobeats", "human vs nobeats"]
        if design == "preference"
        else ["human", "beats", "nobeats"]
    )
    assert sorted(votes["conditions"]) == sorted(expected_cells)
    assert {c["given"] for row in votes["rows"] for c in row["cells"]} == {12}  # every pair, all
    assert view.get_json()["pairs"] == []
    person = Participant(app)
    person.enrol()
    page = person.client.get("/trial").get_data(as_text=True)
    question = {
        "preference": "Which of the two motions looks more like a real pianist",
        "appropriateness": "Which of the two motions fits the music better?",
    }[design]
    assert question in page and 'class="frame side-by-side"' in page
    assert "Left, clearly" in page and "No preference" in page and "Right, clearly" in page
    assert "Clearly generated" not in page
    from m2p_eval.study import read_study

    texts = read_study(study).survey.texts
    assert "two stick figures side by side" in texts["en"]["instructions_body"]
    assert (
        "左右に並び" in texts["ja"]["instructions_body"] and texts["ja"]["rating_5"] == "明らかに右"
    )


@pytest.mark.slow  # a survey taken, exported and analysed
def test_a_preference_export_is_analysed_as_a_preference_study(tmp_path, capsys):
    """Simulated raters who prefer the recorded motion, then the model with beats: the
    strengths come out in that order."""
    study = tiny_survey_study(
        tmp_path,
        pieces=3,
        conditions=CONDITIONS,
        design="preference",
        survey="sound_check = false\n",
    )
    config = read_survey_config(study)
    rank = {"human": 2, "beats": 1, "nobeats": 0}

    def rating_of(clip_id: str) -> int:
        clip = config.clips[clip_id]
        if clip.kind != "trial":
            return 3
        lead = rank[clip.condition] - rank[clip.right_condition]
        return 1 if lead > 0 else 5  # the better one, clearly

    _, table = _run(study, 10, rating_of)
    results = tmp_path / "results.csv"
    results.write_text(table.to_csv(index=False))
    assert main(["analyze", str(results), "-o", str(tmp_path / "out")]) == 0
    assert "Bradley-Terry ranks them human > beats > nobeats" in capsys.readouterr().out
