"""The survey's 13 tables (SQLAlchemy Core). Their columns are the database's schema: an
existing ``survey.sqlite`` must keep working, so a column is only ever added, never renamed."""

from __future__ import annotations

import sqlalchemy as sa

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
    # the reading pages' times (screening's reading floor): the consent page first served (from
    # the session; enrolment, ``started_at``, is its end), the instructions first served and left
    sa.Column("consent_shown_at", sa.String(32), nullable=True),
    sa.Column("instructions_shown_at", sa.String(32), nullable=True),
    sa.Column("instructions_done_at", sa.String(32), nullable=True),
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
    # the bytes of the clip served to the participant (storage.served's interval set), and
    # when they first made the whole file (a rating needs it under the watch check)
    sa.Column("clip_bytes_served", sa.Text, nullable=False, default=""),
    sa.Column("clip_served_at", sa.String(32), nullable=True),
    # whole-file answers to requests no media element makes (no Range, no Sec-Fetch-Dest video)
    sa.Column("clip_plain_requests", sa.Integer, nullable=False, default=0),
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
    # the trial page's reloads in the tab that answered (the browser's navigation type): Back,
    # another tab and a hand-off between tabs are servings (trials.page_loads), not reloads
    sa.Column("reloads", sa.Integer, nullable=False, default=0),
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
#: Enrolments per network address, for ``enrolments_per_minute``; deleted after the minute.
enrolments = sa.Table(
    "enrolments",
    metadata,
    sa.Column("enrolment_id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("address", sa.String(64), nullable=False, index=True),
    sa.Column("at", sa.String(32), nullable=False),
)
