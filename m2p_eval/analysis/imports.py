"""Ratings from other survey tools: other column names, text answers, the wide layout.

Google Forms, Qualtrics, jsPsych, PsychoJS and Gorilla export ratings in their own shapes. Before
``read_results`` checks a file, :func:`to_long` brings it to the long layout of
``participant_id, piece, condition, rating`` (one row a rating, every value a string, each row
keeping ``line``, its line in the file, for the error messages):

- ``--columns participant_id=subject,rating=response``: the file's names for our columns;
- Qualtrics' two extra header rows (question texts, then ``{"ImportId": ...}``) are dropped;
- ``--wide KEY.csv``: one row a participant and one column a clip; the key file's columns
  ``column, piece, condition`` say what each answer column is. The participant column is
  ``participant_id`` (or what ``--columns`` names), else the first of PARTICIPANT_NAMES found
  (case ignored), else each row is a participant of its own (``row-<line>``). Empty answers are
  clips not rated;
- text answers: the five answers in English and Japanese (:data:`RATING_LABELS`, the survey's
  Japanese texts; case, spacing and curly apostrophes ignored) and those of ``--labels FILE``
  (a CSV of ``text, value``, value 1 to 5, added to them; a text in both takes the file's
  value) are mapped to their rating.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from m2p_eval.errors import InputError

#: Columns taken as the participant's in a wide file, in this order (case ignored).
PARTICIPANT_NAMES = ("participant", "subject", "responseid", "response id", "email address")
OURS = ("participant_id", "piece", "condition", "rating")


@dataclass(frozen=True)
class ImportOptions:
    """How to read a file from another tool (all empty: the survey's own results.csv)."""

    columns: dict[str, str] = field(default_factory=dict)  # ours -> theirs
    labels: dict[str, int] = field(default_factory=dict)  # normalised text -> rating
    key: Path | None = None  # --wide KEY.csv
    pseudonym_key: Path | None = None  # --pseudonym-key FILE (m2p_eval.analysis.pseudonyms)

    @property
    def imported(self) -> bool:
        """Whether the file is another tool's (read with --columns, --wide or --labels)."""
        return bool(self.columns or self.labels or self.key is not None)


def normalised(text: str) -> str:
    """An answer's text as compared: no case, single spaces, straight apostrophes."""
    return " ".join(text.replace("\u200b", "").replace("\u2019", "'").casefold().split())


def default_labels() -> dict[str, int]:
    """The five answers in English (results.csv's ``rating_label``, and the survey's buttons)
    and in Japanese (the survey's buttons)."""
    from m2p_eval.study.schema import RATING_LABELS, default_texts

    labels = {normalised(text): value for value, text in RATING_LABELS.items()}
    for texts in default_texts().values():
        for value in RATING_LABELS:
            labels[normalised(texts[f"rating_{value}"])] = value
    return labels


def parse_columns(text: str | None) -> dict[str, str]:
    """``participant_id=subject,rating=response`` -> {"participant_id": "subject", ...}."""
    mapping: dict[str, str] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        ours, sep, theirs = item.partition("=")
        ours, theirs = ours.strip(), theirs.strip()
        if not sep or ours not in (*OURS, "left_condition", "right_condition") or not theirs:
            raise InputError(
                f"--columns {text!r}: expected OURS=THEIRS pairs, OURS one of "
                f"{', '.join(OURS)}, e.g. participant_id=subject,rating=response."
            )
        mapping[ours] = theirs
    return mapping


def read_labels(path: str | Path) -> dict[str, int]:
    """``--labels FILE``: a two-column CSV of an answer's text and its rating (1 to 5); a
    first row whose value is not a number is a header."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--labels {path} does not exist; expected a CSV of text,value.")
    rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8-sig"))))
    labels = {}
    for number, row in enumerate(rows, start=1):
        if not row or not any(cell.strip() for cell in row):
            continue
        if len(row) != 2:
            raise InputError(f"{path} line {number}: expected two columns, text and value.", path)
        text, value = row[0], row[1].strip()
        if number == 1 and not value.lstrip("-").isdigit():
            continue  # a header
        if value not in {"1", "2", "3", "4", "5"}:
            raise InputError(
                f"{path} line {number}: value {value!r} for {text!r}; expected 1 to 5.", path
            )
        labels[normalised(text)] = int(value)
    if not labels:
        raise InputError(f"{path} maps no answer; expected rows of text,value.", path)
    return labels


def shown_columns(frame: pd.DataFrame, most: int = 12) -> str:
    """The file's own columns for a message (not ``line``, which the reader adds), at most
    ``most`` of them and how many more."""
    names = [str(c) for c in frame.columns if c != "line"]
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def _drop_qualtrics_rows(frame: pd.DataFrame) -> pd.DataFrame:
    """Qualtrics puts the question texts and an ``{"ImportId": ...}`` row under the header."""
    for index in range(min(2, len(frame))):
        if frame.iloc[index].astype(str).str.startswith('{"ImportId"').any():
            return frame.iloc[index + 1 :]
    return frame


def _rename(frame: pd.DataFrame, columns: dict[str, str], path: Path) -> pd.DataFrame:
    missing = [theirs for theirs in columns.values() if theirs not in frame.columns]
    if missing:
        raise InputError(
            f"--columns names {', '.join(repr(m) for m in missing)}, which {path} does not "
            f"have (it has: {shown_columns(frame)}).",
            path,
        )
    # a column of ours that the mapping replaces (participant_id=subject where the file also
    # has a participant_id) gives way to the one named
    replaced = [
        ours for ours, theirs in columns.items() if ours in frame.columns and ours != theirs
    ]
    frame = frame.drop(columns=replaced)
    return frame.rename(columns={theirs: ours for ours, theirs in columns.items()})


def participant_column(frame: pd.DataFrame) -> str | None:
    """A wide file's participant column: the first of :data:`PARTICIPANT_NAMES` (case ignored)."""
    found = {c.casefold().strip(): c for c in frame.columns}
    return next((found[n] for n in PARTICIPANT_NAMES if n in found), None)


def used_columns(frame: pd.DataFrame, options: ImportOptions) -> set[str]:
    """The columns of ``frame`` (a file as read) that :func:`to_long` reads."""
    used = {c for c in frame.columns if c in (*OURS, "left_condition", "right_condition")}
    used |= set(options.columns.values())
    if options.key is not None and Path(options.key).is_file():
        key = pd.read_csv(options.key, dtype=str, keep_default_na=False, comment="#")
        used |= set(key.get("column", []))
        if "participant_id" not in options.columns:
            used.add(participant_column(frame) or "participant_id")
    return used


def _wide(frame: pd.DataFrame, key_path: Path, path: Path) -> pd.DataFrame:
    """One row a participant, one column a clip -> one row a rating (``answer_column`` naming
    the file's column it came from, for the messages)."""
    if not key_path.is_file():
        raise InputError(
            f"--wide {key_path} does not exist; expected a CSV of column,piece,condition."
        )
    key = pd.read_csv(key_path, dtype=str, keep_default_na=False, comment="#")
    needed = [c for c in ("column", "piece", "condition") if c not in key.columns]
    if needed:
        raise InputError(
            f"{key_path} lacks the column(s) {', '.join(needed)}; expected column, piece, "
            "condition (one row an answer column of the results file).",
            key_path,
        )
    absent = [c for c in key["column"] if c not in frame.columns]
    if absent:
        raise InputError(
            f"{key_path} names the column(s) {', '.join(repr(a) for a in absent[:4])}, which "
            f"{path} does not have.",
            key_path,
        )
    if "participant_id" not in frame.columns:
        name = participant_column(frame)
        ids = frame[name] if name else "row-" + frame["line"].astype(str)
        frame = frame.assign(participant_id=ids)
    rows = []
    for entry in key.itertuples(index=False):
        answers = frame[["participant_id", "line", entry.column]].rename(
            columns={entry.column: "rating"}
        )
        answers = answers[answers["rating"].str.strip() != ""]  # not answered: not rated
        rows.append(
            answers.assign(piece=entry.piece, condition=entry.condition, answer_column=entry.column)
        )
    return pd.concat(rows, ignore_index=True).sort_values(["line"], kind="stable")


def to_long(frame: pd.DataFrame, path: Path, options: ImportOptions) -> pd.DataFrame:
    """``frame`` (strings, with ``line``) in the long layout ``read_results`` checks."""
    frame = _drop_qualtrics_rows(frame)
    if options.columns:
        frame = _rename(frame, options.columns, path)
    if options.key is not None:
        frame = _wide(frame, Path(options.key), path)
    if "rating" in frame.columns:
        labels = {**default_labels(), **options.labels}  # the file's added, its values first
        text = frame["rating"].map(normalised)
        numeric = frame["rating"].str.strip().isin(["1", "2", "3", "4", "5"])
        mapped = text.map(labels)
        use = mapped.notna() & (~numeric | text.isin(list(options.labels)))
        frame = frame.assign(rating=frame["rating"].where(~use, mapped.astype("Int64").astype(str)))
    return frame.reset_index(drop=True)
