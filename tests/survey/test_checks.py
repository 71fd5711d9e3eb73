"""render's attention checks in the survey: one check a sequence, never first, shown in the
participant's language (the version follows a switch), scored, reported and excludable."""

from __future__ import annotations

import io
import re

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study import Workspace, read_manifest
from m2p_eval.survey.app import create_app
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.state import survey_state
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant


@pytest.mark.slow  # renders a study's checks
def test_checks_are_shown_in_the_participants_language_and_scored(tmp_path):
    study = tiny_survey_study(tmp_path, pieces=3, checks=1)
    rows = read_manifest(Workspace.of(study).manifest())
    versions = {r.language: r.stimulus_id for r in rows if r.kind == "check"}
    (item,) = {r.item for r in rows if r.kind == "check"}
    app = create_app(study, f"sqlite:///{tmp_path / 'c.db'}", admin_token="t", announce=False)
    config = survey_state(app).config
    assert config.n_trials == 1 + 6 + 1  # a practice, the stimuli, the check (once, not twice)
    answers = {}
    for who, rating_of_check in (("right", 2), ("also right", 2), ("wrong", 5)):
        person = Participant(app)
        person.enrol()
        seen = []
        while (current := person.trial()) is not None:
            position, clip = current
            if clip == item:
                page = person.client.get("/trial").get_data(as_text=True)
                assert f"/clips/{versions['en']}.mp4" in page  # the English instruction
                page = person.client.get("/trial?lang=ja").get_data(as_text=True)
                assert f"/clips/{versions['ja']}.mp4" in page  # switched: the Japanese one
                with person.client.get(f"/clips/{versions['ja']}.mp4") as served:
                    assert served.status_code == 200  # the version is served
                person.client.get("/trial?lang=en")
                rating = rating_of_check
            else:
                rating = 1 + (position + len(answers)) % 5
            assert person.rate(position, clip, rating).status_code == 200
            seen.append(clip)
        assert seen.index(item) >= 2  # after the practice and at least one stimulus
        answers[who] = person
    text, _ = results_csv(survey_state(app).store)
    table = pd.read_csv(io.StringIO(text), comment="#")
    assert item not in set(table.stimulus_id)  # checks are not analysed
    failed = table.groupby("participant_id").checks_failed.first().sort_values().tolist()
    assert failed == [0, 0, 1] and set(table.checks_total) == {1}
    results = tmp_path / "results.csv"  # (these test raters answer at once: no server timings)
    timings = ["server_watch_s", "response_ms", "consent_s", "instructions_s", "completion_s"]
    table.drop(columns=timings).to_csv(results, index=False)
    out = tmp_path / "a"
    argv = ["analyze", str(results), "-o", str(out), "--format", "md", "--exclude-failed-checks"]
    assert main(argv) == 0
    flags = pd.read_csv(out / "flags.csv", comment="#")
    assert any(re.search(r"failed 1 of 1 attention check", r) for r in flags.reasons)
    survey_state(app).store.engine.dispose()
