"""A participant's way through the study: their steps, the trial they are on (served and timed
by the store's clock), their ratings, pauses, sound checks and video reports (the clips' bytes served: :mod:`.served`).

A rating is committed before the next trial is served; the unique keys on (participant,
position) and (participant, stimulus) make a resubmitted rating a no-op rather than a second
row. What is refused raises a :mod:`~m2p_eval.survey.storage.errors` domain error.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from m2p_eval.survey.storage.clock import seconds_between
from m2p_eval.survey.storage.engine import StoreBase, retried
from m2p_eval.survey.storage.errors import (
    AlreadyRated,
    ClipNotServed,
    InvalidRequest,
    OutOfOrder,
    ReportsUsedUp,
    TooEarly,
    UnknownParticipant,
    WrongClip,
)
from m2p_eval.survey.storage.tables import breaks, participants, ratings, trials, video_reports


@dataclass(frozen=True)
class Rating:
    """One answer as the trial page sends it, with what the player measured."""

    position: int
    clip_id: str
    rating: int
    response_ms: int | None = None
    plays: int = 0
    watched_s: float | None = None
    stalls: int = 0
    play_error: str = ""
    reloads: int = 0  # the page's reloads in the answering tab, as the browser reported them


def break_due(position: int, n_trials: int, every: int) -> bool:
    """Whether a pause screen comes before the trial at ``position`` (0-based) of ``n_trials``,
    with one every ``every`` clips (0: none)."""
    return every > 0 and 0 < position < n_trials and position % every == 0


class Progress(StoreBase):
    """Each participant's place, trials and answers."""

    def participant(self, participant_id: str) -> sa.Row | None:
        with self.engine.begin() as conn:
            return conn.execute(_person(participant_id)).first()

    def _update_participant(self, participant_id: str, **values: object) -> None:
        with self.engine.begin() as conn:
            conn.execute(
                sa.update(participants)
                .where(participants.c.participant_id == participant_id)
                .values(**values)
            )

    def set_language(self, participant_id: str, language: str) -> None:
        self._update_participant(participant_id, language=language)

    def set_step(
        self,
        participant_id: str,
        step: str,
        answers: dict[str, str] | None = None,
        stamps: tuple[str, ...] = (),
    ) -> None:
        """Move a participant to ``step`` (with their ``answers`` to the questions); each column
        of ``stamps`` (e.g. ``instructions_done_at``) gets the time, where it has none yet."""
        stamp = self.now()
        values: dict[str, object] = {"step": step, "last_seen_at": stamp}
        if answers is not None:
            values["answers"] = json.dumps(answers, ensure_ascii=False, sort_keys=True)
        for column in stamps:
            values[column] = sa.func.coalesce(participants.c[column], stamp)
        self._update_participant(participant_id, **values)

    def page_shown(self, participant_id: str, column: str) -> None:
        """Stamp ``column`` (e.g. ``instructions_shown_at``) with the time a page was first
        served to the participant (a reload keeps the first)."""
        stamp = self.now()
        self._update_participant(
            participant_id, **{column: sa.func.coalesce(participants.c[column], stamp)}
        )

    def sound_failed(self, participant_id: str, screened_after: int) -> bool:
        """Count a wrong sound-check answer; returns whether the participant is now screened
        out (``screened_after`` wrong answers)."""
        where = participants.c.participant_id == participant_id
        with self.engine.begin() as conn:
            conn.execute(
                sa.update(participants)
                .where(where)
                .values(sound_failures=participants.c.sound_failures + 1, last_seen_at=self.now())
            )
            failures = conn.execute(sa.select(participants.c.sound_failures).where(where)).scalar()
            if failures >= screened_after:
                conn.execute(sa.update(participants).where(where).values(step="screened"))
        return failures >= screened_after

    def end_break(self, participant_id: str) -> None:
        """The participant ends their pause: back to the trials (the pause's end is recorded)."""
        stamp = self.now()
        with self.engine.begin() as conn:
            person = conn.execute(_person(participant_id)).first()
            if person is None or person.step != "break":
                return
            conn.execute(
                sa.update(breaks)
                .where(
                    breaks.c.participant_id == participant_id,
                    breaks.c.position == person.position,
                    breaks.c.ended_at.is_(None),
                )
                .values(ended_at=stamp)
            )
            conn.execute(
                sa.update(participants)
                .where(participants.c.participant_id == participant_id)
                .values(step="trials", last_seen_at=stamp)
            )

    def report_video(
        self,
        participant_id: str,
        position: int,
        clip_id: str,
        details: str,
        allowed: int,
        break_every: int = 0,
    ) -> tuple[bool, int]:
        """ "The video does not play": record it and skip the trial, at most ``allowed`` times a
        participant (:class:`ReportsUsedUp` after that); returns (study complete, reports left)."""
        with self.engine.begin() as conn:
            person, trial = self._locked_trial(conn, participant_id, position)
            if person.step != "trials" or position != person.position:
                raise OutOfOrder("that is not the current trial; reload the page.")
            if trial is None or trial.clip_id != clip_id:
                raise WrongClip("that clip is not this participant's trial.")
            made = _reports_made(conn, participant_id)
            if made >= allowed:
                raise ReportsUsedUp(f"at most {allowed} video reports are allowed.")
            stamp = self.now()
            conn.execute(
                sa.insert(video_reports).values(
                    participant_id=participant_id,
                    position=position,
                    clip_id=clip_id,
                    reported_at=stamp,
                    details=details[:300],
                )
            )
            return _advance(conn, person, stamp, break_every), allowed - made - 1

    def current_trial(
        self, participant_id: str
    ) -> tuple[sa.Row | None, sa.Row | None, str | None, int]:
        """The participant (None if unknown), the trial they are on (marked presented; None unless
        they are at the trials), the next clip's id and the videos they have reported: one
        transaction per trial page."""
        with self.engine.begin() as conn:
            person = conn.execute(_person(participant_id)).first()
            if person is None or person.step != "trials":
                return person, None, None, 0
            rows = conn.execute(
                sa.select(trials)
                .where(
                    trials.c.participant_id == participant_id,
                    trials.c.position.in_([person.position, person.position + 1]),
                )
                .order_by(trials.c.position)
            ).all()
            if not rows or rows[0].position != person.position:
                return person, None, None, 0
            trial = rows[0]
            stamp = self.now()
            conn.execute(  # every serving is counted; the first is when the watching began
                sa.update(trials)
                .where(
                    trials.c.participant_id == participant_id,
                    trials.c.position == trial.position,
                )
                .values(
                    page_loads=trials.c.page_loads + 1,
                    presented_at=sa.func.coalesce(trials.c.presented_at, stamp),
                )
            )
            conn.execute(
                sa.update(participants)
                .where(participants.c.participant_id == participant_id)
                .values(last_seen_at=stamp)
            )
            reported = _reports_made(conn, participant_id)
            return person, trial, rows[1].clip_id if len(rows) > 1 else None, reported

    def rate(
        self,
        participant_id: str,
        rating: Rating,
        min_watch_s: float = 0.0,
        break_every: int = 0,
        need_clip: bool = False,
    ) -> bool:
        """Store one rating and move the participant on; returns whether the study is complete.

        A resubmission of a stored rating (same trial, clip and answer) is accepted again and
        changes nothing; anything else that is not the participant's current trial is refused,
        and so is a rating that comes sooner than ``min_watch_s`` seconds after the server first
        served the trial's page (:class:`TooEarly`; counted in the trial's ``early_ratings``),
        and with ``need_clip`` one before the server has sent every byte of the clip to this
        participant, over one request or several (:class:`ClipNotServed`; counted likewise).
        Every ``break_every`` clips the participant goes to a pause screen (step ``break``).
        """
        if rating.rating not in range(1, 6):
            raise InvalidRequest("rating must be a whole number from 1 to 5.")
        # a concurrent duplicate fails on the unique keys; the next pass sees it as stored
        try:
            return retried(
                lambda: self._rate(participant_id, rating, min_watch_s, break_every, need_clip),
                sa.exc.IntegrityError,
                3,
            )
        except TooEarly:
            with self.engine.begin() as conn:
                conn.execute(
                    sa.update(trials)
                    .where(
                        trials.c.participant_id == participant_id,
                        trials.c.position == rating.position,
                    )
                    .values(early_ratings=trials.c.early_ratings + 1)
                )
            raise

    def _locked_trial(
        self, conn: Connection, participant_id: str, position: int
    ) -> tuple[sa.Row, sa.Row | None]:
        """The participant, locked for this transaction (PostgreSQL; SQLite's writes queue), and
        their trial at ``position`` (None if there is none); UnknownParticipant if no such one."""
        query = _person(participant_id)
        if self.postgres:
            query = query.with_for_update()
        person = conn.execute(query).first()
        if person is None:
            raise UnknownParticipant("no such participant; start the study from its link.")
        trial = conn.execute(
            sa.select(trials).where(
                trials.c.participant_id == participant_id, trials.c.position == position
            )
        ).first()
        return person, trial

    def _rate(
        self,
        participant_id: str,
        rating: Rating,
        min_watch_s: float,
        break_every: int,
        need_clip: bool,
    ) -> bool:
        with self.engine.begin() as conn:
            person, trial = self._locked_trial(conn, participant_id, rating.position)
            if trial is None or trial.clip_id != rating.clip_id:
                raise WrongClip("that clip is not this participant's trial.")
            stored = conn.execute(
                sa.select(ratings).where(
                    ratings.c.participant_id == participant_id,
                    ratings.c.position == rating.position,
                )
            ).first()
            if stored is not None:
                if stored.rating != rating.rating:
                    raise AlreadyRated("this trial was already rated; the first answer is kept.")
                return person.step == "done"
            if person.step != "trials" or rating.position != person.position:
                raise OutOfOrder(
                    f"trial {rating.position + 1} is not the current one "
                    f"(trial {person.position + 1}); reload the page."
                )
            stamp = self.now()
            if trial.presented_at is None:
                raise TooEarly(min_watch_s)  # never served: nobody watched it
            waited_s = seconds_between(trial.presented_at, stamp)
            if waited_s < min_watch_s:
                raise TooEarly(min_watch_s - waited_s)
            if need_clip and trial.clip_served_at is None:
                raise ClipNotServed()  # not all of it was sent: nobody could watch it all
            conn.execute(
                sa.insert(ratings).values(
                    participant_id=participant_id,
                    position=rating.position,
                    clip_id=rating.clip_id,
                    rating=rating.rating,
                    rated_at=stamp,
                    response_ms=rating.response_ms,
                    plays=rating.plays,
                    watched_s=rating.watched_s,
                    stalls=rating.stalls,
                    play_error=rating.play_error[:100],
                    reloads=rating.reloads,
                )
            )
            return _advance(conn, person, stamp, break_every)


def _advance(conn: Connection, person: sa.Row, stamp: str, break_every: int) -> bool:
    """Move a participant past their current trial (rated or reported): to the next, to a pause
    screen before it, or to the end; returns whether the study is complete."""
    following = person.position + 1
    done = following >= person.n_trials
    values: dict[str, object] = {"position": following, "last_seen_at": stamp}
    if done:
        values.update(step="done", completed_at=stamp)
    elif break_due(following, person.n_trials, break_every):
        values.update(step="break")
        conn.execute(
            sa.insert(breaks).values(
                participant_id=person.participant_id, position=following, started_at=stamp
            )
        )
    conn.execute(
        sa.update(participants)
        .where(
            participants.c.participant_id == person.participant_id,
            participants.c.position == person.position,
        )
        .values(**values)
    )
    return done


def _reports_made(conn: Connection, participant_id: str) -> int:
    query = (
        sa.select(sa.func.count())
        .select_from(video_reports)
        .where(video_reports.c.participant_id == participant_id)
    )
    return int(conn.execute(query).scalar())


def _person(participant_id: str) -> sa.Select:
    return sa.select(participants).where(participants.c.participant_id == participant_id)
