"""``results.csv``: one row per rating of a study clip, in the column order of ``docs/formats.md``.

Practice trials are left out; attention checks are summarised per participant
(``checks_total``, ``checks_failed``) on each of their rows. Leading lines starting with ``#`` say
what made the file (read it with ``pandas.read_csv(path, comment="#")`` or skip those lines).
"""

from __future__ import annotations

import csv
import io
import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from m2p_eval.files import write_atomically
from m2p_eval.provenance import header_text, made_by
from m2p_eval.spreadsheet import spreadsheet_text
from m2p_eval.study import RATING_LABELS
from m2p_eval.study.manifest import matched_side
from m2p_eval.study.schema import SIDE_LABELS
from m2p_eval.survey.storage import Store, check_passed, seconds_between

#: Side-by-side designs: after ``condition`` (there the left half's), what each half showed.
SIDES = ("left_condition", "right_condition", "left_source", "right_source", "matched_side")
#: The documented columns first (``docs/formats.md``), then the rest; answers to other questions follow ``language``.
FIRST = (
    "participant_id",
    "stimulus_id",
    "piece",
    "condition",
    "rating",
    "rating_label",
    "trial_index",
    "presented_at",
    "rated_at",
    "response_ms",
    "plays",
    "watched_s",
    "age_group",
    "instrument_experience",
    "piano_experience",
    "language",
)
LAST = (
    "clip_s",
    "replays_allowed",
    "page_loads",
    "reloads",
    "clip_downloads",
    "clip_first_requested_at",
    "clip_plain_requests",
    "server_watch_s",
    "early_ratings",
    "break_before_s",
    "performer",
    "take",
    "sequence_position",
    "stalls",
    "play_error",
    "completed",
    "started_at",
    "completed_at",
    "checks_total",
    "checks_failed",
    "clips_reported",
    "pauses_s",
    "consent_s",
    "instructions_s",
    "reading_words",
    "completion_s",
    "clips_answered",
    "clips_answered_s",
    "prolific_pid",
    "study_id",
    "session_id",
    "user_agent",
)


@dataclass
class _Facts:
    """What each row of a participant repeats, gathered once from the store."""

    about: dict[str, dict[str, str]]  # each participant's answers, parsed once
    questions: list[str]  # questions beyond the documented ones, in first-seen order
    checks: dict[str, list[bool]]  # each attention check: passed?
    reported: dict[str, int]  # "the video does not play" reports
    paused: dict[tuple[str, int], float]  # seconds of the pause before (participant, position)
    paused_total: dict[str, float]  # seconds of all of a participant's pauses
    answered: dict[str, tuple[int, float]]  # clips answered, practice and checks included; seconds
    reading_words: dict[str, int]  # words of the consent and instructions, per language


def _facts(store: Store, rows: list) -> _Facts:
    paused = store.break_seconds()
    paused_total: dict[str, float] = defaultdict(float)
    for (participant, _position), seconds in paused.items():
        paused_total[participant] += seconds
    checks: dict[str, list[bool]] = defaultdict(list)
    reported: dict[str, int] = defaultdict(int)
    for report in store.report_rows():
        reported[report.participant_id] += 1
        if report.kind == "check":  # reporting cannot skip a check: it counts as failed
            checks[report.participant_id].append(False)
    about: dict[str, dict[str, str]] = {}
    questions: list[str] = []
    for row in rows:
        if row.kind == "check":
            checks[row.participant_id].append(check_passed(row.rating, row.check_answers))
        if row.participant_id not in about:
            about[row.participant_id] = json.loads(row.about or "{}")
            for key in about[row.participant_id]:
                if key not in FIRST and key not in LAST and key not in questions:
                    questions.append(key)
    words = json.loads(store.read_setting("reading_words") or "{}")
    answered = store.answered_clips()
    return _Facts(about, questions, checks, reported, paused, paused_total, answered, words)


def _columns(questions: list[str], side_by_side: bool) -> list[str]:
    columns = list(FIRST) + questions + list(LAST)
    if side_by_side:
        at = columns.index("condition") + 1
        columns[at:at] = SIDES
    return columns


def _record(
    row, trial_index: int, facts: _Facts, labels: dict, replays: str, side_by_side: bool
) -> dict[str, object]:
    """The row of results.csv of one rating."""
    outcome = facts.checks.get(row.participant_id, [])
    record = {
        "participant_id": row.participant_id,
        "stimulus_id": row.clip_id,
        "piece": row.piece,
        "condition": row.condition,
        "rating": row.rating,
        "rating_label": labels[row.rating],
        "trial_index": trial_index,
        "presented_at": row.presented_at or "",
        "rated_at": row.rated_at,
        "response_ms": "" if row.response_ms is None else row.response_ms,
        "plays": row.plays,
        "watched_s": "" if row.watched_s is None else f"{row.watched_s:.3f}",
        "language": row.language,
        "clip_s": f"{row.clip_s:.3f}" if row.clip_s else "",
        "replays_allowed": replays,
        "page_loads": row.page_loads,
        "reloads": row.reloads,
        "clip_downloads": row.clip_downloads,
        "clip_first_requested_at": row.clip_first_requested_at or "",
        "clip_plain_requests": row.clip_plain_requests,
        "server_watch_s": ""
        if row.presented_at is None
        else f"{seconds_between(row.presented_at, row.rated_at):.3f}",
        "early_ratings": row.early_ratings,
        "break_before_s": f"{facts.paused[key]:.3f}"
        if (key := (row.participant_id, row.position)) in facts.paused
        else "",
        "performer": row.performer,
        "take": row.take,
        "sequence_position": row.position + 1,
        "stalls": row.stalls,
        "play_error": row.play_error,
        "completed": "yes" if row.completed_at else "no",
        "started_at": row.started_at,
        "completed_at": row.completed_at or "",
        "checks_total": len(outcome),
        "checks_failed": outcome.count(False),
        "clips_reported": facts.reported.get(row.participant_id, 0),
        "pauses_s": f"{facts.paused_total[row.participant_id]:.3f}",
        **_reading_and_pace(row, facts),
        "prolific_pid": row.prolific_pid or "",
        "study_id": row.study_id,
        "session_id": row.session_id,
        "user_agent": row.user_agent,
    }
    if side_by_side:
        record.update(
            left_condition=row.condition,
            right_condition=row.right_condition or "",
            left_source=row.left_source or "",
            right_source=row.right_source or "",
            matched_side=matched_side(row.piece, row.left_source or ""),
        )
    answers = facts.about[row.participant_id]
    for key in ("age_group", "instrument_experience", "piano_experience", *facts.questions):
        record[key] = answers.get(key, "")
    return record


def _seconds(start: str | None, end: str | None, less_s: float = 0.0) -> str:
    return "" if not start or not end else f"{seconds_between(start, end) - less_s:.3f}"


def _reading_and_pace(row, facts: _Facts) -> dict[str, object]:
    """A participant's times on the reading pages and through the study, for the screening's
    reading floor and shortest completion (:mod:`m2p_eval.study.screening`)."""
    n, clips_s = facts.answered.get(row.participant_id, (0, 0.0))
    words = facts.reading_words.get(row.language)
    return {
        "consent_s": _seconds(row.consent_shown_at, row.started_at),
        "instructions_s": _seconds(row.instructions_shown_at, row.instructions_done_at),
        "reading_words": "" if words is None else words,
        "completion_s": _seconds(
            row.started_at, row.completed_at, facts.paused_total[row.participant_id]
        ),
        "clips_answered": n,
        "clips_answered_s": f"{clips_s:.3f}",
    }


def _design_note(design: str) -> str:
    """The header's line on a side-by-side design: what each half of a clip showed."""
    note = f"{design}: each clip showed left_condition's motion on the left"
    note += ", right_condition's on the right"
    if design == "appropriateness":
        note += (
            "; left_source / right_source: the piece each half's motion was made for "
            "(matched_side: the half made for the clip's own piece, whose music played)"
        )
    return note


def results_csv(
    store: Store, completed_only: bool = False, note: str = ""
) -> tuple[str, dict[str, int]]:
    """The text of results.csv and its counts (rows, participants, completed); ``note`` (one
    line, e.g. "simulated raters") is written among the leading ``#`` lines."""
    rows = list(store.rating_rows())
    replays = store.read_setting("replays") or ""
    facts = _facts(store, rows)
    side_by_side = any(row.right_condition for row in rows if row.kind == "trial")
    labels = SIDE_LABELS if side_by_side else RATING_LABELS
    study = store.read_setting("study") or ""
    written, people, completed = 0, set(), set()
    body = io.StringIO()
    writer = csv.DictWriter(
        body, fieldnames=_columns(facts.questions, side_by_side), lineterminator="\n"
    )
    writer.writeheader()
    trial_index: dict[str, int] = defaultdict(int)
    last_rated = ""
    for row in rows:
        if row.kind != "trial" or (completed_only and row.completed_at is None):
            continue
        trial_index[row.participant_id] += 1
        record = _record(row, trial_index[row.participant_id], facts, labels, replays, side_by_side)
        writer.writerow({key: spreadsheet_text(value) for key, value in record.items()})
        written += 1
        people.add(row.participant_id)
        if row.completed_at:
            completed.add(row.participant_id)
        last_rated = max(last_rated, row.rated_at)
    provenance = {"made_by": made_by("export"), "study": study}
    if note:
        provenance["note"] = note
    provenance["ratings"] = (
        f"{written} from {len(people)} participant(s), {len(completed)} completed; "
        f"last rating at {last_rated or '-'}; practice trials left out"
        + ("; only completed participants" if completed_only else "")
    )
    provenance["rating"] = "; ".join(f"{k} = {v}" for k, v in labels.items())
    if side_by_side:
        provenance["design"] = _design_note(store.read_setting("design") or "")
    counts = {"rows": written, "participants": len(people), "completed": len(completed)}
    return header_text(provenance) + body.getvalue(), counts


def export_results(
    store: Store, path: str | Path, completed_only: bool = False, note: str = ""
) -> dict[str, int]:
    """Write results.csv atomically; returns its counts."""
    text, counts = results_csv(store, completed_only, note)
    write_atomically(path, text)
    return counts
