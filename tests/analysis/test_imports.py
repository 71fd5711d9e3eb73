"""Ratings from other survey tools give the same per-piece table as the same ratings in the
survey's own format: a Google Forms export (a timestamp, text answers, one row a participant),
a Qualtrics export (two extra header rows, wide) and a jsPsych CSV (one row a trial, its own
column names, 0-based button indices); and every mapping it cannot use is one sentence."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study.schema import RATING_LABELS

PIECES, PEOPLE = 6, 12
LABELS = {value: text.capitalize() for value, text in RATING_LABELS.items()}  # "Probably human"


def _ratings(seed: int = 2) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(PEOPLE):
        for k in range(PIECES):
            for condition, shift in (("human", 0.8), ("generated", -0.4)):
                rating = int(np.clip(round(3 + shift + rng.normal(0, 1)), 1, 5))
                rows.append((f"P{p + 1:02d}", f"piece{k + 1}", condition, rating))
    return pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])


def _per_piece(results, tmp_path, name, *options) -> pd.DataFrame:
    out = tmp_path / name
    assert main(["analyze", str(results), "-o", str(out), *options]) == 0
    return pd.read_csv(out / "per_piece.csv", comment="#")


def _key(tmp_path, columns: list[str]) -> str:
    """The key file: which piece and condition each answer column is."""
    cells = [(f"piece{k + 1}", c) for k in range(PIECES) for c in ("human", "generated")]
    key = pd.DataFrame(
        [
            (column, piece, condition)
            for column, (piece, condition) in zip(columns, cells, strict=True)
        ],
        columns=["column", "piece", "condition"],
    )
    path = tmp_path / "key.csv"
    key.to_csv(path, index=False)
    return str(path)


def _wide(frame: pd.DataFrame) -> pd.DataFrame:
    """One row a participant, the answers in key order."""
    frame = frame.assign(cell=frame["piece"] + "/" + frame["condition"])
    wide = frame.pivot(index="participant_id", columns="cell", values="rating")
    order = [f"piece{k + 1}/{c}" for k in range(PIECES) for c in ("human", "generated")]
    return wide[order]


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    """The ratings in the survey's own format and their per-piece table (analysed once)."""
    folder = tmp_path_factory.mktemp("native")
    frame = _ratings()
    path = folder / "native.csv"
    frame.to_csv(path, index=False)
    return frame, _per_piece(path, folder, "native")


@pytest.mark.slow  # two analyses of 144 answers
def test_a_google_forms_export(native, tmp_path):
    frame, expected = native
    frame = frame.copy()  # (the module's ratings, changed below)
    wide = _wide(frame).map(lambda r: LABELS[r])  # text answers, as Forms writes them
    questions = [
        f"Video {n + 1}: was this motion recorded or generated?" for n in range(wide.shape[1])
    ]
    wide.columns = questions
    wide.insert(0, "Email Address", [f"{p.lower()}@example.org" for p in wide.index])
    wide.insert(0, "Timestamp", "2026/12/16 10:00:00 AM GMT")
    wide.iloc[0, 2] = "  probably  HUMAN "  # case and spacing do not matter
    path = tmp_path / "forms.csv"
    wide.to_csv(path, index=False)
    frame.loc[
        (frame.participant_id == "P01") & (frame.piece == "piece1") & (frame.condition == "human"),
        "rating",
    ] = 4
    table = _per_piece(path, tmp_path, "forms", "--wide", _key(tmp_path, questions))
    truth = tmp_path / "truth.csv"
    frame.to_csv(truth, index=False)
    pd.testing.assert_frame_equal(table, _per_piece(truth, tmp_path, "truth"))
    assert len(table) == len(expected) == PIECES


def test_a_qualtrics_export(native, tmp_path):
    frame, expected = native
    wide = _wide(frame).astype(str)
    columns = [f"Q{n + 1}" for n in range(wide.shape[1])]
    wide.columns = columns
    wide.insert(0, "ResponseId", [f"R_{p}" for p in wide.index])
    wide.insert(0, "StartDate", "2026-12-16 10:00:00")
    texts = ["Start Date", "Response ID", *[f"Clip {n + 1}" for n in range(len(columns))]]
    ids = [json.dumps({"ImportId": c}) for c in ["startDate", "_recordId", *columns]]
    body = pd.concat([pd.DataFrame([texts, ids], columns=wide.columns), wide], ignore_index=True)
    path = tmp_path / "qualtrics.csv"
    body.to_csv(path, index=False)
    table = _per_piece(path, tmp_path, "qualtrics", "--wide", _key(tmp_path, columns))
    pd.testing.assert_frame_equal(table, expected)


def test_a_jspsych_csv(native, tmp_path):
    frame, expected = native
    trials = frame.rename(
        columns={"participant_id": "subject", "piece": "item", "condition": "cond"}
    )
    trials = trials.assign(
        response=trials["rating"] - 1,  # html-button-response: the button's index, 0-4
        rt=1234,
        trial_type="video-button-response",
        trial_index=np.arange(len(trials)),
        time_elapsed=np.arange(len(trials)) * 9000,
    ).drop(columns="rating")
    path = tmp_path / "jspsych.csv"
    trials.to_csv(path, index=False)
    labels = tmp_path / "buttons.csv"
    labels.write_text("text,value\n0,1\n1,2\n2,3\n3,4\n4,5\n")
    columns = "participant_id=subject,piece=item,condition=cond,rating=response"
    table = _per_piece(path, tmp_path, "jspsych", "--columns", columns, "--labels", str(labels))
    pd.testing.assert_frame_equal(table, expected)


def test_japanese_answers_are_understood(native, tmp_path):
    from m2p_eval.study.schema import default_texts

    frame, expected = native
    ja = default_texts()["ja"]
    path = tmp_path / "ja.csv"
    frame.assign(rating=[ja[f"rating_{r}"].replace("\u200b", "") for r in frame.rating]).to_csv(
        path, index=False
    )
    pd.testing.assert_frame_equal(_per_piece(path, tmp_path, "ja"), expected)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--columns", "rating"], "--columns 'rating': expected OURS=THEIRS pairs"),
        (["--columns", "score=response"], "expected OURS=THEIRS pairs, OURS one of"),
        (["--columns", "rating=answer"], "--columns names 'answer', which"),
        (["--labels", "missing.csv"], "--labels missing.csv does not exist"),
        (["--wide", "missing.csv"], "--wide missing.csv does not exist"),
        (["--labels", "LABELS"], "line 2: value '7' for 'Maybe'; expected 1 to 5"),
        (["--wide", "KEY"], "names the column(s) 'Video 9'"),
        (["--wide", "BADKEY"], "lacks the column(s) condition"),
    ],
)
def test_every_mapping_it_cannot_use_is_one_sentence(
    options, message, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "LABELS").write_text("text,value\nMaybe,7\n")
    (tmp_path / "KEY").write_text("column,piece,condition\nVideo 9,piece1,human\n")
    (tmp_path / "BADKEY").write_text("column,piece\nVideo 1,piece1\n")
    results = tmp_path / "r.csv"
    results.write_text("participant_id,Video 1,response\nP1,Clearly human,3\n")
    assert main(["analyze", str(results), "-o", str(tmp_path / "out"), *options]) == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error
    assert not (tmp_path / "out").exists()


def test_an_unknown_text_answer_names_its_line(tmp_path, capsys):
    results = tmp_path / "r.csv"
    results.write_text(
        "participant_id,piece,condition,rating\nP1,a,human,Probably human\nP1,a,generated,Meh\n"
    )
    assert main(["analyze", str(results), "-o", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "line(s) 3 ('Meh')" in error and "--labels FILE" in error


def test_an_unknown_answer_in_a_wide_file_names_its_cell(tmp_path, capsys):
    """In the wide layout a line holds many answers: the message names the cell's column and
    its own text, not the line's first answer."""
    key = tmp_path / "key.csv"
    key.write_text("column,piece,condition\nVideo 1,a,human\nVideo 2,a,generated\n")
    results = tmp_path / "r.csv"
    results.write_text(
        "participant,Video 1,Video 2\nP1,Probably human,4\nP2,4,Not sure\nP3,Meh,Meh\n"
    )
    argv = ["analyze", str(results), "--wide", str(key), "-o", str(tmp_path / "out")]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert (
        "line(s) 3 (column 'Video 2': 'Not sure'), 4 (column 'Video 1': 'Meh'), "
        "4 (column 'Video 2': 'Meh')"
    ) in error
    assert "'4'" not in error and not (tmp_path / "out").exists()


def test_a_labels_file_adds_to_the_default_answers(tmp_path):
    """--labels maps the texts it names and leaves the five default answers read: a file of
    default texts and one other gives the same table as the same ratings in numbers."""
    texts = {1: "Clearly generated", 2: "Probably generated", 3: "Meh", 4: "Probably human"}
    texts[5] = "Clearly human"
    frame = _ratings()
    numbers = tmp_path / "numbers.csv"
    frame.to_csv(numbers, index=False)
    worded = tmp_path / "worded.csv"
    frame.assign(rating=frame["rating"].map(texts)).to_csv(worded, index=False)
    labels = tmp_path / "labels.csv"
    labels.write_text("text,value\nMeh,3\n")
    expected = _per_piece(numbers, tmp_path, "numbers")
    pd.testing.assert_frame_equal(
        _per_piece(worded, tmp_path, "worded", "--labels", str(labels)), expected
    )


def test_a_missing_column_lists_only_the_files_columns(tmp_path, capsys):
    results = tmp_path / "r.csv"
    results.write_text("participant_id,piece,answer\nP1,a,3\n")
    assert main(["analyze", str(results), "-o", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "(found: participant_id, piece, answer)" in error
    assert "line" not in error.replace(str(results), "")


def test_a_column_mapped_onto_one_of_ours_replaces_it(tmp_path):
    """``--columns participant_id=subject`` where the file has a participant_id of its own:
    the one named is used."""
    frame = _ratings().rename(columns={"participant_id": "subject"})
    frame.insert(0, "participant_id", "same-for-everyone")
    path = tmp_path / "both.csv"
    frame.to_csv(path, index=False)
    table = _per_piece(path, tmp_path, "mapped", "--columns", "participant_id=subject")
    assert (table["n_pairs"] == PEOPLE).all()
