"""Enrolment: a new participant, their stored order of clips and, with balanced subsets, their
slot; the study's capacity (``max_participants``), counted among those who rated a clip; the
enrolments each network address may make a minute (``enrolments_per_minute``). A balanced
subset's slot is held by those who rated something or were seen within
``release_unrated_after_min``, by the store's clock."""

from __future__ import annotations

import secrets
from collections.abc import Callable

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from m2p_eval.survey.config import Clip, SurveyConfig
from m2p_eval.survey.storage.engine import StoreBase
from m2p_eval.survey.storage.errors import EnrolmentClosed, RateLimited
from m2p_eval.survey.storage.tables import (
    assignments,
    enrolments,
    meta,
    participants,
    ratings,
    trials,
)

#: The window of ``enrolments_per_minute`` (seconds).
ENROLMENT_WINDOW_S = 60.0


class Enrolment(StoreBase):
    """Who joins the study, in which slot, and whether there is room."""

    def enrol(
        self,
        config: SurveyConfig,
        draw: Callable[[int], list[Clip]],
        participant_id: str,
        language: str,
        prolific: dict[str, str],
        user_agent: str,
        address: str = "",
        consent_shown_at: str | None = None,
    ) -> tuple[str, bool]:
        """Store a new participant and their order, ``draw(slot)``; returns the id and whether
        it is new (an existing one for a known Prolific id, so a double submission does not
        enrol twice).

        With balanced subsets the slot is the lowest one no counted participant holds (those who
        rated something or were seen lately: :meth:`_holds_slot`), so that a dropped
        participant's subset goes to the next one; else 0. :class:`EnrolmentClosed` when the
        study is full, :class:`RateLimited` when ``address`` (the network address) has made
        ``enrolments_per_minute`` enrolments within the last minute. ``consent_shown_at``: when the
        consent page was first served to this browser (none known: now, so it took no time)."""
        stamp = self.now()
        code = config.survey.completion_code or f"M2P-{secrets.token_hex(4).upper()}"
        try:
            with self.engine.begin() as conn:
                survey = config.survey
                if survey.max_participants or survey.clips_per_participant:
                    self._serialise(conn)
                if survey.enrolments_per_minute:
                    self._count_address(conn, address, survey.enrolments_per_minute)
                if survey.max_participants:
                    self._check_capacity(conn, config)
                slot = self._free_slot(conn, config) if config.survey.clips_per_participant else 0
                sequence = draw(slot)
                conn.execute(
                    sa.insert(participants).values(
                        participant_id=participant_id,
                        prolific_pid=prolific.get("PROLIFIC_PID") or None,
                        study_id=prolific.get("STUDY_ID", ""),
                        session_id=prolific.get("SESSION_ID", ""),
                        language=language,
                        user_agent=user_agent[:300],
                        step="about",
                        position=0,
                        n_trials=len(sequence),
                        answers="{}",
                        completion_code=code,
                        started_at=stamp,
                        last_seen_at=stamp,
                        consent_shown_at=min(consent_shown_at or stamp, stamp),
                    )
                )
                conn.execute(
                    sa.insert(trials),
                    [
                        {"participant_id": participant_id, "position": i, "clip_id": c.clip_id}
                        for i, c in enumerate(sequence)
                    ],
                )
                if config.survey.clips_per_participant:
                    conn.execute(
                        sa.insert(assignments).values(participant_id=participant_id, slot=slot)
                    )
        except sa.exc.IntegrityError:
            existing = self.find_prolific(prolific.get("PROLIFIC_PID", ""))
            if existing is None:
                raise
            return existing, False
        return participant_id, True

    def find_prolific(self, prolific_pid: str) -> str | None:
        """The participant id enrolled under a Prolific id, or None."""
        if not prolific_pid:
            return None
        with self.engine.begin() as conn:
            return conn.execute(
                sa.select(participants.c.participant_id).where(
                    participants.c.prolific_pid == prolific_pid
                )
            ).scalar()

    def _serialise(self, conn: Connection) -> None:
        """One enrolment at a time decides: Postgres locks the study's row; SQLite's write
        transactions queue anyway (BEGIN IMMEDIATE)."""
        if self.postgres:
            conn.execute(sa.select(meta).where(meta.c.key == "study").with_for_update())

    def _count_address(self, conn: Connection, address: str, limit: int) -> None:
        """Record an enrolment from ``address``, or raise RateLimited when it made ``limit``
        within :data:`ENROLMENT_WINDOW_S`; older records, which no longer count, are deleted on
        the way (from every address), so no address is kept longer than the window."""
        cutoff = self.stamp_before(ENROLMENT_WINDOW_S)
        conn.execute(sa.delete(enrolments).where(enrolments.c.at < cutoff))
        query = (
            sa.select(sa.func.count())
            .select_from(enrolments)
            .where(enrolments.c.address == address[:64], enrolments.c.at >= cutoff)
        )
        if int(conn.execute(query).scalar()) >= limit:
            raise RateLimited(ENROLMENT_WINDOW_S)
        conn.execute(sa.insert(enrolments).values(address=address[:64], at=self.now()))

    def _check_capacity(self, conn: Connection, config: SurveyConfig) -> None:
        """Raise EnrolmentClosed once ``max_participants`` have rated a clip."""
        if self.counted_participants(conn) >= config.survey.max_participants:
            raise EnrolmentClosed()

    def _holds_slot(self, config: SurveyConfig) -> sa.ColumnElement[bool]:
        """Who holds a balanced subset's slot: rated something, or was seen within
        ``release_unrated_after_min``."""
        rated = sa.select(ratings.c.participant_id).distinct()
        cutoff = self.stamp_before(60 * config.survey.release_unrated_after_min)
        return sa.or_(
            participants.c.participant_id.in_(rated), participants.c.last_seen_at >= cutoff
        )

    def counted_participants(self, conn: Connection) -> int:
        """Participants who count towards ``max_participants``: those who rated a clip (an
        enrolment alone takes no place, so made-up ids cannot fill the study)."""
        query = sa.select(sa.func.count(sa.distinct(ratings.c.participant_id)))
        return int(conn.execute(query).scalar())

    def _free_slot(self, conn: Connection, config: SurveyConfig) -> int:
        """The lowest balanced-subset slot that no counted participant holds."""
        query = (
            sa.select(assignments.c.slot)
            .join(participants, participants.c.participant_id == assignments.c.participant_id)
            .where(self._holds_slot(config))
        )
        held = {row.slot for row in conn.execute(query)}
        return next(slot for slot in range(len(held) + 1) if slot not in held)

    def assignment_counts(self) -> dict[int, int]:
        """Participants per balanced-subset slot (every one ever enrolled)."""
        query = sa.select(assignments.c.slot, sa.func.count()).group_by(assignments.c.slot)
        with self.engine.begin() as conn:
            return {int(slot): int(n) for slot, n in conn.execute(query)}

    def enrolment_open(self, config: SurveyConfig) -> bool:
        """Whether the study has room for a new participant (``max_participants``; whether the
        experimenter closed enrolment is :meth:`enrolment_paused`)."""
        if not config.survey.max_participants:
            return True
        with self.engine.begin() as conn:
            return self.counted_participants(conn) < config.survey.max_participants
