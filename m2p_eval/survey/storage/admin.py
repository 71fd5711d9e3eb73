"""The experimenter's side of the store: the enrolment switch, the record of what they did,
their signed-in sessions (ended at sign-out or when the admin token changes) and the wrong
tokens counted per address, all timed by the store's clock."""

from __future__ import annotations

import hashlib
import hmac
import secrets

import sqlalchemy as sa

from m2p_eval.survey.storage.engine import StoreBase
from m2p_eval.survey.storage.errors import RateLimited
from m2p_eval.survey.storage.tables import admin_events, admin_sessions, login_failures

#: Ended admin sessions are deleted this long after their end (seconds).
ENDED_SESSIONS_KEPT_S = 86_400


def token_digest(token: str) -> str:
    """The SHA-256 of an admin token, as kept with each admin session."""
    return hashlib.sha256(token.encode()).hexdigest()


class AdminRecords(StoreBase):
    """Enrolment switch, admin log, admin sessions and failed sign-ins."""

    def enrolment_paused(self) -> bool:
        """Whether the experimenter has closed enrolment (the admin view's switch)."""
        return self.read_setting("enrolment") == "closed"

    def set_enrolment(self, is_open: bool) -> None:
        self.put_setting("enrolment", "open" if is_open else "closed")
        self.log_admin("enrolment_reopened" if is_open else "enrolment_closed")

    def log_admin(self, action: str) -> None:
        """Record an experimenter's action (a key of the admin texts' ``log_*``)."""
        with self.engine.begin() as conn:
            conn.execute(sa.insert(admin_events).values(at=self.now(), action=action[:64]))

    def admin_log(self) -> list[sa.Row]:
        """What the experimenter did (enrolment switched, means shown), oldest first."""
        with self.engine.begin() as conn:
            return conn.execute(sa.select(admin_events).order_by(admin_events.c.event_id)).all()

    def start_admin_session(self, token: str) -> str:
        """A new admin session's id; sessions ended over a day ago are deleted on the way."""
        session_id = secrets.token_urlsafe(32)
        with self.engine.begin() as conn:
            old = admin_sessions.c.ended_at < self.stamp_before(ENDED_SESSIONS_KEPT_S)
            conn.execute(sa.delete(admin_sessions).where(old))
            conn.execute(
                sa.insert(admin_sessions).values(
                    session_id=session_id, token_sha256=token_digest(token), started_at=self.now()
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
                .values(ended_at=self.now())
            )

    def login_failures_since(self, address: str, seconds: float) -> int:
        """Wrong admin tokens from ``address`` within ``seconds``; older ones, which no longer
        count, are deleted on the way (from every address), so the table stays small."""
        cutoff = self.stamp_before(seconds)
        with self.engine.begin() as conn:
            conn.execute(sa.delete(login_failures).where(login_failures.c.at < cutoff))
            query = (
                sa.select(sa.func.count())
                .select_from(login_failures)
                .where(login_failures.c.address == address, login_failures.c.at >= cutoff)
            )
            return int(conn.execute(query).scalar())

    def check_login_allowed(self, address: str, failures: int, window_s: float) -> None:
        """Raise :class:`RateLimited` when ``address`` gave ``failures`` wrong tokens within
        the last ``window_s`` seconds."""
        if self.login_failures_since(address, window_s) >= failures:
            raise RateLimited(window_s)

    def record_login_failure(self, address: str) -> None:
        with self.engine.begin() as conn:
            conn.execute(sa.insert(login_failures).values(address=address[:64], at=self.now()))
