"""The admin view's summaries of a running study: who is where, where people drop out, how long
the study takes, who looks suspicious (from the server's own clock), how many complete pairs each
piece has, and which clips fail to play.

Everything is computed from :meth:`Store.monitor_rows` (one read), but the flags: those are
:mod:`m2p_eval.study.screening`'s, over the rows results.csv holds; nothing here writes.
"""

from __future__ import annotations

import statistics
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from functools import lru_cache

from m2p_eval.study.ids import RECORDED
from m2p_eval.survey.config import SurveyConfig
from m2p_eval.survey.storage import Store, seconds_between

#: The steps of a participant's way, in order (a pause is part of the trials).
STEPS = ("about", "instructions", "sound", "trials", "done")


@lru_cache(maxsize=512)
def device_and_browser(user_agent: str) -> tuple[str, str]:
    """("phone" | "tablet" | "desktop", e.g. "Mobile Safari 17") from a User-Agent header."""
    import ua_parser

    if not user_agent:
        return "unknown", "unknown"
    parsed = ua_parser.parse(user_agent)
    agent, device = parsed.user_agent, parsed.device
    family = device.family if device else ""
    if (
        "iPad" in family
        or "Tablet" in user_agent
        or ("Android" in user_agent and "Mobile" not in user_agent)
    ):
        kind = "tablet"
    elif "Mobi" in user_agent or "iPhone" in family:
        kind = "phone"
    else:
        kind = "desktop"
    browser = f"{agent.family} {agent.major}" if agent and agent.major else "unknown"
    return kind, browser


@dataclass
class Person:
    """One participant's row in the admin view."""

    participant_id: str
    prolific_pid: str
    step: str
    status: str  # active, dropped, completed, screened
    clip: int  # the clip they are on, or on a pause the clips done (1-based; 0: not yet)
    n_trials: int
    #: the clip as their page names it: "practice", "k / N" (practice not counted), or ""
    shown: str
    started_at: str
    last_seen_at: str
    elapsed_min: float  # started to last seen (or completed), pauses left out
    device: str
    browser: str
    language: str
    completion_code: str
    #: (key of the admin texts' ``flag_*``, its values), e.g. ("early", {"n": 2})
    flags: list[tuple[str, dict]] = field(default_factory=list)


def _clip_number(row) -> int:
    """The clip a participant in the trials is on (1-based, practice included), or on a pause
    the clips done."""
    return row.position if row.step == "break" else min(row.position + 1, row.n_trials)


def _as_shown(clip: int, n_trials: int, n_practice: int) -> str:
    """Clip ``clip`` (1-based, practice included) as the participant's page names it: the
    practice, or "k / N" of the clips after it (the trial page's "Video k of N")."""
    if not clip:
        return ""
    if clip <= n_practice:
        return "practice"
    return f"{clip - n_practice} / {n_trials - n_practice}"


def _minutes(seconds: float) -> float:
    return round(seconds / 60, 1)


def overview(store: Store, config: SurveyConfig, show_means: bool = False) -> dict:
    """Everything the admin page shows, as plain data (also served as JSON)."""
    tables = store.monitor_rows()
    stamp = store.now()  # the store's clock: the one its stamps were made by
    dropped_after_s = config.dropped_after_s
    paused_s: dict[str, float] = defaultdict(float)
    for (participant, _position), seconds in store.break_seconds().items():
        paused_s[participant] += seconds
    flagged = _screened(store)
    people: list[Person] = []
    for row in tables["participants"]:
        end = row.completed_at or row.last_seen_at
        silent_s = seconds_between(row.last_seen_at, stamp)
        if row.step == "done":
            status = "completed"
        elif row.step == "screened":
            status = "screened"
        elif silent_s > dropped_after_s:
            status = "dropped"
        else:
            status = "active"
        device, browser = device_and_browser(row.user_agent or "")
        in_trials = row.step in ("trials", "break", "done")
        people.append(
            Person(
                participant_id=row.participant_id,
                prolific_pid=row.prolific_pid or "",
                step=row.step,
                status=status,
                clip=(clip := _clip_number(row) if in_trials else 0),
                n_trials=row.n_trials,
                shown=_as_shown(clip, row.n_trials, config.n_practice),
                started_at=row.started_at,
                last_seen_at=row.last_seen_at,
                elapsed_min=_minutes(
                    seconds_between(row.started_at, end) - paused_s[row.participant_id]
                ),
                device=device,
                browser=browser,
                language=row.language,
                completion_code=row.completion_code,
                flags=flagged.get(row.participant_id, []),
            )
        )
    statuses = Counter(p.status for p in people)
    return {
        "as_of": stamp,
        "dropped_after_min": _minutes(dropped_after_s),
        "expected_min": _minutes(config.expected_s),
        "counts": {
            "started": len(people),
            "completed": statuses["completed"],
            "active": statuses["active"],
            "dropped": statuses["dropped"],
            "screened_out": statuses["screened"],
            "flagged": sum(bool(p.flags) for p in people),
            "ratings": sum(r.rating is not None for r in tables["trials"]),
        },
        "people": people,
        "funnel": _funnel(people, config),
        "positions": _positions(people),
        "durations": _durations(people),
        "pairs": _pairs(tables["trials"], config)
        if not (config.survey.clips_per_participant or config.side_by_side)
        else [],
        "votes": votes(tables["trials"], config),
        "clips": _clips(tables["trials"], tables["reports"], config, show_means),
        "show_means": show_means,
        "condition_means": _condition_means(tables["trials"]) if show_means else {},
    }


def _screened(store: Store) -> dict[str, list[tuple[str, dict]]]:
    """Why each participant deserves a look: :mod:`m2p_eval.study.screening`'s rule (the one
    export and analyze apply) over the ratings as results.csv holds them."""
    from m2p_eval.study.screening import results_frame, screen
    from m2p_eval.survey.export import results_csv

    frame = results_frame(results_csv(store)[0])
    if frame.empty:
        return {}
    return {who: [(f.key, f.values) for f in flags] for who, flags in screen(frame).items()}


def _funnel(people: list[Person], config: SurveyConfig) -> list[dict]:
    """Per step: how many reached it, and how many dropped out there."""
    steps = [s for s in STEPS if s != "sound" or config.survey.sound_check]
    order = {step: i for i, step in enumerate(steps)}
    rows = []
    for index, step in enumerate(steps):
        reached = dropped = 0
        for person in people:
            at = "trials" if person.step == "break" else person.step
            if at == "screened":  # stopped at the sound check, the step before the trials
                at = steps[order["trials"] - 1]
            if order.get(at, -1) >= index:
                reached += 1
            if at == step and person.status == "dropped":
                dropped += 1
        rows.append({"step": step, "reached": reached, "dropped": dropped})
    return rows


def _positions(people: list[Person]) -> list[dict]:
    """Per trial position: how many reached it and how many dropped out there."""
    most = max((p.n_trials for p in people), default=0)
    reached = [0] * most
    dropped = [0] * most
    for person in people:
        if not person.clip:
            continue
        # done: all; on a pause: the clips done; else the clip they are on
        last = person.n_trials if person.status == "completed" else person.clip
        for k in range(last):
            reached[k] += 1
        if person.status == "dropped":  # on a pause: after the last clip done
            dropped[person.clip - 1] += 1
    return [{"clip": k + 1, "reached": reached[k], "dropped": dropped[k]} for k in range(most)]


def _durations(people: list[Person]) -> dict:
    """Completion times in minutes (pauses left out): the values, their median and bins."""
    minutes = sorted(p.elapsed_min for p in people if p.status == "completed")
    if not minutes:
        return {"minutes": [], "median": None, "bins": []}
    low, high = int(minutes[0]), int(minutes[-1]) + 1
    width = max(1, -(-(high - low) // 12))  # at most 12 bins, whole minutes each
    counts = Counter((int(m) - low) // width for m in minutes)
    bins = [
        {"from": low + k * width, "to": low + (k + 1) * width, "count": counts.get(k, 0)}
        for k in range(-(-(high - low) // width))
    ]
    return {"minutes": minutes, "median": round(statistics.median(minutes), 1), "bins": bins}


def _pairs(rows: list, config: SurveyConfig) -> list[dict]:
    """Per piece: participants who rated every condition of it (the n of its paired test)."""
    conditions: dict[str, set[str]] = defaultdict(set)
    for clip in config.of_kind("trial"):
        conditions[clip.piece].add(clip.condition)
    rated: dict[tuple[str, str], set[str]] = defaultdict(set)
    for row in rows:
        if row.kind == "trial" and row.rating is not None:
            rated[(row.piece, row.participant_id)].add(row.condition)
    target = config.target
    out = []
    for piece in sorted(conditions):
        complete = sum(
            1 for (p, _who), seen in rated.items() if p == piece and conditions[piece] <= seen
        )
        out.append(
            {
                "piece": piece,
                "conditions": " / ".join(sorted(conditions[piece])),
                "complete": complete,
                "target": target,
                "share": round(complete / target, 3) if target else None,
            }
        )
    return out


def votes(rows: list, config: SurveyConfig) -> dict:
    """The counterbalancing: per piece and cell (a condition; a side-by-side pair), the
    participants given its clip and the ratings it has (``spread``: most minus fewest given,
    0 or 1 for balanced subsets)."""

    def cell(row) -> str:
        clip = config.clips.get(row.clip_id)
        return clip.cell if clip is not None else row.condition

    cells = sorted({c.cell for c in config.of_kind("trial")}, key=_condition_order)
    pieces = sorted({c.piece for c in config.of_kind("trial")})
    given, rated = Counter(), Counter()
    for row in rows:
        if row.kind == "trial":
            given[(row.piece, cell(row))] += 1
            rated[(row.piece, cell(row))] += row.rating is not None
    table = [
        {
            "piece": piece,
            "cells": [{"given": given[(piece, c)], "rated": rated[(piece, c)]} for c in cells],
        }
        for piece in pieces
    ]
    counts = [given[(p, c)] for p in pieces for c in cells]
    return {
        "conditions": cells,
        "rows": table,
        "spread": max(counts) - min(counts) if counts else 0,
        "per_participant": config.n_stimuli,
    }


def _condition_order(condition: str) -> tuple[bool, str]:
    return (condition != RECORDED, condition)


def _clips(rows: list, reports: list, config: SurveyConfig, show_means: bool) -> list[dict]:
    """Per stimulus and attention check (not the practice, which the screening leaves out too):
    ratings, play errors, stalls, reports and refusals; for a side-by-side clip both of its
    halves' conditions; the mean rating only when the experimenter asked for it."""
    reported = Counter(r.clip_id for r in reports)
    kinds = {"trial": "stimulus", "check": "check"}
    per: dict[str, dict] = {}
    for row in rows:
        if row.kind not in kinds:
            continue
        known = config.clips.get(row.clip_id)
        clip = per.setdefault(
            row.clip_id,
            {
                "stimulus_id": row.clip_id,
                "kind": kinds[row.kind],
                "piece": row.piece,
                "condition": row.condition,
                "right_condition": known.right_condition if known is not None else "",
                "ratings": 0,
                "play_errors": 0,
                "stalls": 0,
                "reports": reported.get(row.clip_id, 0),
                "refused_early": 0,
                "sum": 0,
            },
        )
        clip["refused_early"] += row.early_ratings
        if row.rating is not None:
            clip["ratings"] += 1
            clip["sum"] += row.rating
            clip["stalls"] += row.stalls or 0
            clip["play_errors"] += bool(row.play_error)
    out = []
    for clip in sorted(per.values(), key=lambda c: (c["kind"], c["piece"], c["condition"])):
        total = clip.pop("sum")
        clip["mean"] = round(total / clip["ratings"], 2) if show_means and clip["ratings"] else None
        out.append(clip)
    return out


def _condition_means(rows: list) -> dict[str, dict]:
    """Per condition: ratings of the stimuli and their mean (shown only on request)."""
    values: dict[str, list[int]] = defaultdict(list)
    for row in rows:
        if row.kind == "trial" and row.rating is not None:
            values[row.condition].append(row.rating)
    return {
        condition: {"ratings": len(v), "mean": round(sum(v) / len(v), 2)}
        for condition, v in sorted(values.items())
    }
