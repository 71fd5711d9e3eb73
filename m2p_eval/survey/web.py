"""What every page of the survey shares: the language hook, security headers, error pages, and
the one place that turns a refusal of the store (a domain error) into an HTTP status and the
machine-readable ``kind`` that ``static/player.js`` reads.

Every JSON error answer is ``{"error": <a sentence for a person>, "kind": <a word of KINDS>,
...}``; the status of each kind is :data:`STATUS`.
"""

from __future__ import annotations

from typing import Any

from flask import (
    Flask,
    Response,
    current_app,
    g,
    jsonify,
    render_template,
    request,
    send_from_directory,
    session,
    url_for,
)
from flask_wtf.csrf import CSRFError

from m2p_eval import __version__
from m2p_eval.survey.admin_texts import ADMIN_TEXTS
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import InvalidRequest, SurveyRefusal, TooEarly

#: The HTTP status of each error kind (the store's domain errors and the web layer's own).
STATUS = {
    "refused": 400,  # a refusal of no more particular kind
    "invalid": 400,
    "csrf": 400,
    "unknown_participant": 403,
    "wrong_clip": 403,
    "not_admin": 403,
    "study_full": 403,
    "not_found": 404,
    "out_of_order": 409,
    "already_rated": 409,
    "too_large": 413,
    "too_early": 425,
    "clip_not_served": 425,
    "reports_used_up": 429,
    "rate_limited": 429,
    "server_error": 500,
}
#: The deepest JSON a participant's request may nest (a rating is a flat object).
MAX_JSON_DEPTH = 4
#: The session key where Flask-WTF keeps the raw CSRF token (its WTF_CSRF_FIELD_NAME):
#: removing it ends every token signed from it.
CSRF_SESSION_KEY = "csrf_token"
#: HTTPS only from now on, for a year (sent where cookies are Secure or the request is HTTPS).
HSTS = "max-age=31536000"
#: No page of the survey uses a sensor, the camera, the microphone or payments.
PERMISSIONS_POLICY = (
    "accelerometer=(), camera=(), display-capture=(), geolocation=(), gyroscope=(), "
    "magnetometer=(), microphone=(), midi=(), payment=(), usb=()"
)
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; media-src 'self'; "
    "img-src 'self' data:; frame-ancestors 'none'; form-action 'self'; base-uri 'none'"
)


def paragraphs(text: str) -> list[str]:
    """A text's paragraphs (split at blank lines), each on one line."""
    return [" ".join(p.split()) for p in text.strip().split("\n\n") if p.strip()]


def page(template: str, status: int = 200, **context: Any) -> tuple[str, int]:
    return render_template(template, **context), status


def error_page(message: str, status: int) -> tuple[str, int]:
    return page("error.html", status, message=message)


def wants_json() -> bool:
    """Whether the request came from a script (the rating and report endpoints, ``.json``)."""
    return request.path in ("/rate", "/report") or request.path.endswith(".json")


def json_error(message: str, kind: str, **fields: Any) -> tuple[Response, int]:
    """A JSON error answer: the message, its kind, more fields; the kind's status."""
    return jsonify(error=message, kind=kind, **fields), STATUS[kind]


def refusal(error: SurveyRefusal) -> tuple[Response, int]:
    """A participant's request refused: its kind and where to go (the trial page), or how long
    to wait for one too early."""
    if isinstance(error, TooEarly):
        return json_error(str(error), error.kind, wait_s=round(error.wait_s, 3))
    return json_error(str(error), error.kind, next=url_for("participant.trial"))


def text(key: str) -> str:
    """A participant's text in their language (the first language before it is known)."""
    config = survey_state().config
    texts = g.get("t") or config.texts[config.survey.languages[0]]
    return texts[key]


def _language() -> None:
    """The participant's language: asked for (``?lang=``), kept in the session, or the
    browser's best match; results.csv's is the one they chose last."""
    state = survey_state()
    config = state.config
    chosen = request.args.get("lang")
    if chosen in config.survey.languages:
        session["lang"] = chosen
        if session.get("pid"):
            state.store.set_language(session["pid"], chosen)
    language = session.get("lang")
    if language not in config.survey.languages:
        language = (
            request.accept_languages.best_match(config.survey.languages)
            or config.survey.languages[0]
        )
    g.lang = language
    g.t = config.texts[language]
    g.other_languages = [lang for lang in config.survey.languages if lang != language]


def _plain_parameters() -> tuple[Any, int] | None:
    """Refuse a request whose URL parameters hold a control or other unprintable character (a
    carriage return, a bidirectional override, ...): nothing of the kind reaches the store."""
    for key, value in request.args.items(multi=True):
        if not (key + value).isprintable():
            if wants_json():
                message = f"the URL parameter {key!r} holds a control character."
                return json_error(message, "invalid")
            return error_page(text("error_bad_link"), 400)
    return None


def json_object(expected: str) -> dict:
    """The request's JSON object, or :class:`InvalidRequest` (400, one sentence) for anything
    else: no JSON, another type, or nesting deeper than :data:`MAX_JSON_DEPTH`."""
    try:
        data = request.get_json(silent=True)
    except RecursionError:
        data = None
    if not isinstance(data, dict) or _depth(data) > MAX_JSON_DEPTH:
        raise InvalidRequest(f"expected a JSON object with {expected}.")
    return data


def _depth(value: object, limit: int = MAX_JSON_DEPTH) -> int:
    """How deeply lists and objects nest in ``value`` (0: a number or text; 1: a flat object),
    counted no further than one past ``limit``."""
    if not isinstance(value, dict | list):
        return 0
    if limit <= 0:
        return 1
    items = value.values() if isinstance(value, dict) else value
    return 1 + max((_depth(item, limit - 1) for item in items), default=0)


def _context() -> dict[str, Any]:
    return {
        "t": g.get("t", {}),
        "lang": g.get("lang", "en"),
        "paragraphs": paragraphs,
        "other_languages": g.get("other_languages", []),
        "texts": survey_state().config.texts,
        "a": ADMIN_TEXTS[g.get("lang", "en")],
    }


def _headers(response: Response) -> Response:
    """The security headers of every answer (pages, clips, JSON, errors)."""
    response.headers.setdefault("Content-Security-Policy", CSP)
    response.headers["X-Content-Type-Options"] = "nosniff"
    response.headers["X-Frame-Options"] = "DENY"
    response.headers["Referrer-Policy"] = "same-origin"
    response.headers["Permissions-Policy"] = PERMISSIONS_POLICY
    response.headers["Cross-Origin-Opener-Policy"] = "same-origin"
    response.headers["Cross-Origin-Resource-Policy"] = "same-origin"
    if request.is_secure or current_app.config.get("SESSION_COOKIE_SECURE"):
        response.headers["Strict-Transport-Security"] = HSTS
    if not request.path.startswith(("/clips/", "/static/")):
        response.headers["Cache-Control"] = "no-store"
    return response


def _csrf(_error: CSRFError):
    if wants_json():
        message = "the form's security token is missing or wrong (CSRF); reload the page."
        return json_error(message, "csrf")
    return error_page(text("error_csrf"), 400)


def _not_found(_error):
    if wants_json():
        return json_error("not found", "not_found")
    return error_page(text("error_not_found"), 404)


def _server_error(_error):
    if wants_json():
        return json_error("the server could not answer; try again.", "server_error")
    return error_page(text("error_server"), 500)


def _too_large(_error):
    return json_error("the request is too large.", "too_large")


def _health():
    return jsonify(ok=True, version=__version__)


def _favicon():
    """/favicon.ico, which browsers ask for on any page (the pages name the SVG themselves)."""
    return send_from_directory(
        current_app.static_folder, "favicon.svg", mimetype="image/svg+xml", max_age=86400
    )


def init_app(app: Flask) -> None:
    """Add the hooks, error pages and health check every blueprint shares. Call it before
    CSRFProtect, so that the language hook runs first and a CSRF error speaks it too."""
    app.before_request(_plain_parameters)
    app.before_request(_language)
    app.context_processor(_context)
    app.after_request(_headers)
    app.register_error_handler(CSRFError, _csrf)
    app.register_error_handler(404, _not_found)
    app.register_error_handler(500, _server_error)
    app.register_error_handler(413, _too_large)
    app.add_url_rule("/healthz", "health", _health, methods=["GET"])
    app.add_url_rule("/favicon.ico", "favicon", _favicon, methods=["GET"])
