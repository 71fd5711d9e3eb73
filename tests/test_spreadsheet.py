"""The one formula guard of every CSV the project writes: read back by the csv module, pandas
and a spreadsheet's rule (a cell starting with = + - @ is a formula), every hostile cell stays
text in its own row."""

from __future__ import annotations

import csv
import doctest
import io
import unicodedata

import pandas as pd
import pytest

import m2p_eval.spreadsheet
from m2p_eval.spreadsheet import FORMULA_STARTS, spreadsheet_frame, spreadsheet_text

HOSTILE = [
    "=1+2",
    "+1+2",
    "-1+2",
    "@SUM(A1)",
    "\t=1+2",
    "\r=1+2",
    " =1+2",
    "\u3000=1+2",  # an ideographic space
    "\uff1d1+2",  # full-width =
    "\uff0b1+2",
    "\uff0d1+2",
    "\uff20SUM(A1)",
    "x\r=1+2",  # a carriage return inside: a new row for some readers
    "a\x1b[31mred",
    "\u202eevil",  # a right-to-left override
]


def _is_formula(cell: str) -> bool:
    return cell[:1] in FORMULA_STARTS | set("\t\r") and len(cell) > 1


@pytest.mark.parametrize("value", HOSTILE)
def test_a_hostile_cell_is_text_in_its_own_row(value):
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["id", "value", "after"])
    writer.writerow(["P01", spreadsheet_text(value), "end"])
    text = buffer.getvalue()
    rows = list(csv.reader(io.StringIO(text)))
    assert len(rows) == 2 and rows[1][0] == "P01" and rows[1][2] == "end"
    frame = pd.read_csv(io.StringIO(text), dtype=str)
    assert len(frame) == 1 and frame.loc[0, "after"] == "end"
    cell = frame.loc[0, "value"]
    assert not _is_formula(cell), cell
    # control and format characters escaped, visible
    assert not any(unicodedata.category(ch) in ("Cc", "Cf") for ch in cell)


def test_numbers_and_plain_text_are_left_as_they_are():
    for value in ("-3.5", "+2", "1e-3", "P01", "clearly human", "-", "日本語", "a\nb"):
        assert spreadsheet_text(value) == value
    assert spreadsheet_text(None) == ""


def test_a_table_keeps_its_numbers_and_guards_its_text():
    table = pd.DataFrame({"participant_id": ["=cmd|' /C calc'!A0", "P02"], "p": [-0.5, 0.25]})
    guarded = spreadsheet_frame(table)
    assert guarded["participant_id"].tolist() == ["'=cmd|' /C calc'!A0", "P02"]
    assert guarded["p"].tolist() == [-0.5, 0.25] and guarded["p"].dtype == float
    assert table["participant_id"][0].startswith("=")  # the caller's table is not changed


def test_the_docstring_example_runs():
    failures, tried = doctest.testmod(m2p_eval.spreadsheet)
    assert tried >= 1 and failures == 0
