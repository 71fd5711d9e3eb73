"""The participant's way through the study, one page a step: consent, about you, instructions,
the sound check, the trials (the rating and report endpoints), pauses, and the end.

A participant's place is kept on the server (the participants table) and found through a signed
session cookie or their Prolific id, so a reload or a new tab lands on the same trial. A session
found by the Prolific id alone (another browser) resumes the trials but is never shown the
completion code: anyone who knows the id could open it. Nothing a participant's browser receives
names a piece, condition, performer or take: clips are addressed by random ids only.
"""

from __future__ import annotations

import re

from flask import (
    Blueprint,
    Response,
    current_app,
    g,
    redirect,
    request,
    session,
    url_for,
)
from sqlalchemy import Row

from m2p_eval.study.schema import DIVIDER_PX
from m2p_eval.survey.order import draw_sequence, participant_id_for
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import (
    EnrolmentClosed,
    InvalidRequest,
    RateLimited,
    Rating,
    SurveyRefusal,
    TooEarly,
    UnknownParticipant,
)
from m2p_eval.survey.web import error_page, json_error, json_object, page, refusal, text

bp = Blueprint("participant", __name__)
bp.register_error_handler(SurveyRefusal, refusal)

PROLIFIC_KEYS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
#: Prolific's participant ids: 24 hexadecimal digits (checked where ``require_prolific``).
PROLIFIC_PID_FORM = re.compile(r"[0-9a-fA-F]{24}")
#: The session key naming the participant this browser found by Prolific id alone.
RESUMED_BY_PID = "resumed_by_pid"
#: The page (endpoint) of each step a participant can be at.
STEP_PAGES = {
    "about": "participant.about",
    "instructions": "participant.instructions",
    "sound": "participant.sound",
    "trials": "participant.trial",
    "break": "participant.pause",
    "done": "participant.done",
    "screened": "participant.screened",
}
#: The session key holding when the consent page was first served to this browser.
CONSENT_SHOWN = "consent_shown_at"
#: Wrong answers to the sound check before a participant is screened out.
SOUND_TRIES = 2


def _participant() -> Row | None:
    """The signed-in participant's row, or None (a stale cookie is forgotten)."""
    participant_id = session.get("pid")
    if not participant_id:
        return None
    person = survey_state().store.participant(participant_id)
    if person is None:
        session.pop("pid", None)
    return person


def _to_step(person: Row) -> Response:
    if person.step == "done":  # a finished participant who comes back
        return redirect(url_for("participant.done", again=1))
    return redirect(url_for(STEP_PAGES[person.step]))


def _at_step(step: str) -> tuple[Row | None, Response | None]:
    """The signed-in participant if they are at ``step``, else the redirect to where they are
    (consent when nobody is signed in): ``(person, None)`` or ``(None, response)``."""
    person = _participant()
    if person is None:
        return None, redirect(url_for("participant.consent"))
    if person.step != step:
        return None, _to_step(person)
    return person, None


def _closed(kind: str, status: int):
    return page("closed.html", status, heading=g.t[f"{kind}_heading"], body=g.t[f"{kind}_body"])


def _enrolment_closed():
    """The page that turns a new participant away, or None: no Prolific id where one is
    required, or the study full (``max_participants``)."""
    state = survey_state()
    if state.config.survey.require_prolific and not session.get("prolific", {}).get("PROLIFIC_PID"):
        return _closed("prolific_required", 403)
    if state.store.enrolment_paused():
        return _closed("study_closed", 403)
    if not state.store.enrolment_open(state.config):
        return _closed("study_full", 403)
    return None


def _prolific_link() -> dict[str, str]:
    """The link's Prolific parameters; none where ``require_prolific`` and the id lacks
    Prolific's form (:data:`PROLIFIC_PID_FORM`), so a made-up id enrols nobody."""
    prolific = {k: request.args[k][:100] for k in PROLIFIC_KEYS if request.args.get(k)}
    pid = prolific.get("PROLIFIC_PID", "")
    if survey_state().config.survey.require_prolific and not PROLIFIC_PID_FORM.fullmatch(pid):
        return {}
    return prolific


@bp.get("/")
def consent():
    prolific = _prolific_link()
    if prolific or request.args.get("PROLIFIC_PID"):
        session["prolific"] = prolific  # a bad id under require_prolific forgets an earlier one
    person = _participant()
    pid = prolific.get("PROLIFIC_PID")
    if person is not None and pid and person.prolific_pid != pid:
        session.pop("pid", None)  # another Prolific participant on this browser
        person = None
    if person is None and pid:
        found = survey_state().store.find_prolific(pid)
        if found:  # no cookie of theirs: the trials resume, the completion code stays hidden
            session["pid"] = found
            session[RESUMED_BY_PID] = found
            session.permanent = True
            person = _participant()
    if person is not None:
        return _to_step(person)
    closed = _enrolment_closed()
    if closed:
        return closed
    # the reading of the consent starts with its first serving to this browser (screening)
    session.setdefault(CONSENT_SHOWN, survey_state().store.now())
    return page("consent.html")


@bp.post("/consent")
def agree():
    person = _participant()
    if person is not None:
        return _to_step(person)
    closed = _enrolment_closed()
    if closed:
        return closed
    if request.form.get("agree") != "yes":
        return page("consent.html", 400, error=g.t["must_agree"])
    config = survey_state().config
    prolific = session.get("prolific", {})
    participant_id = participant_id_for(
        config, prolific.get("PROLIFIC_PID", "") if config.survey.ids_from_prolific else ""
    )
    try:
        participant_id, new = survey_state().store.enrol(
            config,
            lambda slot: draw_sequence(config, participant_id, slot),
            participant_id,
            g.lang,
            prolific,
            request.headers.get("User-Agent", ""),
            request.remote_addr or "-",
            consent_shown_at=session.get(CONSENT_SHOWN),
        )
    except EnrolmentClosed:
        return _closed("study_full", 403)
    except RateLimited:
        return _closed("too_many_enrolments", 429)
    if new:
        session.pop(RESUMED_BY_PID, None)
    else:  # enrolled meanwhile, perhaps in another browser: as if found by the id alone
        session[RESUMED_BY_PID] = participant_id
    session.pop(CONSENT_SHOWN, None)
    session["pid"] = participant_id
    session.permanent = True
    return redirect(url_for("participant.about"))


@bp.route("/about", methods=["GET", "POST"])
def about():
    person, elsewhere = _at_step("about")
    if elsewhere:
        return elsewhere
    questions = survey_state().config.survey.questions
    if request.method == "GET":
        return page("about.html", questions=questions, values={}, errors={})
    values, errors = {}, {}
    for question in questions:
        value = request.form.get(question.question_id, "").strip()
        if question.kind == "choice" and value and value not in dict(question.options):
            errors[question.question_id] = g.t["required_answer"]
            value = ""
        if question.kind == "text":
            value = value[:1000]
        if question.required and not value:
            errors[question.question_id] = g.t["required_answer"]
        values[question.question_id] = value
    if errors:
        return page("about.html", 400, questions=questions, values=values, errors=errors)
    survey_state().store.set_step(person.participant_id, "instructions", values)
    return redirect(url_for("participant.instructions"))


@bp.route("/instructions", methods=["GET", "POST"])
def instructions():
    person, elsewhere = _at_step("instructions")
    if elsewhere:
        return elsewhere
    store = survey_state().store
    if request.method == "POST":  # the reading ends (a POST never served the page read nothing)
        sound_check = survey_state().config.survey.sound_check
        store.set_step(
            person.participant_id,
            "sound" if sound_check else "trials",
            stamps=("instructions_shown_at", "instructions_done_at"),
        )
        return redirect(url_for("participant.sound" if sound_check else "participant.trial"))
    store.page_shown(person.participant_id, "instructions_shown_at")
    return page("instructions.html")


@bp.get("/trial")
def trial():
    state = survey_state()
    person, current, next_clip, reported = state.store.current_trial(session.get("pid", ""))
    if person is None:
        session.pop("pid", None)
        return redirect(url_for("participant.consent"))
    if current is None:
        if person.step == "trials":  # every trial rated but not marked done: cannot happen
            return error_page(text("error_no_trial"), 500)
        return _to_step(person)
    config = state.config
    n_practice = config.n_practice
    label = (
        g.t["practice_label"]
        if current.position < n_practice
        else g.t["trial_label"].format(
            n=current.position - n_practice + 1, total=person.n_trials - n_practice
        )
    )
    minutes = round(config.seconds_left(current.position, person.n_trials) / 60)
    shown = url_for("media.clip", clip_id=config.shown_as(current.clip_id, g.lang))
    width, height = config.study.clip_size_px
    return page(
        "trial.html",
        label=label,
        time_left=g.t["time_left"].format(minutes=minutes)
        if minutes >= 1
        else g.t["time_left_short"],
        reports_left=max(0, config.survey.max_video_reports - reported),
        position=current.position,
        clip=current.clip_id,
        src=shown,
        next_src=url_for("media.clip", clip_id=config.shown_as(next_clip, g.lang))
        if next_clip
        else "",
        replays=config.survey.replays,
        progress=round(100 * current.position / max(person.n_trials, 1)),
        side_by_side=config.side_by_side,
        ratio=f"{width / height:.5f}",  # the clip's shape: its box sized before its first frame
        # a side-by-side clip's halves, shown stacked on a phone held upright
        divider=DIVIDER_PX,
        half_width=(width - DIVIDER_PX) // 2,
        half_height=height,
    )


@bp.post("/rate")
def rate():
    """One answer, as JSON; refusals answer with their kind (see :mod:`m2p_eval.survey.web`)."""
    participant_id = session.get("pid")
    if not participant_id:
        message = "no participant in this session; open the study's link again."
        return json_error(message, UnknownParticipant.kind)
    data = json_object("position, clip and rating")
    rating = _parse_rating(data)
    config = survey_state().config
    min_watch_s = config.min_watch_s(rating.clip_id) if rating.clip_id in config.clips else 0.0
    try:  # one transaction: the trial, the server's clock (watched long enough), the rest
        done = survey_state().store.rate(
            participant_id,
            rating,
            min_watch_s,
            config.break_every,
            need_clip=config.survey.min_watch_fraction > 0,  # the watch check: all of the clip
        )
    except TooEarly as early:
        current_app.logger.warning(
            "refused a rating (%s; %.1f s to wait; participant %s, trial %d)",
            early.kind,
            early.wait_s,
            participant_id,
            rating.position,
        )
        raise
    return {"ok": True, "next": url_for("participant.done" if done else "participant.trial")}


@bp.post("/report")
def report():
    """ "The video does not play": recorded with what the player knew, the clip skipped
    (at most ``max_video_reports`` a participant)."""
    participant_id = session.get("pid")
    if not participant_id:
        return json_error("no participant in this session.", UnknownParticipant.kind)
    data = json_object("position and clip")
    config = survey_state().config
    position = _whole(data, "position", 0, 100_000, required=True)
    clip = _clip_id(data)
    details = data.get("details") or ""
    if not isinstance(details, str):
        raise InvalidRequest("details must be text.")
    details = "".join(ch for ch in details if ch.isprintable())
    done, left = survey_state().store.report_video(
        participant_id, position, clip, details, config.survey.max_video_reports, config.break_every
    )
    current_app.logger.warning(
        "video reported as not playing (participant %s, trial %d): %s",
        participant_id,
        position,
        details[:100],
    )
    following = url_for("participant.done" if done else "participant.trial")
    return {"ok": True, "left": left, "next": following}


@bp.route("/break", methods=["GET", "POST"])
def pause():
    """A pause screen every ``break_every`` clips: the participant ends it."""
    person, elsewhere = _at_step("break")
    if elsewhere:
        return elsewhere
    if request.method == "POST":
        survey_state().store.end_break(person.participant_id)
        return redirect(url_for("participant.trial"))
    config = survey_state().config
    n_practice = min(config.n_practice, person.position)
    return page(
        "break.html",
        done=person.position - n_practice,
        total=person.n_trials - config.n_practice,
        progress=round(100 * person.position / max(person.n_trials, 1)),
    )


@bp.get("/done")
def done():
    person = _participant()
    if person is None:
        return redirect(url_for("participant.consent"))
    if person.step != "done":
        return redirect(url_for(STEP_PAGES[person.step]))
    if session.get(RESUMED_BY_PID) == person.participant_id:  # found by Prolific id alone
        return page("done.html", code="", url="", again=True)
    url = survey_state().config.survey.completion_url.replace("{code}", person.completion_code)
    return page(
        "done.html",
        code=person.completion_code,
        url=url,
        again=request.args.get("again") is not None,
    )


@bp.route("/sound", methods=["GET", "POST"])
def sound():
    """Before the practice: how many notes? Right: on to the trials; wrong: another version;
    wrong SOUND_TRIES times: screened out, with the screened-out code."""
    person, elsewhere = _at_step("sound")
    if elsewhere:
        return elsewhere
    versions = survey_state().config.sounds
    start = int(person.participant_id, 16) % len(versions)  # each participant's own first
    version = versions[(start + person.sound_failures) % len(versions)]
    if request.method == "GET":
        src = url_for("media.clip", clip_id=version.clip_id)
        return page("sound.html", src=src, wrong=person.sound_failures > 0)
    answer = request.form.get("count", "")
    store = survey_state().store
    if answer.isdigit() and int(answer) in version.answers:
        store.set_step(person.participant_id, "trials")
        return redirect(url_for("participant.trial"))
    if store.sound_failed(person.participant_id, SOUND_TRIES):
        return redirect(url_for("participant.screened"))
    return redirect(url_for("participant.sound"))


@bp.get("/screened")
def screened():
    person, elsewhere = _at_step("screened")
    if elsewhere:
        return elsewhere
    config = survey_state().config
    code = config.survey.screened_code
    return page("screened.html", code=code, url=config.survey.screened_url.replace("{code}", code))


def _whole(data: dict, key: str, low: int, high: int, required: bool = False) -> int | None:
    value = data.get(key)
    if value is None and not required:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise InvalidRequest(f"{key} must be a whole number from {low} to {high}.")
    return value


def _clip_id(data: dict) -> str:
    clip = data.get("clip")
    if not isinstance(clip, str) or not clip.isalnum() or len(clip) > 32:
        raise InvalidRequest("clip must be the id of the clip shown.")
    return clip


def _parse_rating(data: dict) -> Rating:
    """A rating POST's fields, each checked; InvalidRequest names the first that is wrong."""
    clip = _clip_id(data)
    watched = data.get("watched_s")
    if watched is not None and (
        isinstance(watched, bool) or not isinstance(watched, (int, float)) or not 0 <= watched < 1e6
    ):
        raise InvalidRequest("watched_s must be a number of seconds.")
    play_error = data.get("play_error") or ""
    if not isinstance(play_error, str):
        raise InvalidRequest("play_error must be text.")
    return Rating(
        position=_whole(data, "position", 0, 100_000, required=True),
        clip_id=clip,
        rating=_whole(data, "rating", 1, 5, required=True),
        response_ms=_whole(data, "response_ms", 0, 10**9),
        plays=_whole(data, "plays", 0, 10_000) or 0,
        watched_s=None if watched is None else float(watched),
        stalls=_whole(data, "stalls", 0, 100_000) or 0,
        play_error="".join(ch for ch in play_error if ch.isprintable())[:100],
        reloads=_whole(data, "reloads", 0, 100_000) or 0,
    )
