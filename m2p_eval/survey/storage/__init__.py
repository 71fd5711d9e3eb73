"""The survey's database: participants, their stored order of clips, and one row per rating.

SQLAlchemy Core with parameterised statements only. SQLite (WAL, every transaction ``BEGIN
IMMEDIATE`` so concurrent workers queue instead of failing) by default, PostgreSQL by URL
(``postgresql+psycopg://user@host/db``). One module a concern:

- :mod:`.tables`: the 13 tables (the schema);
- :mod:`.engine`: the engine, retries after a concurrent write, the settings of ``meta``;
- :mod:`.clock`: the clock every time rule reads (a :class:`ManualClock` in tests);
- :mod:`.errors`: what the survey refuses (too early, out of order, study full, ...);
- :mod:`.study`: the tables made and the study's clips recorded;
- :mod:`.enrolment`: new participants, their slots, the study's capacity;
- :mod:`.progress`: a participant's trials, ratings, pauses and reports;
- :mod:`.admin`: the experimenter's switch, log, sessions and failed sign-ins;
- :mod:`.queries`: what the monitor and the export read;
- :mod:`.store`: the :class:`Store` that holds them all.
"""

from m2p_eval.survey.storage.clock import (
    Clock,
    ManualClock,
    now,
    seconds_between,
    stamp,
    stamp_before,
    system_clock,
)
from m2p_eval.survey.storage.engine import make_engine, retried
from m2p_eval.survey.storage.errors import (
    AlreadyRated,
    ClipNotServed,
    EnrolmentClosed,
    InvalidRequest,
    OutOfOrder,
    RateLimited,
    ReportsUsedUp,
    SurveyRefusal,
    TooEarly,
    UnknownParticipant,
    WrongClip,
)
from m2p_eval.survey.storage.progress import Rating, break_due
from m2p_eval.survey.storage.queries import check_passed
from m2p_eval.survey.storage.store import Store
from m2p_eval.survey.storage.tables import (
    admin_events,
    admin_sessions,
    assignments,
    breaks,
    clip_sides,
    clips,
    enrolments,
    login_failures,
    meta,
    metadata,
    participants,
    ratings,
    trials,
    video_reports,
)

__all__ = [
    "AlreadyRated",
    "ClipNotServed",
    "Clock",
    "EnrolmentClosed",
    "InvalidRequest",
    "ManualClock",
    "OutOfOrder",
    "RateLimited",
    "Rating",
    "ReportsUsedUp",
    "Store",
    "SurveyRefusal",
    "TooEarly",
    "UnknownParticipant",
    "WrongClip",
    "admin_events",
    "admin_sessions",
    "assignments",
    "break_due",
    "breaks",
    "check_passed",
    "clip_sides",
    "clips",
    "enrolments",
    "login_failures",
    "make_engine",
    "meta",
    "metadata",
    "now",
    "participants",
    "ratings",
    "retried",
    "seconds_between",
    "stamp",
    "stamp_before",
    "system_clock",
    "trials",
    "video_reports",
]
