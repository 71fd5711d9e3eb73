"""The read queries of the admin view (:mod:`m2p_eval.survey.monitor`) and of ``results.csv``
(:mod:`m2p_eval.survey.export`): each one transaction, nothing written."""

from __future__ import annotations

from collections.abc import Iterator

import sqlalchemy as sa

from m2p_eval.survey.storage.clock import seconds_between
from m2p_eval.survey.storage.engine import StoreBase
from m2p_eval.survey.storage.tables import (
    breaks,
    clip_sides,
    clips,
    participants,
    ratings,
    trials,
    video_reports,
)


def check_passed(rating: int, answers: str) -> bool:
    """Whether ``rating`` answers an attention check whose right answers are ``answers``
    ("2" or "4,5", as stored)."""
    return rating in {int(a) for a in answers.split(",") if a.strip()}


class Queries(StoreBase):
    """What the monitor and the export read."""

    def report_rows(self) -> list[sa.Row]:
        """Every "the video does not play" report with its clip's kind (a reported attention
        check counts as failed, so reporting cannot skip one)."""
        with self.engine.begin() as conn:
            return conn.execute(
                sa.select(video_reports, clips.c.kind).join(
                    clips, clips.c.clip_id == video_reports.c.clip_id
                )
            ).all()

    def monitor_rows(self) -> dict[str, list[sa.Row]]:
        """What the admin view summarises, in one transaction: every participant, every trial
        (with its clip and, once rated, its rating) and every video report."""
        trial_rows = (
            sa.select(
                trials,
                clips.c.kind,
                clips.c.piece,
                clips.c.condition,
                clips.c.duration_s,
                clips.c.answers.label("check_answers"),
                ratings.c.rating,
                ratings.c.rated_at,
                ratings.c.stalls,
                ratings.c.play_error,
                ratings.c.reloads,
            )
            .select_from(
                trials.join(clips, clips.c.clip_id == trials.c.clip_id).outerjoin(
                    ratings,
                    sa.and_(
                        ratings.c.participant_id == trials.c.participant_id,
                        ratings.c.position == trials.c.position,
                    ),
                )
            )
            .order_by(trials.c.participant_id, trials.c.position)
        )
        with self.engine.begin() as conn:
            return {
                "participants": conn.execute(
                    sa.select(participants).order_by(participants.c.started_at)
                ).all(),
                "trials": conn.execute(trial_rows).all(),
                "reports": conn.execute(sa.select(video_reports)).all(),
            }

    def break_seconds(self) -> dict[tuple[str, int], float]:
        """Seconds of each pause, by (participant, the position it came before); one not ended
        yet lasts until the participant was last seen."""
        query = sa.select(breaks, participants.c.last_seen_at).join(
            participants, participants.c.participant_id == breaks.c.participant_id
        )
        with self.engine.begin() as conn:
            rows = conn.execute(query).all()
        return {
            (r.participant_id, r.position): max(
                0.0, seconds_between(r.started_at, r.ended_at or r.last_seen_at)
            )
            for r in rows
        }

    def answered_clips(self) -> dict[str, tuple[int, float]]:
        """Per participant: the clips they answered (practice and checks included) and those
        clips' seconds in all (a reported clip, skipped, is in neither)."""
        query = (
            sa.select(
                ratings.c.participant_id,
                sa.func.count(),
                sa.func.coalesce(sa.func.sum(clips.c.duration_s), 0.0),
            )
            .join(clips, clips.c.clip_id == ratings.c.clip_id)
            .group_by(ratings.c.participant_id)
        )
        with self.engine.begin() as conn:
            return {who: (int(n), float(s)) for who, n, s in conn.execute(query)}

    def rating_rows(self) -> Iterator[sa.Row]:
        """Every rating joined with its trial, clip and participant, in participant and trial order."""
        query = (
            sa.select(
                ratings,
                trials.c.presented_at,
                trials.c.page_loads,
                trials.c.early_ratings,
                trials.c.clip_downloads,
                trials.c.clip_first_requested_at,
                trials.c.clip_plain_requests,
                clips.c.kind,
                clips.c.piece,
                clips.c.condition,
                clips.c.performer,
                clips.c.take,
                clips.c.answers.label("check_answers"),
                clips.c.duration_s.label("clip_s"),
                clip_sides.c.right_condition,
                clip_sides.c.left_source,
                clip_sides.c.right_source,
                participants.c.prolific_pid,
                participants.c.study_id,
                participants.c.session_id,
                participants.c.language,
                participants.c.answers.label("about"),
                participants.c.started_at,
                participants.c.completed_at,
                participants.c.user_agent,
                participants.c.consent_shown_at,
                participants.c.instructions_shown_at,
                participants.c.instructions_done_at,
            )
            .select_from(
                ratings.join(
                    trials,
                    sa.and_(
                        trials.c.participant_id == ratings.c.participant_id,
                        trials.c.position == ratings.c.position,
                    ),
                )
                .join(clips, clips.c.clip_id == ratings.c.clip_id)
                .outerjoin(clip_sides, clip_sides.c.clip_id == ratings.c.clip_id)
                .join(participants, participants.c.participant_id == ratings.c.participant_id)
            )
            .order_by(participants.c.started_at, ratings.c.participant_id, ratings.c.position)
        )
        with self.engine.begin() as conn:
            yield from conn.execute(query).all()
