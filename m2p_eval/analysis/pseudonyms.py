"""Raters kept anonymous: an imported file's participant ids become keyed pseudonyms.

Another tool's export names its participants by what it has: an e-mail address (Google Forms'
``Email Address``), a panel id, a name. Before anything is checked or written, the participant
column of such a file (read with ``--columns``, ``--wide`` or ``--labels``, or whose ids are
e-mail addresses or Prolific ids) is replaced by ``rater-`` and the first 12 hex digits of
HMAC-SHA256(key, id); e-mail addresses in the file's ``#`` lines become ``[address]``.
A rater keeps one pseudonym in every run with the same key, and without the key nobody can test
a guessed address against a report. The key is 32 random bytes, in hex, in the file that
``--pseudonym-key`` names, else in ``.m2p-pseudonym-key`` beside the ratings (made on first
use, readable by its owner only: keep it with the ratings, out of version control, never with
the report); a DataFrame of ratings has no folder, so it needs its key named.

Columns the analysis does not read but which hold e-mail addresses or free text get a warning
naming them; none of them reaches an output (the analysis keeps only the columns it uses).
"""

from __future__ import annotations

import os
import re
import secrets
from pathlib import Path

import pandas as pd

from m2p_eval.errors import InputError
from m2p_eval.study.ids import keyed_id

#: The key file made beside a ratings file when no ``--pseudonym-key`` is given.
KEY_FILE = ".m2p-pseudonym-key"
PREFIX = "rater-"
#: An e-mail address in any spelling people export: ``@``, full-width ``＠``, ``%40``, ``(at)``,
#: ``[at]``, any domain (``localhost``, ``例え.テスト``, ``[192.168.0.1]``): something on both sides.
EMAIL = re.compile(r"[^\s,;<>\"']+?(?:@|＠|%40|\(at\)|\[at\])[^\s,;<>\"']+", re.IGNORECASE)
#: A Prolific participant id: 24 hexadecimal digits.
PROLIFIC_ID = re.compile(r"[0-9a-fA-F]{24}")
#: The survey's own columns (its export): none of them is free text.
KNOWN = frozenset(
    [
        "participant_id",
        "piece",
        "condition",
        "rating",
        "rating_label",
        "stimulus_id",
        "left_condition",
        "right_condition",
        "matched_side",
        "response_ms",
        "watched_s",
        "checks_failed",
        "checks_total",
        "trial_index",
        "line",
        "prolific_pid",
        "completed",
    ]
)


def holds_emails(values: pd.Series) -> bool:
    """Whether any value of ``values`` (strings) holds an e-mail address."""
    return bool(values.astype(str).str.contains(EMAIL).any())


def identifies_people(values: pd.Series) -> bool:
    """Whether participant ids say who someone is: an e-mail address or a Prolific id."""
    text = values.astype(str).str.strip()
    return holds_emails(text) or bool(text.str.fullmatch(PROLIFIC_ID).any())


def without_addresses(line: str) -> str:
    """``line`` with every e-mail address replaced by ``[address]`` (a file's ``#`` lines)."""
    return EMAIL.sub("[address]", line)


def _wordy(text: str) -> bool:
    """Words rather than a code, a number or a time: 12 letters or more (any script), three
    times as many as digits ("2026/12/16 10:00:00 AM GMT" is not; "felt stiff to me" is)."""
    letters = sum(c.isalpha() for c in text)
    return letters >= 12 and letters >= 3 * sum(c.isdigit() for c in text)


def is_free_text(values: pd.Series) -> bool:
    """Whether ``values`` read as people's own words: mostly wordy (:func:`_wordy`), and
    nearly all different (a comment box, not answers from a list)."""
    said = values.astype(str).str.strip()
    said = said[said != ""]
    if len(said) < 3:
        return bool(len(said)) and bool(said.map(_wordy).all()) and said.str.len().min() >= 20
    return bool(said.map(_wordy).mean() >= 0.5 and said.nunique() >= 0.8 * len(said))


def pseudonym(key: bytes, participant: str) -> str:
    """``rater-`` and the first 12 hex digits of HMAC-SHA256(``key``, ``participant``): the
    id exactly as the file spells it, so that two ids stay two raters."""
    return PREFIX + keyed_id(key, participant)


def read_key(path: Path) -> bytes:
    """The key in ``path`` (hex); a new random one written there (mode 0600) if it is absent."""
    if not path.exists():
        try:
            descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except OSError as error:
            raise InputError(
                f"cannot write the pseudonym key {path} ({error.strerror}); give one with "
                "--pseudonym-key FILE."
            ) from None
        with os.fdopen(descriptor, "w") as handle:
            handle.write(secrets.token_hex(32) + "\n")
    text = path.read_text(encoding="utf-8").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) < 16:
        raise InputError(f"{path}: expected a pseudonym key of at least 32 hex digits.", path)
    return key


def column_warnings(raw: pd.DataFrame, used: set[str], path: Path) -> list[str]:
    """A warning for each column of ``raw`` (the file as read) that the analysis does not use
    and that holds e-mail addresses or free text."""
    said = []
    for column in raw.columns:
        if column in used or column in KNOWN:
            continue
        if holds_emails(raw[column]):
            said.append(f"{path}: column {column!r} holds e-mail addresses; no output gets it.")
        elif is_free_text(raw[column]):
            said.append(f"{path}: column {column!r} holds free text; no output gets it.")
    return said


def anonymised(
    frame: pd.DataFrame, imported: bool, key_file: Path | None, beside: Path
) -> tuple[pd.DataFrame, Path | None]:
    """``frame`` with keyed pseudonyms for its participant ids if it was ``imported`` or its ids
    hold e-mail addresses, and the key file used (None: ids kept). ``beside``: the ratings file,
    whose folder holds the default key file."""
    if "participant_id" not in frame.columns:
        return frame, None
    if not (imported or identifies_people(frame["participant_id"])):
        return frame, None
    if key_file is None and beside.name.startswith("<"):  # a DataFrame: no folder of its own
        raise InputError(
            "these ratings' participant ids need keyed pseudonyms (another tool's ratings, or "
            "ids that are e-mail addresses or Prolific ids); give the key's file: "
            "Reading(pseudonym_key=PATH), made there if absent."
        )
    path = Path(key_file) if key_file else beside.parent / KEY_FILE
    key = read_key(path)
    named = {each: pseudonym(key, each) for each in frame["participant_id"].unique()}
    return frame.assign(participant_id=frame["participant_id"].map(named)), path
