"""Reading a survey's results.csv for the analysis, and checking it row by row.

Only ``participant_id, piece, condition, rating`` are required; the other columns of the survey's
export (``stimulus_id``, ``response_ms``, ``watched_s``, ``checks_failed``, ...) are used when
present. Leading lines starting with ``#`` (what made the file) are skipped. Every problem is an
InputError naming the file and the rows or values at fault.
"""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np
import pandas as pd

from m2p_eval.analysis.imports import ImportOptions, shown_columns, to_long, used_columns
from m2p_eval.analysis.pseudonyms import anonymised, column_warnings, without_addresses
from m2p_eval.errors import InputError
from m2p_eval.provenance import strip_header
from m2p_eval.study.ids import CONDITIONS

REQUIRED = ("participant_id", "piece", "condition", "rating")
#: A side-by-side design's answers: rating 1 = left clearly ... 5 = right clearly.
PAIR_REQUIRED = ("participant_id", "piece", "left_condition", "right_condition", "rating")


def _rows(numbers: list[int], limit: int = 8) -> str:
    shown = ", ".join(str(n) for n in numbers[:limit])
    return shown + (f" and {len(numbers) - limit} more" if len(numbers) > limit else "")


def parse_condition_map(text: str | None) -> dict[str, str]:
    """``real=human,model=generated`` -> {"real": "human", "model": "generated"}."""
    mapping: dict[str, str] = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        source, sep, target = item.partition("=")
        if not sep or target.strip() not in CONDITIONS or not source.strip():
            raise InputError(
                f"--condition-map {text!r}: expected NAME=human or NAME=generated, comma-separated."
            )
        mapping[source.strip()] = target.strip()
    return mapping


def read_results(
    path: str | Path,
    condition_map: dict[str, str] | None = None,
    keep: str | None = None,
    options: ImportOptions | None = None,
) -> tuple[pd.DataFrame, dict[str, object]]:
    """The ratings of ``path`` as a table, and facts about the file (its hash, rows dropped).

    ``keep`` (``first`` or ``last``) says which of a participant's duplicate ratings of one clip
    to keep; without it, duplicates are refused. ``options``: how to read another tool's
    export (:mod:`m2p_eval.analysis.imports`).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path} does not exist; expected the survey's results.csv.")
    return parse_results(path.read_bytes(), path, condition_map, keep, options)


def parse_results(
    raw: bytes,
    path: Path,
    condition_map: dict[str, str] | None = None,
    keep: str | None = None,
    options: ImportOptions | None = None,
) -> tuple[pd.DataFrame, dict[str, object]]:
    """:func:`read_results` of a file's bytes (``path`` names it in messages and facts)."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{path} is not UTF-8 text; expected a CSV file.", path) from None
    _, body = strip_header(text)
    header = text[: len(text) - len(body)].splitlines()  # the "# ..." lines, as written
    skipped = len(header)
    if not body.strip():
        raise InputError(f"{path} is empty; expected a header and one row per rating.", path)
    try:
        frame = pd.read_csv(io.StringIO(body), dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as error:
        raise InputError(
            f"{path} is not a readable CSV ({' '.join(str(error).split())}).", path
        ) from None
    frame["line"] = np.arange(len(frame)) + skipped + 2  # the file's line numbers
    options = options or ImportOptions()
    read = frame
    frame = to_long(frame, path, options)
    checked, facts = _checked(frame, path, raw, header, condition_map, keep)
    checked, key_file = anonymised(checked, options.imported, options.pseudonym_key, path)
    # another tool's columns that no output gets, but whose holder should know they are there
    facts["warnings"] = column_warnings(read, used_columns(read, options), path) if key_file else []
    facts["pseudonym_key"] = None if key_file is None else str(key_file)
    return checked, facts


def _checked(
    frame: pd.DataFrame,
    path: Path,
    raw: bytes,
    header: list[str],
    condition_map: dict[str, str] | None,
    keep: str | None,
) -> tuple[pd.DataFrame, dict[str, object]]:
    """The long-layout ``frame``'s checks: the required columns, the ratings, the design's."""
    sides = "left_condition" in frame.columns  # a side-by-side design (preference, appropriateness)
    if sides:
        frame = frame.assign(condition=frame.get("condition", frame["left_condition"]))
        missing = [c for c in PAIR_REQUIRED if c not in frame.columns]
        if missing:
            raise InputError(
                f"{path} has left_condition (a side-by-side design) but lacks the column(s) "
                f"{', '.join(missing)}; required are {', '.join(PAIR_REQUIRED)}.",
                path,
            )
    missing = [c for c in REQUIRED if c not in frame.columns]
    if missing:
        raise InputError(
            f"{path} lacks the column(s) {', '.join(missing)}; required are "
            f"{', '.join(REQUIRED)} (found: {shown_columns(frame)}).",
            path,
        )
    if frame.empty:
        raise InputError(f"{path} has a header but no ratings.", path)
    frame = _checked_ratings(frame.copy(), path, condition_map)
    if sides:
        return _pair_results(frame, path, raw, header, keep)
    return _one_clip_results(frame, path, raw, header, keep)


def _checked_ratings(
    frame: pd.DataFrame, path: Path, condition_map: dict[str, str] | None
) -> pd.DataFrame:
    """Every row names its participant and piece and rates 1-5; conditions renamed."""
    for column in ("participant_id", "piece"):
        blank = frame.loc[frame[column].str.strip() == "", "line"].tolist()
        if blank:
            raise InputError(f"{path}: {column} is empty on line(s) {_rows(blank)}.", path)
    ratings = pd.to_numeric(frame["rating"].str.strip(), errors="coerce")
    bad = frame.loc[~ratings.isin([1, 2, 3, 4, 5])]
    if len(bad):
        raise InputError(
            f"{path}: rating must be a whole number from 1 to 5 or one of the five answers' "
            f"texts; {_bad_cells(bad)} (map other texts with --labels FILE).",
            path,
        )
    frame = frame.drop(columns=["answer_column"], errors="ignore")
    frame["rating"] = ratings.astype(int)
    mapping = dict(condition_map or {})
    frame["condition"] = frame["condition"].str.strip().map(lambda c: mapping.get(c, c))
    return frame


def _bad_cells(bad: pd.DataFrame, most: int = 8) -> str:
    """The first ``most`` refused answers as the file has them: line and value, and the column
    in a wide file (whose line holds many answers)."""
    wide = "answer_column" in bad.columns
    cells = [
        f"{row.line} (column {row.answer_column!r}: {row.rating!r})"
        if wide
        else f"{row.line} ({row.rating!r})"
        for row in bad.head(most).itertuples()
    ]
    more = f" and {len(bad) - most} more" if len(bad) > most else ""
    return "line(s) " + ", ".join(cells) + more


def _one_clip_results(
    frame: pd.DataFrame, path: Path, raw: bytes, header: list[str], keep: str | None
) -> tuple[pd.DataFrame, dict[str, object]]:
    """The checks of ratings of one clip at a time (one condition, the paper's two, or several
    systems), duplicates kept as ``keep`` says or refused."""
    key = ["participant_id", "piece", "condition"]

    def said(repeated: pd.DataFrame) -> str:
        groups = repeated.groupby(key)["line"].apply(list)
        (participant, piece, condition), first = groups.index[0], groups.iloc[0]
        return (
            f"{len(groups)} participant(s) rated one clip more than once (first: participant "
            f"{participant}, piece {piece}, {condition}, lines {_rows(first)})"
        )

    frame, dropped = _without_repeats(frame, key, keep, path, said)
    return _finished(frame, path, raw, header, dropped)


def _without_repeats(
    frame: pd.DataFrame, key: list[str], keep: str | None, path: Path, said
) -> tuple[pd.DataFrame, int]:
    """The ratings with one row per ``key`` (``keep``: first or last) and how many were dropped;
    without ``keep``, an InputError saying ``said(repeated rows)`` and how to choose."""
    duplicated = frame.duplicated(key, keep=False)
    if not duplicated.any():
        return frame, 0
    if keep not in ("first", "last"):
        raise InputError(
            f"{path}: {said(frame[duplicated])}; say which to keep with --keep first or "
            "--keep last.",
            path,
        )
    kept = frame.drop_duplicates(key, keep=keep)
    return kept, len(frame) - len(kept)


def _pair_results(
    frame: pd.DataFrame, path: Path, raw: bytes, header: list[str], keep: str | None
) -> tuple[pd.DataFrame, dict[str, object]]:
    """The checks of a side-by-side design's answers: both sides named; for appropriateness
    (a ``matched_side`` column with values) which side was matched, left or right."""
    for column in ("left_condition", "right_condition"):
        frame[column] = frame[column].str.strip()
        blank = frame.loc[frame[column] == "", "line"].tolist()
        if blank:
            raise InputError(f"{path}: {column} is empty on line(s) {_rows(blank)}.", path)
    if "matched_side" in frame.columns and (frame["matched_side"].str.strip() != "").any():
        frame["matched_side"] = frame["matched_side"].str.strip()
        bad = frame.loc[~frame["matched_side"].isin(["left", "right"]), "line"].tolist()
        if bad:
            raise InputError(
                f"{path}: matched_side must be left or right; line(s) {_rows(bad)}.", path
            )
    else:
        frame = frame.drop(columns=["matched_side"], errors="ignore")
        same = frame.loc[frame["left_condition"] == frame["right_condition"], "line"].tolist()
        if same:
            raise InputError(
                f"{path}: line(s) {_rows(same)} compare a condition with itself; expected two "
                "conditions side by side (or a matched_side column: an appropriateness study).",
                path,
            )
    key = ["participant_id", "piece", "left_condition", "right_condition"]
    if "matched_side" in frame.columns:
        key.append("matched_side")

    def said(repeated: pd.DataFrame) -> str:
        return f"a participant answered one pair more than once (lines {_rows(repeated.line.tolist())})"

    frame, dropped = _without_repeats(frame, key, keep, path, said)
    return _finished(frame, path, raw, header, dropped)


def _finished(
    frame: pd.DataFrame, path: Path, raw: bytes, header: list[str], dropped: int
) -> tuple[pd.DataFrame, dict[str, object]]:
    """The checked ratings with their numeric extra columns, and the facts about the file."""
    for column in ("response_ms", "watched_s", "checks_failed", "checks_total", "trial_index"):
        if column in frame.columns:
            frame[column] = pd.to_numeric(frame[column], errors="coerce")
    facts = {
        "path": str(path),
        "sha256": hashlib.sha256(raw).hexdigest(),
        "rows": int(len(frame) + dropped),
        "duplicates_dropped": dropped,
        "provenance": [without_addresses(line.strip()[1:].strip()) for line in header],
    }
    return frame.reset_index(drop=True), facts
