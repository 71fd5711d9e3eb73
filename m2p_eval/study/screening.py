"""Which participants deserve a look, and why (step 1: the analysis' rule, moved)."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from m2p_eval.study.schema import WATCH_TOLERANCE_S


def natural_key(text: str) -> list:
    """A sort key that orders "p2" before "p10"."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", str(text))]


def rater_flags(
    frame: pd.DataFrame, fast_ms: float = 400.0, min_watched_fraction: float = 0.9
) -> pd.DataFrame:
    """Participants to look at: failed attention checks, the same answer to every clip,
    implausibly fast answers, clips not watched to the end. One row per flagged participant."""
    reasons: dict[str, list[str]] = {}

    def add(participant: str, reason: str) -> None:
        reasons.setdefault(participant, []).append(reason)

    if "checks_failed" in frame.columns:
        checks = (
            frame.groupby("participant_id")[["checks_failed", "checks_total"]].max()
            if ("checks_total" in frame.columns)
            else frame.groupby("participant_id")[["checks_failed"]]
            .max()
            .assign(checks_total=np.nan)
        )
        for participant, row in checks.iterrows():
            if row["checks_failed"] > 0:
                total = "" if pd.isna(row["checks_total"]) else f" of {int(row['checks_total'])}"
                add(participant, f"failed {int(row['checks_failed'])}{total} attention check(s)")
    for participant, ratings in frame.groupby("participant_id")["rating"]:
        if len(ratings) >= 4 and ratings.nunique() == 1:
            add(participant, f"gave all {len(ratings)} clips the same answer ({ratings.iloc[0]})")
    server = {"server_watch_s", "clip_s"} <= set(frame.columns) and (
        pd.to_numeric(frame["clip_s"], errors="coerce") > 0
    ).any()
    if server:  # the server's clock: from serving the trial page to storing its answer
        after_end_ms = 1000 * (
            pd.to_numeric(frame["server_watch_s"], errors="coerce")
            - pd.to_numeric(frame["clip_s"], errors="coerce")
        )
        too_soon = after_end_ms < -1000 * WATCH_TOLERANCE_S
        for participant, count in frame[too_soon].groupby("participant_id").size().items():
            add(participant, f"answered {count} clip(s) before the clip could end (server clock)")
        medians = after_end_ms.groupby(frame["participant_id"]).median()
        browser = (
            frame.groupby("participant_id")["response_ms"].median()
            if "response_ms" in frame.columns
            else pd.Series(dtype=float)
        )
        for participant, median in medians.items():
            if pd.notna(median) and median < fast_ms:
                said = browser.get(participant)
                beside = (
                    "" if said is None or pd.isna(said) else f"; the browser said {said:.0f} ms"
                )
                add(
                    participant,
                    f"answered {median:.0f} ms after the clip's end (median, server clock; under "
                    f"{fast_ms:.0f} ms{beside})",
                )
    elif "response_ms" in frame.columns:  # only what the browser reported
        medians = frame.groupby("participant_id")["response_ms"].median()
        for participant, median in medians.items():
            if pd.notna(median) and median < fast_ms:
                add(
                    participant,
                    f"answered {median:.0f} ms after the clip ended (median, as the browser "
                    f"reported; under {fast_ms:.0f} ms)",
                )
    allowed = (
        pd.to_numeric(frame["replays_allowed"], errors="coerce").fillna(0)
        if "replays_allowed" in frame.columns
        else pd.Series(0, index=frame.index)
    )
    if "page_loads" in frame.columns:
        loads = pd.to_numeric(frame["page_loads"], errors="coerce")
        again = frame[loads > 1].groupby("participant_id").size()
        for participant, count in again.items():
            add(participant, f"saw {count} clip(s) again by reloading the page (server count)")
    if "plays" in frame.columns:
        plays = pd.to_numeric(frame["plays"], errors="coerce")
        extra = frame[plays > 1 + allowed].groupby("participant_id").size()
        for participant, count in extra.items():
            add(
                participant,
                f"played {count} clip(s) more often than the study allows (the browser's count)",
            )
    if "early_ratings" in frame.columns:
        early = pd.to_numeric(frame["early_ratings"], errors="coerce")
        tries = early.groupby(frame["participant_id"]).sum()
        for participant, count in tries[tries > 0].items():
            add(participant, f"tried {int(count)} time(s) to answer before a clip ended (refused)")
    if "watched_s" in frame.columns and frame["watched_s"].notna().any():
        key = "stimulus_id" if "stimulus_id" in frame.columns else None
        groups = [key] if key else ["piece", "condition"]
        length = frame.groupby(groups)["watched_s"].transform("median")
        short = frame["watched_s"] < min_watched_fraction * length
        for participant, count in frame[short].groupby("participant_id").size().items():
            add(
                participant,
                f"watched {count} clip(s) less than {min_watched_fraction:.0%} through",
            )
    rows = [
        {"participant_id": p, "reasons": "; ".join(r)}
        for p, r in sorted(reasons.items(), key=lambda item: natural_key(item[0]))
    ]
    return pd.DataFrame(rows, columns=["participant_id", "reasons"])
