"""The experimenter's pages: sign-in (wrong tokens counted per address, whether typed into the
form or sent as a Bearer header), the admin view and its JSON, the enrolment switch, the hidden
means, and results.csv. Every page but the sign-in asks for :func:`admin_required`."""

from __future__ import annotations

import functools
import hmac
from collections.abc import Callable
from dataclasses import asdict
from typing import TypeVar

from flask import Blueprint, Response, g, jsonify, redirect, request, session, url_for

from m2p_eval.survey.admin_texts import ADMIN_TEXTS
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.monitor import overview
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import RateLimited
from m2p_eval.survey.web import CSRF_SESSION_KEY, STATUS, error_page, json_error, page, wants_json

bp = Blueprint("admin", __name__, url_prefix="/admin")

#: The admin page reloads itself this often (seconds).
ADMIN_REFRESH_S = 30
#: Admin sign-in: this many wrong tokens from one address within the window, then 429.
LOGIN_FAILURES = 10
LOGIN_WINDOW_S = 600

View = TypeVar("View", bound=Callable)


def token_ok(given: str) -> bool:
    """Whether ``given`` is the admin token (compared in constant time)."""
    return hmac.compare_digest(given.encode(), survey_state().admin_token.encode())


def checked_token(given: str) -> bool:
    """Whether ``given`` is the admin token, counted as a sign-in: a wrong one is a failed
    sign-in of the request's address, and an address with LOGIN_FAILURES of them within
    LOGIN_WINDOW_S raises :class:`RateLimited` before the token is even compared."""
    address = request.remote_addr or "-"
    store = survey_state().store
    store.check_login_allowed(address, LOGIN_FAILURES, LOGIN_WINDOW_S)
    if token_ok(given):
        return True
    store.record_login_failure(address)
    return False


def is_admin_session() -> bool:
    """A signed-in admin session the server still holds (ended at sign-out and when the
    admin token changes)."""
    state = survey_state()
    admin = session.get("admin")
    return isinstance(admin, str) and state.store.admin_session_valid(admin, state.admin_token)


def is_admin() -> bool:
    """A signed-in admin session (:func:`is_admin_session`), or the token itself as a Bearer
    header (:func:`checked_token`: guesses are counted and limited as the sign-in form's are)."""
    if is_admin_session():
        return True
    header = request.headers.get("Authorization", "")
    return header.startswith("Bearer ") and checked_token(header[7:])


def _too_many_tries(refusal: RateLimited):
    """The answer to an address that gave too many wrong tokens (429)."""
    if wants_json():
        return json_error(str(refusal), refusal.kind)
    message = ADMIN_TEXTS[g.lang]["too_many_tries"].format(minutes=LOGIN_WINDOW_S // 60)
    return page("admin_login.html", STATUS[refusal.kind], error=message)


def admin_required(view: View) -> View:
    """Let only the experimenter through; anyone else gets a 403 (JSON for ``.json`` pages),
    an address that guessed too often a 429."""

    @functools.wraps(view)
    def wrapped(*args, **kwargs):
        try:
            allowed = is_admin()
        except RateLimited as refusal:
            return _too_many_tries(refusal)
        if allowed:
            return view(*args, **kwargs)
        if wants_json():
            return json_error("wrong or missing admin token.", "not_admin")
        return error_page(ADMIN_TEXTS[g.lang]["wrong_token"], 403)

    return wrapped  # type: ignore[return-value]


def _show_means() -> bool:
    """Per-condition means are shown when serve had --show-means (logged at start), or when
    this admin session asked for them (each page that shows them is logged)."""
    asked = session.get("show_means")
    return survey_state().show_means or (isinstance(asked, str) and asked == session.get("admin"))


def _overview() -> dict:
    """The admin view's data; a look at means asked for in this session is logged."""
    state = survey_state()
    show = _show_means()
    if show and not state.show_means:
        state.store.log_admin("means_shown")
    return overview(state.store, state.config, show)


@bp.get("")
def admin():
    try:
        allowed = is_admin()
    except RateLimited as refusal:
        return _too_many_tries(refusal)
    if not allowed:
        return page("admin_login.html")
    state = survey_state()
    return page(
        "admin.html",
        view=_overview(),
        means_by_flag=state.show_means,
        config=state.config,
        database=state.database,
        enrolment_open=not state.store.enrolment_paused(),
        log=state.store.admin_log(),
        refresh_s=ADMIN_REFRESH_S,
    )


@bp.post("/enrolment")
@admin_required
def admin_enrolment():
    """Close or reopen enrolment (participants already in carry on either way)."""
    survey_state().store.set_enrolment(request.form.get("open") == "1")
    return redirect(url_for("admin.admin"))


@bp.post("/means")
@admin_required
def admin_means():
    """Show (logged) or hide the mean ratings for this admin session."""
    if request.form.get("show") == "1":  # for this admin session only; logged per look
        session["show_means"] = session.get("admin")
    else:
        session.pop("show_means", None)
    return redirect(url_for("admin.admin") + "#clips")


@bp.post("/login")
def admin_login():
    state = survey_state()
    try:
        right = checked_token(request.form.get("token", ""))
    except RateLimited as refusal:
        return _too_many_tries(refusal)
    if not right:
        return page("admin_login.html", 403, error=ADMIN_TEXTS[g.lang]["wrong_token"])
    session.pop("show_means", None)
    session["admin"] = state.store.start_admin_session(state.admin_token)
    return redirect(url_for("admin.admin"))


@bp.post("/logout")
def admin_logout():
    admin = session.pop("admin", None)
    session.pop("show_means", None)
    session.pop(CSRF_SESSION_KEY, None)  # the forms' tokens end with the admin session
    if isinstance(admin, str):
        survey_state().store.end_admin_session(admin)  # a copied cookie no longer works either
    return redirect(url_for("admin.admin"))


@bp.get("/progress.json")
@admin_required
def admin_progress():
    view = _overview()
    view["people"] = [asdict(person) for person in view["people"]]
    view["enrolment_open"] = not survey_state().store.enrolment_paused()
    return jsonify(view)


@bp.get("/results.csv")
@admin_required
def admin_results():
    store = survey_state().store
    text, _counts = results_csv(store, request.args.get("completed") == "1")
    store.log_admin("results_downloaded")  # the file holds every rating: a look too
    return Response(
        text,
        mimetype="text/csv",
        headers={"Content-Disposition": "attachment; filename=results.csv"},
    )
