"""The survey's database: participants, their stored order of clips, and one row per rating.

SQLAlchemy Core with parameterised statements only. SQLite (WAL, every transaction ``BEGIN
IMMEDIATE`` so concurrent workers queue instead of failing) by default, PostgreSQL by URL
(``postgresql+psycopg://user@host/db``). A rating is committed before the next trial is served;
the unique keys on (participant, position) and (participant, stimulus) make a resubmitted rating
a no-op rather than a second row.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import Connection, Engine

from m2p_eval.errors import InputError
from m2p_eval.survey.config import Clip, SurveyConfig

metadata = sa.MetaData()

meta = sa.Table(
    "meta",
    metadata,
    sa.Column("key", sa.String(64), primary_key=True),
    sa.Column("value", sa.Text, nullable=False),
)
clips = sa.Table(
    "clips",
    metadata,
    sa.Column("clip_id", sa.String(32), primary_key=True),
    sa.Column("kind", sa.String(16), nullable=False),
    sa.Column("piece", sa.String(200), nullable=False),
    sa.Column("condition", sa.String(32), nullable=False),
    sa.Column("performer", sa.String(200), nullable=False),
    sa.Column("take", sa.String(200), nullable=False),
    sa.Column("file", sa.String(500), nullable=False),
    sa.Column("sha256", sa.String(64), nullable=False),
    sa.Column("answers", sa.String(32), nullable=False),
    sa.Column("duration_s", sa.Float, nullable=False, default=0.0),  # 0: not known
)
clip_sides = sa.Table(  # side-by-side designs: what each half of a clip shows (manifest.csv's)
    "clip_sides",
    metadata,
    sa.Column("clip_id", sa.String(32), sa.ForeignKey("clips.clip_id"), primary_key=True),
    sa.Column("right_condition", sa.String(32), nullable=False),
    sa.Column("left_source", sa.String(200), nullable=False, default=""),
    sa.Column("right_source", sa.String(200), nullable=False, default=""),
)
participants = sa.Table(
    "participants",
    metadata,
    sa.Column("participant_id", sa.String(32), primary_key=True),
    sa.Column("prolific_pid", sa.String(100), unique=True, nullable=True),
    sa.Column("study_id", sa.String(100), nullable=False, default=""),
    sa.Column("session_id", sa.String(100), nullable=False, default=""),
    sa.Column("language", sa.String(8), nullable=False),
    sa.Column("user_agent", sa.String(300), nullable=False, default=""),
    sa.Column("step", sa.String(16), nullable=False),
    sa.Column("position", sa.Integer, nullable=False, default=0),
    sa.Column("n_trials", sa.Integer, nullable=False),
    sa.Column("answers", sa.Text, nullable=False, default="{}"),
    sa.Column("completion_code", sa.String(64), nullable=False),
    sa.Column("started_at", sa.String(32), nullable=False),
    sa.Column("last_seen_at", sa.String(32), nullable=False),
    sa.Column("completed_at", sa.String(32), nullable=True),
    sa.Column("sound_failures", sa.Integer, nullable=False, default=0),  # wrong sound checks
)
trials = sa.Table(
    "trials",
    metadata,
    sa.Column(
        "participant_id",
        sa.String(32),
        sa.ForeignKey("participants.participant_id"),
        primary_key=True,
    ),
    sa.Column("position", sa.Integer, primary_key=True),
    sa.Column("clip_id", sa.String(32), sa.ForeignKey("clips.clip_id"), nullable=False),
    sa.Column("presented_at", sa.String(32), nullable=True),  # the server's first serving
    sa.Column("page_loads", sa.Integer, nullable=False, default=0),  # trial pages served
    sa.Column("early_ratings", sa.Integer, nullable=False, default=0),  # refused: too soon
    sa.Column("clip_downloads", sa.Integer, nullable=False, default=0),  # from its first byte
    sa.Column("clip_first_requested_at", sa.String(32), nullable=True),
    sa.UniqueConstraint("participant_id", "clip_id", name="one_trial_per_clip"),
)
ratings = sa.Table(
    "ratings",
    metadata,
    sa.Column("participant_id", sa.String(32), primary_key=True),
    sa.Column("position", sa.Integer, primary_key=True),
    sa.Column("clip_id", sa.String(32), nullable=False),
    sa.Column("rating", sa.Integer, nullable=False),
    sa.Column("rated_at", sa.String(32), nullable=False),
    sa.Column("response_ms", sa.Integer, nullable=True),
    sa.Column("plays", sa.Integer, nullable=False, default=0),
    sa.Column("watched_s", sa.Float, nullable=True),
    sa.Column("stalls", sa.Integer, nullable=False, default=0),
    sa.Column("play_error", sa.String(100), nullable=False, default=""),
    sa.ForeignKeyConstraint(
        ["participant_id", "position"], ["trials.participant_id", "trials.position"]
    ),
    sa.UniqueConstraint("participant_id", "clip_id", name="one_rating_per_stimulus"),
    sa.CheckConstraint("rating BETWEEN 1 AND 5", name="rating_1_to_5"),
)


assignments = sa.Table(  # balanced subsets: the Latin-square slot each participant was given
    "assignments",
    metadata,
    sa.Column(
        "participant_id",
        sa.String(32),
        sa.ForeignKey("participants.participant_id"),
        primary_key=True,
    ),
    sa.Column("slot", sa.Integer, nullable=False, index=True),
)
breaks = sa.Table(  # a pause screen before the trial at position: shown, and ended
    "breaks",
    metadata,
    sa.Column("participant_id", sa.String(32), primary_key=True),
    sa.Column("position", sa.Integer, primary_key=True),
    sa.Column("started_at", sa.String(32), nullable=False),
    sa.Column("ended_at", sa.String(32), nullable=True),
)
video_reports = sa.Table(  # "the video does not play": the trial is skipped, its state kept
    "video_reports",
    metadata,
    sa.Column("participant_id", sa.String(32), primary_key=True),
    sa.Column("position", sa.Integer, primary_key=True),
    sa.Column("clip_id", sa.String(32), nullable=False),
    sa.Column("reported_at", sa.String(32), nullable=False),
    sa.Column("details", sa.String(300), nullable=False, default=""),
)
admin_events = sa.Table(  # what the experimenter did that bears on the results: kept for the record
    "admin_events",
    metadata,
    sa.Column("event_id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("at", sa.String(32), nullable=False),
    sa.Column("action", sa.String(64), nullable=False),
)
admin_sessions = sa.Table(  # kept here, so that signing out or a new admin token ends them
    "admin_sessions",
    metadata,
    sa.Column("session_id", sa.String(64), primary_key=True),
    sa.Column("token_sha256", sa.String(64), nullable=False),
    sa.Column("started_at", sa.String(32), nullable=False),
    sa.Column("ended_at", sa.String(32), nullable=True),
)
login_failures = sa.Table(
    "login_failures",
    metadata,
    sa.Column("failure_id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("address", sa.String(64), nullable=False, index=True),
    sa.Column("at", sa.String(32), nullable=False),
)


class EnrolmentClosed(Exception):
    """The study has all the participants it asked for (``max_participants``)."""


def now() -> str:
    """UTC time to the millisecond, ISO 8601 (sorts as text)."""
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def make_engine(url: str) -> Engine:
    """An engine for ``url``; SQLite files get WAL and immediate (queued) write transactions."""
    if url.startswith("sqlite"):
        path = sa.engine.make_url(url).database
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = sa.create_engine(url, connect_args={"timeout": 30, "isolation_level": None})

        @event.listens_for(engine, "connect")
        def _pragmas(dbapi_connection, _record) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.close()

        @event.listens_for(engine, "begin")
        def _begin(connection) -> None:
            connection.exec_driver_sql("BEGIN IMMEDIATE")

        return engine
    try:
        return sa.create_engine(url, pool_pre_ping=True)
    except (sa.exc.ArgumentError, sa.exc.NoSuchModuleError, ImportError) as error:
        raise InputError(
            f"--db {url!r} is not a database URL SQLAlchemy can open ({error}); expected "
            "sqlite:///path or postgresql+psycopg://user@host/db."
        ) from None


def _retried(action, errors: type[Exception] | tuple[type[Exception], ...], attempts: int = 5):
    """``action()``, tried again after a short wait when another worker's concurrent write made
    it fail with one of ``errors`` (the last failure is raised)."""
    for attempt in range(attempts):
        try:
            return action()
        except errors:
            if attempt == attempts - 1:
                raise
            time.sleep(0.1 * (attempt + 1))
    raise AssertionError("unreachable")


class RatingRefused(Exception):
    """A rating the survey does not accept: ``status`` is the HTTP status, the message says why."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


class TooEarly(RatingRefused):
    """A rating sooner than the clip could have been watched: ``wait_s`` seconds too soon."""

    def __init__(self, wait_s: float) -> None:
        super().__init__("please watch the whole clip before you answer.", 425)
        self.wait_s = wait_s


def break_due(position: int, n_trials: int, every: int) -> bool:
    """Whether a pause screen comes before the trial at ``position`` (0-based) of ``n_trials``,
    with one every ``every`` clips (0: none)."""
    return every > 0 and 0 < position < n_trials and position % every == 0


def stamp_before(seconds: float) -> str:
    """The :func:`now` stamp of ``seconds`` ago."""
    earlier = datetime.now(timezone.utc) - timedelta(seconds=seconds)
    return earlier.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def token_digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def seconds_between(start: str, end: str) -> float:
    """Seconds from one :func:`now` stamp to another."""
    parse = datetime.fromisoformat
    return (parse(end.replace("Z", "+00:00")) - parse(start.replace("Z", "+00:00"))).total_seconds()


@dataclass(frozen=True)
class Rating:
    position: int
    clip_id: str
    rating: int
    response_ms: int | None = None
    plays: int = 0
    watched_s: float | None = None
    stalls: int = 0
    play_error: str = ""


class Store:
    """Every read and write of the survey, each one transaction."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.postgres = engine.dialect.name == "postgresql"

    # -- set-up -----------------------------------------------------------------------------
    def create(self, config: SurveyConfig) -> None:
        """Create the tables (once) and record the study and its clips; refuse another study."""
        # several workers may start at once: creating the tables or recording the same clips
        _retried(lambda: metadata.create_all(self.engine), sa.exc.SQLAlchemyError)
        inspector = sa.inspect(self.engine)
        for table in (clips, participants, trials):
            columns = {c["name"] for c in inspector.get_columns(table.name)}
            missing = sorted({c.name for c in table.columns} - columns)
            if missing:
                raise InputError(
                    f"the database was made by an older m2p-eval (its {table.name} lack "
                    f"{', '.join(missing)}); export its ratings with that version, and use a new "
                    "--db for this one."
                )
        study = f"{config.study.name} (seed {config.study.seed})"
        held = self.setting("study", study)
        if held != study:
            raise InputError(
                f"the database holds the study {held!r}, not {study!r}; use another --db."
            )
        _retried(lambda: self._record_clips(config), sa.exc.IntegrityError)
        self.put_setting("replays", str(config.survey.replays))  # for export: what it allowed
        self.put_setting("design", config.study.design)

    def _record_clips(self, config: SurveyConfig) -> None:
        with self.engine.begin() as conn:
            known = {row.clip_id: row for row in conn.execute(sa.select(clips))}
            for clip in config.clips.values():
                row = known.get(clip.clip_id)
                record = _clip_record(clip)
                if row is None:
                    conn.execute(sa.insert(clips).values(**record))
                elif any(getattr(row, key) != value for key, value in record.items()):
                    changed = row.sha256 != record["sha256"] or row.kind != record["kind"]
                    if changed and self._rated(conn, clip.clip_id):
                        raise InputError(
                            f"clip {clip.clip_id} changed since participants rated it; keep the "
                            "rendered stimuli of a running study, or start a new database."
                        )
                    conn.execute(
                        sa.update(clips).where(clips.c.clip_id == clip.clip_id).values(**record)
                    )
            sides = {row.clip_id: dict(row._mapping) for row in conn.execute(sa.select(clip_sides))}
            for clip in config.clips.values():
                record = _side_record(clip)
                if not clip.right_condition or sides.get(clip.clip_id) == record:
                    continue
                if clip.clip_id in sides:
                    where = clip_sides.c.clip_id == clip.clip_id
                    conn.execute(sa.update(clip_sides).where(where).values(**record))
                else:
                    conn.execute(sa.insert(clip_sides).values(**record))
            gone = set(known) - set(config.clips)
            started = conn.execute(sa.select(sa.func.count()).select_from(participants)).scalar()
            if gone and started:
                raise InputError(
                    f"{len(gone)} clip(s) that participants were given are no longer in "
                    f"{config.manifest_path}; a running study's stimuli cannot change."
                )

    def _rated(self, conn: Connection, clip_id: str) -> bool:
        query = sa.select(sa.func.count()).select_from(ratings).where(ratings.c.clip_id == clip_id)
        return bool(conn.execute(query).scalar())

    def read_setting(self, key: str) -> str | None:
        with self.engine.begin() as conn:
            return conn.execute(sa.select(meta.c.value).where(meta.c.key == key)).scalar()

    def put_setting(self, key: str, value: str) -> None:
        """Store ``value`` under ``key``, replacing what was there (every worker writes the same)."""
        with self.engine.begin() as conn:
            updated = conn.execute(sa.update(meta).where(meta.c.key == key).values(value=value))
            if not updated.rowcount:
                try:
                    with conn.begin_nested():
                        conn.execute(sa.insert(meta).values(key=key, value=value))
                except sa.exc.IntegrityError:
                    pass  # another worker inserted it at the same moment

    def setting(self, key: str, default: str) -> str:
        """The stored value of ``key``, storing ``default`` first if there is none (race-free)."""
        value = self.read_setting(key)
        if value is not None:
            return value
        try:
            with self.engine.begin() as conn:
                conn.execute(sa.insert(meta).values(key=key, value=default))
        except sa.exc.IntegrityError:
            pass  # another worker stored its default first: that one holds
        return self.read_setting(key)

    # -- participants --------------------------------------------------------------------------
    def enrol(
        self,
        config: SurveyConfig,
        draw: Callable[[int], list[Clip]],
        participant_id: str,
        language: str,
        prolific: dict[str, str],
        user_agent: str,
    ) -> str:
        """Store a new participant and their order, ``draw(slot)``; returns the id (an existing
        one for a known Prolific id, so a double submission does not enrol twice).

        With balanced subsets the slot is the lowest one no counted participant holds (those who
        rated something or were seen lately: :meth:`counted_participants`), so that a dropped
        participant's subset goes to the next one; else 0."""
        stamp = now()
        code = config.survey.completion_code or f"M2P-{secrets.token_hex(4).upper()}"
        try:
            with self.engine.begin() as conn:
                if config.survey.max_participants or config.survey.clips_per_participant:
                    self._serialise(conn)
                if config.survey.max_participants:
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
            return existing
        return participant_id

    def _serialise(self, conn: Connection) -> None:
        """One enrolment at a time decides: Postgres locks the study's row; SQLite's write
        transactions queue anyway (BEGIN IMMEDIATE)."""
        if self.postgres:
            conn.execute(sa.select(meta).where(meta.c.key == "study").with_for_update())

    def _check_capacity(self, conn: Connection, config: SurveyConfig) -> None:
        """Raise EnrolmentClosed when ``max_participants`` count: those who rated something or
        were seen within ``release_unrated_after_min``."""
        if self.counted_participants(conn, config) >= config.survey.max_participants:
            raise EnrolmentClosed()

    @staticmethod
    def _counted(config: SurveyConfig) -> sa.ColumnElement[bool]:
        """Who counts: rated something, or was seen within ``release_unrated_after_min``."""
        rated = sa.select(ratings.c.participant_id).distinct()
        cutoff = stamp_before(60 * config.survey.release_unrated_after_min)
        return sa.or_(
            participants.c.participant_id.in_(rated), participants.c.last_seen_at >= cutoff
        )

    def counted_participants(self, conn: Connection, config: SurveyConfig) -> int:
        query = sa.select(sa.func.count()).select_from(participants).where(self._counted(config))
        return int(conn.execute(query).scalar())

    def _free_slot(self, conn: Connection, config: SurveyConfig) -> int:
        """The lowest balanced-subset slot that no counted participant holds."""
        query = (
            sa.select(assignments.c.slot)
            .join(participants, participants.c.participant_id == assignments.c.participant_id)
            .where(self._counted(config))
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
            return self.counted_participants(conn, config) < config.survey.max_participants

    # -- the experimenter's switches and record ----------------------------------------------
    def enrolment_paused(self) -> bool:
        """Whether the experimenter has closed enrolment (the admin view's switch)."""
        return self.read_setting("enrolment") == "closed"

    def set_enrolment(self, is_open: bool) -> None:
        self.put_setting("enrolment", "open" if is_open else "closed")
        self.log_admin("enrolment_reopened" if is_open else "enrolment_closed")

    def log_admin(self, action: str) -> None:
        """Record an experimenter's action (a key of the admin texts' ``log_*``)."""
        with self.engine.begin() as conn:
            conn.execute(sa.insert(admin_events).values(at=now(), action=action[:64]))

    def admin_log(self) -> list[sa.Row]:
        """What the experimenter did (enrolment switched, means shown), oldest first."""
        with self.engine.begin() as conn:
            return conn.execute(sa.select(admin_events).order_by(admin_events.c.event_id)).all()

    # -- the experimenter's sessions -------------------------------------------------------
    def start_admin_session(self, token: str) -> str:
        """A new admin session's id; sessions ended over a day ago are deleted on the way."""
        session_id = secrets.token_urlsafe(32)
        with self.engine.begin() as conn:
            conn.execute(
                sa.delete(admin_sessions).where(admin_sessions.c.ended_at < stamp_before(86_400))
            )
            conn.execute(
                sa.insert(admin_sessions).values(
                    session_id=session_id, token_sha256=token_digest(token), started_at=now()
                )
            )
        return session_id

    def admin_session_valid(self, session_id: str, token: str) -> bool:
        """An admin session holds while not ended and made with today's admin token."""
        with self.engine.begin() as conn:
            row = conn.execute(
                sa.select(admin_sessions).where(admin_sessions.c.session_id == session_id)
            ).first()
        return (
            row is not None
            and row.ended_at is None
            and hmac.compare_digest(row.token_sha256, token_digest(token))
        )

    def end_admin_session(self, session_id: str) -> None:
        with self.engine.begin() as conn:
            conn.execute(
                sa.update(admin_sessions)
                .where(
                    admin_sessions.c.session_id == session_id, admin_sessions.c.ended_at.is_(None)
                )
                .values(ended_at=now())
            )

    def login_failures_since(self, address: str, seconds: float) -> int:
        """Wrong admin tokens from ``address`` within ``seconds``; older ones, which no longer
        count, are deleted on the way (from every address), so the table stays small."""
        with self.engine.begin() as conn:
            conn.execute(
                sa.delete(login_failures).where(login_failures.c.at < stamp_before(seconds))
            )
            query = (
                sa.select(sa.func.count())
                .select_from(login_failures)
                .where(
                    login_failures.c.address == address,
                    login_failures.c.at >= stamp_before(seconds),
                )
            )
            return int(conn.execute(query).scalar())

    def record_login_failure(self, address: str) -> None:
        with self.engine.begin() as conn:
            conn.execute(sa.insert(login_failures).values(address=address[:64], at=now()))

    def find_prolific(self, prolific_pid: str) -> str | None:
        if not prolific_pid:
            return None
        with self.engine.begin() as conn:
            return conn.execute(
                sa.select(participants.c.participant_id).where(
                    participants.c.prolific_pid == prolific_pid
                )
            ).scalar()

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

    def set_step(
        self, participant_id: str, step: str, answers: dict[str, str] | None = None
    ) -> None:
        values = {"step": step, "last_seen_at": now()}
        if answers is not None:
            values["answers"] = json.dumps(answers, ensure_ascii=False, sort_keys=True)
        self._update_participant(participant_id, **values)

    def clip_downloaded(self, participant_id: str, clip_id: str) -> None:
        """Count a download of a participant's clip from its first byte (a start or a restart;
        the preload of the next clip counts too, and a replay from the browser's cache not)."""
        with self.engine.begin() as conn:
            conn.execute(
                sa.update(trials)
                .where(trials.c.participant_id == participant_id, trials.c.clip_id == clip_id)
                .values(
                    clip_downloads=trials.c.clip_downloads + 1,
                    clip_first_requested_at=sa.func.coalesce(
                        trials.c.clip_first_requested_at, now()
                    ),
                )
            )

    def sound_failed(self, participant_id: str, screened_after: int) -> bool:
        """Count a wrong sound-check answer; returns whether the participant is now screened
        out (``screened_after`` wrong answers)."""
        with self.engine.begin() as conn:
            conn.execute(
                sa.update(participants)
                .where(participants.c.participant_id == participant_id)
                .values(sound_failures=participants.c.sound_failures + 1, last_seen_at=now())
            )
            failures = conn.execute(
                sa.select(participants.c.sound_failures).where(
                    participants.c.participant_id == participant_id
                )
            ).scalar()
            if failures >= screened_after:
                conn.execute(
                    sa.update(participants)
                    .where(participants.c.participant_id == participant_id)
                    .values(step="screened")
                )
        return failures >= screened_after

    def end_break(self, participant_id: str) -> None:
        """The participant ends their pause: back to the trials (the pause's end is recorded)."""
        stamp = now()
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
        participant (RatingRefused 429 after that); returns (study complete, reports left)."""
        with self.engine.begin() as conn:
            person, trial = self._locked_trial(conn, participant_id, position)
            if person.step != "trials" or position != person.position:
                raise RatingRefused("that is not the current trial; reload the page.", 409)
            if trial is None or trial.clip_id != clip_id:
                raise RatingRefused("that clip is not this participant's trial.", 403)
            made = _reports_made(conn, participant_id)
            if made >= allowed:
                raise RatingRefused(f"at most {allowed} video reports are allowed.", 429)
            stamp = now()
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

    def report_rows(self) -> list[sa.Row]:
        """Every "the video does not play" report with its clip's kind (a reported attention
        check counts as failed, so reporting cannot skip one)."""
        with self.engine.begin() as conn:
            return conn.execute(
                sa.select(video_reports, clips.c.kind).join(
                    clips, clips.c.clip_id == video_reports.c.clip_id
                )
            ).all()

    def set_language(self, participant_id: str, language: str) -> None:
        self._update_participant(participant_id, language=language)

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
            stamp = now()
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
    ) -> bool:
        """Store one rating and move the participant on; returns whether the study is complete.

        A resubmission of a stored rating (same trial, clip and answer) is accepted again and
        changes nothing; anything else that is not the participant's current trial is refused,
        and so is a rating that comes sooner than ``min_watch_s`` seconds after the server first
        served the trial's page (:class:`TooEarly`; counted in the trial's ``early_ratings``).
        Every ``break_every`` clips the participant goes to a pause screen (step ``break``).
        """
        if rating.rating not in range(1, 6):
            raise RatingRefused("rating must be a whole number from 1 to 5.")
        # a concurrent duplicate fails on the unique keys; the next pass sees it as stored
        try:
            return _retried(
                lambda: self._rate(participant_id, rating, min_watch_s, break_every),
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
        their trial at ``position`` (None if there is none); RatingRefused if no such person."""
        query = _person(participant_id)
        if self.postgres:
            query = query.with_for_update()
        person = conn.execute(query).first()
        if person is None:
            raise RatingRefused("no such participant; start the study from its link.", 403)
        trial = conn.execute(
            sa.select(trials).where(
                trials.c.participant_id == participant_id, trials.c.position == position
            )
        ).first()
        return person, trial

    def _rate(
        self, participant_id: str, rating: Rating, min_watch_s: float, break_every: int
    ) -> bool:
        with self.engine.begin() as conn:
            person, trial = self._locked_trial(conn, participant_id, rating.position)
            if trial is None or trial.clip_id != rating.clip_id:
                raise RatingRefused("that clip is not this participant's trial.", 403)
            stored = conn.execute(
                sa.select(ratings).where(
                    ratings.c.participant_id == participant_id,
                    ratings.c.position == rating.position,
                )
            ).first()
            if stored is not None:
                if stored.rating != rating.rating:
                    raise RatingRefused(
                        "this trial was already rated; the first answer is kept.", 409
                    )
                return person.step == "done"
            if person.step != "trials" or rating.position != person.position:
                raise RatingRefused(
                    f"trial {rating.position + 1} is not the current one "
                    f"(trial {person.position + 1}); reload the page.",
                    409,
                )
            stamp = now()
            if trial.presented_at is None:
                raise TooEarly(min_watch_s)  # never served: nobody watched it
            waited_s = seconds_between(trial.presented_at, stamp)
            if waited_s < min_watch_s:
                raise TooEarly(min_watch_s - waited_s)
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
                )
            )
            return _advance(conn, person, stamp, break_every)

    # -- the experimenter's view ------------------------------------------------------------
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


def check_passed(rating: int, answers: str) -> bool:
    """Whether ``rating`` answers an attention check whose right answers are ``answers``
    ("2" or "4,5", as stored)."""
    return rating in {int(a) for a in answers.split(",") if a.strip()}


def _person(participant_id: str) -> sa.Select:
    return sa.select(participants).where(participants.c.participant_id == participant_id)


def _clip_record(clip: Clip) -> dict[str, str]:
    return {
        "clip_id": clip.clip_id,
        "kind": clip.kind,
        "piece": clip.piece,
        "condition": clip.condition,
        "performer": clip.performer,
        "take": clip.take,
        "file": str(clip.path),
        "sha256": clip.sha256,
        "answers": ",".join(str(a) for a in clip.answers),
        "duration_s": clip.duration_s,
    }


def _side_record(clip: Clip) -> dict[str, str]:
    return {
        "clip_id": clip.clip_id,
        "right_condition": clip.right_condition,
        "left_source": clip.left_source,
        "right_source": clip.right_source,
    }
