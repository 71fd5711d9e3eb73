"""`m2p-eval export`: results.csv from the survey's database, and its errors."""

from __future__ import annotations

import csv

import pandas as pd

from m2p_eval.cli import main
from m2p_eval.provenance import read_header
from m2p_eval.survey.app import create_app
from m2p_eval.survey.export import FIRST
from m2p_eval.survey.server import free_port
from m2p_eval.survey.state import survey_state
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant

TEXT_QUESTION = (
    '[[survey.questions]]\nid = "comments"\ntype = "text"\nrequired = false\nlabel = "Comments"\n'
    '[[survey.questions]]\nid = "age_group"\noptions = ["20s", "30s"]\n'
)


def _run_survey(study, db=None, complete=2, partial=1, comment="fine"):
    app = create_app(study, db, admin_token="t", announce=False)
    for k in range(complete + partial):
        person = Participant(app)
        person.client.post("/consent", data={"agree": "yes", "csrf_token": person.token})
        person.client.post(
            "/about", data={"csrf_token": person.token, "age_group": "20s", "comments": comment}
        )
        person.client.post("/instructions", data={"csrf_token": person.token})
        if k < complete:
            person.finish(rating_of=lambda clip: 2)
        else:
            person.rate(*person.trial(), 4)
            person.rate(*person.trial(), 4)  # the practice and one stimulus
    survey_state(app).store.engine.dispose()


def test_export_from_the_default_database(tmp_path, capsys):
    study = tiny_survey_study(tmp_path, pieces=2, survey=TEXT_QUESTION)
    _run_survey(study, comment='=HYPERLINK("x"), "quoted", 日本語')
    out = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    frame = pd.read_csv(out, comment="#")
    assert list(frame.columns[: len(FIRST)]) == list(FIRST)
    assert list(frame.columns[len(FIRST)]) and frame.columns[len(FIRST)] == "comments"
    assert len(frame) == 2 * 4 + 1 and frame.participant_id.nunique() == 3
    assert set(frame.rating) == {2, 4} and set(frame.condition) == {"human", "generated"}
    assert frame.comments.iloc[0] == '\'=HYPERLINK("x"), "quoted", 日本語'  # no formula
    assert (frame.groupby("participant_id").completed.first() == "yes").sum() == 2
    provenance = read_header(out)  # the one reader of the "# key: value" lines
    assert provenance["made_by"].endswith(" export") and provenance["study"] == "tiny (seed 7)"
    assert provenance["ratings"].startswith("9 from 3 participant(s), 2 completed")
    head = out.read_text().splitlines()[:4]
    assert head[0].startswith("# made_by: m2p-eval") and "practice trials left out" in head[2]
    assert main(["export", str(study), "-o", str(out), "--completed-only"]) == 0
    with out.open() as stream:
        rows = list(csv.DictReader(line for line in stream if not line.startswith("#")))
    assert len(rows) == 8 and {r["completed"] for r in rows} == {"yes"}


def test_export_from_postgresql(tmp_path, postgres_url, capsys):
    import psycopg
    import sqlalchemy as sa

    url = sa.engine.make_url(postgres_url)
    with psycopg.connect(
        host=url.host, port=url.port, user="postgres", dbname="postgres", autocommit=True
    ) as conn:
        conn.execute("CREATE DATABASE export_test")
    db = url.set(database="export_test").render_as_string(hide_password=False)
    study = tiny_survey_study(tmp_path, pieces=2, survey=TEXT_QUESTION)
    _run_survey(study, db, complete=1, partial=0)
    out = tmp_path / "results.csv"
    assert main(["export", "--db", db, "-o", str(out)]) == 0
    frame = pd.read_csv(out, comment="#")
    assert len(frame) == 4 and frame.stimulus_id.is_unique


def test_export_errors_are_one_sentence_and_write_nothing(tmp_path, capsys):
    study = tiny_survey_study(tmp_path, pieces=2)
    out = tmp_path / "results.csv"
    cases = [
        (["export", "-o", str(out)], "give the study file or --db URL"),
        (["export", str(study), "-o", str(out)], "no one has taken the survey yet"),
        (
            ["export", "--db", f"sqlite:///{tmp_path / 'none.sqlite'}", "-o", str(out)],
            "none.sqlite does not exist",
        ),
        (
            ["export", "--db", "mysql+nosuchdriver://x/y", "-o", str(out)],
            "is not a database URL SQLAlchemy can open",
        ),
        (
            [
                "export",
                "--db",
                f"postgresql+psycopg://nobody:secret@127.0.0.1:{free_port()}/x",
                "-o",
                str(out),
            ],
            "cannot use the database postgresql+psycopg://nobody:***@127.0.0.1",
        ),
    ]
    (tmp_path / "other.sqlite").write_bytes(b"")
    cases.append(
        (
            ["export", "--db", f"sqlite:///{tmp_path / 'other.sqlite'}", "-o", str(out)],
            "holds no survey",
        )
    )
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1, (argv, err)
        assert "secret" not in err
        assert not out.exists()


def test_every_column_of_results_csv_is_documented():
    """docs/formats.md's table of results.csv names every column the export writes."""
    from pathlib import Path

    from m2p_eval.survey.export import LAST, SIDES

    docs = (Path(__file__).parents[2] / "docs" / "formats.md").read_text(encoding="utf-8")
    missing = [c for c in (*FIRST, *LAST, *SIDES) if f"`{c}`" not in docs]
    assert missing == []
