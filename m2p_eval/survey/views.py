"""The survey's pages and endpoints: what a participant and the experimenter can ask for.

A participant's place is kept on the server (the participants table) and found through a signed
session cookie or their Prolific id, so a reload or a new tab lands on the same trial. Nothing a
participant's browser receives names a piece, condition, performer or take: clips are addressed
by random ids only.
"""

from __future__ import annotations

import hmac
from dataclasses import asdict
from typing import Any

from flask import (
    Flask,
    Response,
    abort,
    current_app,
    g,
    jsonify,
    redirect,
    render_template,
    request,
    send_file,
    session,
    url_for,
)
from flask_wtf.csrf import CSRFError

from m2p_eval import __version__
from m2p_eval.study import derived_id
from m2p_eval.survey.admin_texts import ADMIN_TEXTS
from m2p_eval.survey.config import SurveyConfig
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.monitor import overview
from m2p_eval.survey.order import draw_sequence, participant_id_for
from m2p_eval.survey.storage import EnrolmentClosed, Rating, RatingRefused, Store, TooEarly

PROLIFIC_KEYS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
STEP_PAGES = {
    "about": "about",
    "instructions": "instructions",
    "sound": "sound",
    "trials": "trial",
    "break": "pause",
    "done": "done",
    "screened": "screened",
}
#: Wrong answers to the sound check before a participant is screened out.
SOUND_TRIES = 2
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; media-src 'self'; "
    "img-src 'self' data:; frame-ancestors 'none'; form-action 'self'; base-uri 'none'"
)


def _survey() -> dict[str, Any]:
    return current_app.extensions["m2p_survey"]


def _config() -> SurveyConfig:
    return _survey()["config"]


def _store() -> Store:
    return _survey()["store"]


#: The admin page reloads itself this often (seconds).
ADMIN_REFRESH_S = 30
#: Admin sign-in: this many wrong tokens from one address within the window, then 429.
LOGIN_FAILURES = 10
LOGIN_WINDOW_S = 600


def _paragraphs(text: str) -> list[str]:
    return [" ".join(p.split()) for p in text.strip().split("\n\n") if p.strip()]


def _participant():
    """The signed-in participant's row, or None (a stale cookie is forgotten)."""
    participant_id = session.get("pid")
    if not participant_id:
        return None
    person = _store().participant(participant_id)
    if person is None:
        session.pop("pid", None)
    return person


def _to_step(person) -> Response:
    if person.step == "done":  # a finished participant who comes back
        return redirect(url_for("done", again=1))
    return redirect(url_for(STEP_PAGES[person.step]))


def _page(template: str, status: int = 200, **context: Any) -> tuple[str, int]:
    return render_template(template, **context), status


def _error_page(message: str, status: int) -> tuple[str, int]:
    return _page("error.html", status, message=message)


def _wants_json() -> bool:
    return request.path in ("/rate", "/report") or request.path.endswith(".json")


def _text(key: str) -> str:
    """A participant's text in their language (the first language before it is known)."""
    texts = g.get("t") or _config().survey.texts[_config().survey.languages[0]]
    return texts[key]


def register(app: Flask) -> None:
    """Add the survey's routes, hooks and error handlers to ``app``."""

    @app.before_request
    def _language() -> None:
        config = _config()
        chosen = request.args.get("lang")
        if chosen in config.survey.languages:
            session["lang"] = chosen
            if session.get("pid"):  # results.csv's language: the one the participant chose last
                _store().set_language(session["pid"], chosen)
        language = session.get("lang")
        if language not in config.survey.languages:
            language = (
                request.accept_languages.best_match(config.survey.languages)
                or config.survey.languages[0]
            )
        g.lang = language
        g.t = config.survey.texts[language]
        g.other_languages = [lang for lang in config.survey.languages if lang != language]

    @app.context_processor
    def _context() -> dict[str, Any]:
        return {
            "t": g.get("t", {}),
            "lang": g.get("lang", "en"),
            "paragraphs": _paragraphs,
            "other_languages": g.get("other_languages", []),
            "texts": _config().survey.texts,
            "a": ADMIN_TEXTS[g.get("lang", "en")],
        }

    @app.after_request
    def _headers(response: Response) -> Response:
        response.headers.setdefault("Content-Security-Policy", CSP)
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["X-Frame-Options"] = "DENY"
        response.headers["Referrer-Policy"] = "same-origin"
        if not request.path.startswith(("/clips/", "/static/")):
            response.headers["Cache-Control"] = "no-store"
        return response

    @app.errorhandler(CSRFError)
    def _csrf(error: CSRFError):
        if _wants_json():
            message = "the form's security token is missing or wrong (CSRF); reload the page."
            return jsonify(error=message), 400
        return _error_page(_text("error_csrf"), 400)

    @app.errorhandler(404)
    def _not_found(_error):
        if _wants_json():
            return jsonify(error="not found"), 404
        return _error_page(_text("error_not_found"), 404)

    @app.errorhandler(500)
    def _server_error(_error):
        if _wants_json():
            return jsonify(error="the server could not answer; try again."), 500
        return _error_page(_text("error_server"), 500)

    @app.errorhandler(413)
    def _too_large(_error):
        return jsonify(error="the request is too large."), 413

    def _closed(kind: str, status: int):
        return _page(
            "closed.html", status, heading=g.t[f"{kind}_heading"], body=g.t[f"{kind}_body"]
        )

    def _enrolment_closed():
        """The page that turns a new participant away, or None: no Prolific id where one is
        required, or the study full (``max_participants``)."""
        config = _config()
        if config.survey.require_prolific and not session.get("prolific", {}).get("PROLIFIC_PID"):
            return _closed("prolific_required", 403)
        if _store().enrolment_paused():
            return _closed("study_closed", 403)
        if not _store().enrolment_open(config):
            return _closed("study_full", 403)
        return None

    # -- the participant's way through ---------------------------------------------------
    @app.get("/")
    def consent():
        prolific = {k: request.args[k][:100] for k in PROLIFIC_KEYS if request.args.get(k)}
        if prolific:
            session["prolific"] = prolific
        person = _participant()
        pid = prolific.get("PROLIFIC_PID")
        if person is not None and pid and person.prolific_pid != pid:
            session.pop("pid", None)  # another Prolific participant on this browser
            person = None
        if person is None and pid:
            found = _store().find_prolific(pid)
            if found:
                session["pid"] = found
                session.permanent = True
                person = _participant()
        if person is not None:
            return _to_step(person)
        closed = _enrolment_closed()
        return closed if closed else _page("consent.html")

    @app.post("/consent")
    def agree():
        person = _participant()
        if person is not None:
            return _to_step(person)
        closed = _enrolment_closed()
        if closed:
            return closed
        if request.form.get("agree") != "yes":
            return _page("consent.html", 400, error=g.t["must_agree"])
        config = _config()
        prolific_pid = session.get("prolific", {}).get("PROLIFIC_PID", "")
        participant_id = participant_id_for(
            config, prolific_pid if config.survey.ids_from_prolific else ""
        )
        try:
            participant_id = _store().enrol(
                config,
                lambda slot: draw_sequence(config, participant_id, slot),
                participant_id,
                g.lang,
                session.get("prolific", {}),
                request.headers.get("User-Agent", ""),
            )
        except EnrolmentClosed:
            return _closed("study_full", 403)
        session["pid"] = participant_id
        session.permanent = True
        return redirect(url_for("about"))

    @app.route("/about", methods=["GET", "POST"])
    def about():
        person = _participant()
        if person is None:
            return redirect(url_for("consent"))
        if person.step != "about":
            return _to_step(person)
        questions = _config().survey.questions
        if request.method == "GET":
            return _page("about.html", questions=questions, values={}, errors={})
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
            return _page("about.html", 400, questions=questions, values=values, errors=errors)
        _store().set_step(person.participant_id, "instructions", values)
        return redirect(url_for("instructions"))

    @app.route("/instructions", methods=["GET", "POST"])
    def instructions():
        person = _participant()
        if person is None:
            return redirect(url_for("consent"))
        if person.step != "instructions":
            return _to_step(person)
        if request.method == "POST":
            _store().set_step(
                person.participant_id, "sound" if _config().survey.sound_check else "trials"
            )
            if _config().survey.sound_check:
                return redirect(url_for("sound"))
            return redirect(url_for("trial"))
        return _page("instructions.html")

    @app.get("/trial")
    def trial():
        person, current, next_clip, reported = _store().current_trial(session.get("pid", ""))
        if person is None:
            session.pop("pid", None)
            return redirect(url_for("consent"))
        if current is None:
            if person.step == "trials":  # every trial rated but not marked done: cannot happen
                return _error_page(_text("error_no_trial"), 500)
            return _to_step(person)
        config = _config()
        n_practice = config.n_practice
        label = (
            g.t["practice_label"]
            if current.position < n_practice
            else g.t["trial_label"].format(
                n=current.position - n_practice + 1, total=person.n_trials - n_practice
            )
        )
        minutes = round(config.seconds_left(current.position, person.n_trials) / 60)
        return _page(
            "trial.html",
            label=label,
            time_left=g.t["time_left"].format(minutes=minutes)
            if minutes >= 1
            else g.t["time_left_short"],
            reports_left=max(0, config.survey.max_video_reports - reported),
            position=current.position,
            clip=current.clip_id,
            src=url_for("clip", clip_id=config.shown_as(current.clip_id, g.lang)),
            next_src=url_for("clip", clip_id=config.shown_as(next_clip, g.lang))
            if next_clip
            else "",
            replays=config.survey.replays,
            progress=round(100 * current.position / max(person.n_trials, 1)),
            side_by_side=config.side_by_side,
        )

    @app.post("/rate")
    def rate():
        participant_id = session.get("pid")
        if not participant_id:
            return jsonify(
                error="no participant in this session; open the study's link again."
            ), 403
        data = request.get_json(silent=True)
        if not isinstance(data, dict):
            return jsonify(error="expected a JSON object with position, clip and rating."), 400
        try:
            rating = _parse_rating(data)
            known = _config().clips.get(rating.clip_id)
            min_watch_s = _config().min_watch_s(rating.clip_id) if known else 0.0
            # one transaction: the trial, the server's clock (watched long enough), the rest
            done = _store().rate(participant_id, rating, min_watch_s, _config().break_every)
        except TooEarly as early:
            current_app.logger.warning(
                "refused a rating %.1f s too soon (participant %s, trial %d)",
                early.wait_s,
                participant_id,
                rating.position,
            )
            return jsonify(error=str(early), wait_s=round(early.wait_s, 3)), early.status
        except RatingRefused as refused:
            return jsonify(error=str(refused), next=url_for("trial")), refused.status
        return jsonify(ok=True, next=url_for("done") if done else url_for("trial"))

    @app.post("/report")
    def report():
        """ "The video does not play": recorded with what the player knew, the clip skipped
        (at most ``max_video_reports`` a participant)."""
        participant_id = session.get("pid")
        if not participant_id:
            return jsonify(error="no participant in this session."), 403
        data = request.get_json(silent=True)
        if not isinstance(data, dict):
            return jsonify(error="expected a JSON object with position and clip."), 400
        config = _config()
        try:
            position = _whole(data, "position", 0, 100_000, required=True)
            clip = _clip_id(data)
            details = data.get("details") or ""
            if not isinstance(details, str):
                raise RatingRefused("details must be text.")
            details = "".join(ch for ch in details if ch.isprintable())
            done, left = _store().report_video(
                participant_id,
                position,
                clip,
                details,
                config.survey.max_video_reports,
                config.break_every,
            )
        except RatingRefused as refused:
            return jsonify(error=str(refused), next=url_for("trial")), refused.status
        current_app.logger.warning(
            "video reported as not playing (participant %s, trial %d): %s",
            participant_id,
            position,
            details[:100],
        )
        return jsonify(ok=True, left=left, next=url_for("done") if done else url_for("trial"))

    @app.route("/break", methods=["GET", "POST"])
    def pause():
        """A pause screen every ``break_every`` clips: the participant ends it."""
        person = _participant()
        if person is None:
            return redirect(url_for("consent"))
        if person.step != "break":
            return _to_step(person)
        if request.method == "POST":
            _store().end_break(person.participant_id)
            return redirect(url_for("trial"))
        n_practice = min(_config().n_practice, person.position)
        return _page(
            "break.html",
            done=person.position - n_practice,
            total=person.n_trials - _config().n_practice,
            progress=round(100 * person.position / max(person.n_trials, 1)),
        )

    @app.get("/done")
    def done():
        person = _participant()
        if person is None:
            return redirect(url_for("consent"))
        if person.step != "done":
            return redirect(url_for(STEP_PAGES[person.step]))
        config = _config()
        url = config.survey.completion_url.replace("{code}", person.completion_code)
        return _page(
            "done.html",
            code=person.completion_code,
            url=url,
            again=request.args.get("again") is not None,
        )

    @app.route("/sound", methods=["GET", "POST"])
    def sound():
        """Before the practice: how many notes? Right: on to the trials; wrong: another version;
        wrong SOUND_TRIES times: screened out, with the screened-out code."""
        person = _participant()
        if person is None:
            return redirect(url_for("consent"))
        if person.step != "sound":
            return _to_step(person)
        config = _config()
        versions = config.sounds
        start = int(person.participant_id, 16) % len(versions)  # each participant's own first
        version = versions[(start + person.sound_failures) % len(versions)]
        if request.method == "GET":
            src = url_for("clip", clip_id=version.clip_id)
            return _page("sound.html", src=src, wrong=person.sound_failures > 0)
        answer = request.form.get("count", "")
        if answer.isdigit() and int(answer) in version.answers:
            _store().set_step(person.participant_id, "trials")
            return redirect(url_for("trial"))
        if _store().sound_failed(person.participant_id, SOUND_TRIES):
            return redirect(url_for("screened"))
        return redirect(url_for("sound"))

    @app.get("/screened")
    def screened():
        person = _participant()
        if person is None:
            return redirect(url_for("consent"))
        if person.step != "screened":
            return _to_step(person)
        config = _config()
        code = config.survey.screened_code
        return _page(
            "screened.html", code=code, url=config.survey.screened_url.replace("{code}", code)
        )

    @app.get("/clips/<clip_id>.mp4")
    def clip(clip_id: str):
        config = _config()
        known = config.media(clip_id)
        # the signed cookie says the server enrolled this browser: no database read per request,
        # one write per download from the first byte
        if known is None or not (session.get("pid") or (session.get("admin") and _is_admin())):
            abort(404)
        participant_id = session.get("pid")
        first_byte = (
            request.headers.get("Range", "bytes=0-").replace(" ", "").startswith("bytes=0-")
        )
        if participant_id and first_byte and request.headers.get("If-None-Match") is None:
            # a download from the start: counted against the trial (a check by its item id)
            _store().clip_downloaded(participant_id, known.item or clip_id)
        # validators that say nothing: an ETag keyed by the study's secret seed (not the file's
        # size or time) and one Last-Modified for every clip (the manifest's)
        response = send_file(
            known.path,
            mimetype="video/mp4",
            conditional=True,
            etag=derived_id(config.study.name, config.study.seed, "etag", clip_id, known.sha256),
            last_modified=config.clips_modified,
            max_age=7 * 24 * 3600,
        )
        response.headers["Cache-Control"] = "private, max-age=604800, immutable"
        response.headers.pop("Content-Disposition", None)
        return response

    @app.get("/healthz")
    def health():
        return jsonify(ok=True, version=__version__)

    # -- the experimenter ------------------------------------------------------------------
    def _is_admin() -> bool:
        """A signed-in admin session the server still holds (ended at sign-out and when the
        admin token changes), or the token itself as a Bearer header."""
        admin = session.get("admin")
        if isinstance(admin, str) and _store().admin_session_valid(admin, _survey()["admin_token"]):
            return True
        header = request.headers.get("Authorization", "")
        return header.startswith("Bearer ") and _token_ok(header[7:])

    def _show_means() -> bool:
        """Per-condition means are shown when serve had --show-means (logged at start), or when
        this admin session asked for them (each page that shows them is logged)."""
        asked = session.get("show_means")
        return bool(_survey().get("show_means")) or (
            isinstance(asked, str) and asked == session.get("admin")
        )

    @app.get("/admin")
    def admin():
        if not _is_admin():
            return _page("admin_login.html")
        store = _store()
        show = _show_means()
        if show and not _survey().get("show_means"):
            store.log_admin("means_shown")
        return _page(
            "admin.html",
            view=overview(store, _config(), show),
            means_by_flag=bool(_survey().get("show_means")),
            config=_config(),
            database=_survey()["database"],
            enrolment_open=not store.enrolment_paused(),
            log=store.admin_log(),
            refresh_s=ADMIN_REFRESH_S,
        )

    @app.post("/admin/enrolment")
    def admin_enrolment():
        """Close or reopen enrolment (participants already in carry on either way)."""
        if not _is_admin():
            return _error_page(ADMIN_TEXTS[g.lang]["wrong_token"], 403)
        _store().set_enrolment(request.form.get("open") == "1")
        return redirect(url_for("admin"))

    @app.post("/admin/means")
    def admin_means():
        """Show (logged) or hide the mean ratings for this admin session."""
        if not _is_admin():
            return _error_page(ADMIN_TEXTS[g.lang]["wrong_token"], 403)
        if request.form.get("show") == "1":  # for this admin session only; logged per look
            session["show_means"] = session.get("admin")
        else:
            session.pop("show_means", None)
        return redirect(url_for("admin") + "#clips")

    @app.post("/admin/login")
    def admin_login():
        address = request.remote_addr or "-"
        store = _store()
        if store.login_failures_since(address, LOGIN_WINDOW_S) >= LOGIN_FAILURES:
            return _page(
                "admin_login.html",
                429,
                error=ADMIN_TEXTS[g.lang]["too_many_tries"].format(minutes=LOGIN_WINDOW_S // 60),
            )
        if not _token_ok(request.form.get("token", "")):
            store.record_login_failure(address)
            return _page("admin_login.html", 403, error=ADMIN_TEXTS[g.lang]["wrong_token"])
        session.pop("show_means", None)
        session["admin"] = store.start_admin_session(_survey()["admin_token"])
        return redirect(url_for("admin"))

    @app.post("/admin/logout")
    def admin_logout():
        admin = session.pop("admin", None)
        session.pop("show_means", None)
        if isinstance(admin, str):
            _store().end_admin_session(admin)  # a copied cookie no longer works either
        return redirect(url_for("admin"))

    @app.get("/admin/progress.json")
    def admin_progress():
        if not _is_admin():
            return jsonify(error="wrong or missing admin token."), 403
        show = _show_means()
        if show and not _survey().get("show_means"):
            _store().log_admin("means_shown")
        view = overview(_store(), _config(), show)
        view["people"] = [asdict(person) for person in view["people"]]
        view["enrolment_open"] = not _store().enrolment_paused()
        return jsonify(view)

    @app.get("/admin/results.csv")
    def admin_results():
        if not _is_admin():
            return _error_page(ADMIN_TEXTS[g.lang]["wrong_token"], 403)
        text, _counts = results_csv(_store(), request.args.get("completed") == "1")
        _store().log_admin("results_downloaded")  # the file holds every rating: a look too
        return Response(
            text,
            mimetype="text/csv",
            headers={"Content-Disposition": "attachment; filename=results.csv"},
        )


def _token_ok(given: str) -> bool:
    return hmac.compare_digest(given.encode(), _survey()["admin_token"].encode())


def _whole(data: dict, key: str, low: int, high: int, required: bool = False) -> int | None:
    value = data.get(key)
    if value is None and not required:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise RatingRefused(f"{key} must be a whole number from {low} to {high}.")
    return value


def _clip_id(data: dict) -> str:
    clip = data.get("clip")
    if not isinstance(clip, str) or not clip.isalnum() or len(clip) > 32:
        raise RatingRefused("clip must be the id of the clip shown.")
    return clip


def _parse_rating(data: dict) -> Rating:
    """A rating POST's fields, each checked; RatingRefused names the first that is wrong."""
    clip = _clip_id(data)
    watched = data.get("watched_s")
    if watched is not None and (
        isinstance(watched, bool) or not isinstance(watched, (int, float)) or not 0 <= watched < 1e6
    ):
        raise RatingRefused("watched_s must be a number of seconds.")
    play_error = data.get("play_error") or ""
    if not isinstance(play_error, str):
        raise RatingRefused("play_error must be text.")
    return Rating(
        position=_whole(data, "position", 0, 100_000, required=True),
        clip_id=clip,
        rating=_whole(data, "rating", 1, 5, required=True),
        response_ms=_whole(data, "response_ms", 0, 10**9),
        plays=_whole(data, "plays", 0, 10_000) or 0,
        watched_s=None if watched is None else float(watched),
        stalls=_whole(data, "stalls", 0, 100_000) or 0,
        play_error="".join(ch for ch in play_error if ch.isprintable())[:100],
    )
