"""The survey's Flask application factory.

``create_app()`` takes its settings from arguments or, for a production server, from the
environment::

    M2P_STUDY=study.toml M2P_DB=postgresql+psycopg://survey@localhost/survey \\
    M2P_ADMIN_TOKEN=... M2P_SECURE_COOKIES=1 \\
        gunicorn --workers 4 --bind 127.0.0.1:8000 'm2p_eval.survey.app:create_app()'

``M2P_STIMULI`` names the rendered clips' folder (default: ``stimuli/`` beside the study file),
``M2P_SECRET_KEY`` the key that signs session cookies (default: one made once and kept in the
database, so every worker shares it), ``M2P_PROXY_HOPS`` the number of reverse proxies in front
(for HTTPS behind nginx), ``M2P_SHOW_MEANS=1`` shows the mean ratings on the admin page from
the start (otherwise they stay hidden until asked for, and each look is logged). Without ``M2P_ADMIN_TOKEN`` a token is made once, kept in the
database, and printed.
"""

from __future__ import annotations

import os
import secrets
import sys
from datetime import timedelta
from pathlib import Path

from flask import Flask
from flask_wtf.csrf import CSRFProtect

from m2p_eval.errors import InputError
from m2p_eval.study import Workspace
from m2p_eval.survey import admin, media, participant, web
from m2p_eval.survey.config import check_servable, read_survey_config
from m2p_eval.survey.state import EXTENSION, SurveyState
from m2p_eval.survey.storage import Clock, Store, make_engine, system_clock

#: How long a session cookie lasts after its last change, and with it every CSRF token.
SESSION_LIFETIME = timedelta(days=30)


def create_app(
    study: str | Path | None = None,
    db: str | None = None,
    stimuli: str | Path | None = None,
    admin_token: str | None = None,
    secret_key: str | None = None,
    announce: bool = True,
    show_means: bool | None = None,
    clock: Clock = system_clock,
) -> Flask:
    """The survey for one study; raises InputError for a bad study, manifest or database URL.

    ``clock`` times every rule of the store (the wall clock; a test passes a ManualClock)."""
    study = study or os.environ.get("M2P_STUDY")
    if not study:
        raise InputError("no study given; pass study.toml or set M2P_STUDY.")
    config = read_survey_config(study, stimuli or os.environ.get("M2P_STIMULI") or None)
    check_servable(config)
    url = db or os.environ.get("M2P_DB") or Workspace.of(config.study.path).database_url
    store = Store(make_engine(url), clock)
    store.create(config)
    token = admin_token or os.environ.get("M2P_ADMIN_TOKEN")
    if not token:
        token = store.setting("admin_token", secrets.token_urlsafe(24))
        if announce:
            print(
                f"m2p-eval survey: admin token {token} (set M2P_ADMIN_TOKEN to choose one)",
                file=sys.stderr,
            )
    app = Flask(__name__)
    app.config.update(
        SECRET_KEY=secret_key
        or os.environ.get("M2P_SECRET_KEY")
        or store.setting("secret_key", secrets.token_hex(32)),
        SESSION_COOKIE_NAME="m2p_session",
        SESSION_COOKIE_HTTPONLY=True,
        SESSION_COOKIE_SAMESITE="Lax",
        SESSION_COOKIE_SECURE=os.environ.get("M2P_SECURE_COOKIES", "") not in ("", "0"),
        PERMANENT_SESSION_LIFETIME=SESSION_LIFETIME,
        MAX_CONTENT_LENGTH=64 * 1024,
        # a form's token lasts as long as its session's cookie (a study may take an hour), and
        # ends with an admin session at sign-out (admin.admin_logout)
        WTF_CSRF_TIME_LIMIT=int(SESSION_LIFETIME.total_seconds()),
        JSON_AS_ASCII=False,
    )
    hops = int(os.environ.get("M2P_PROXY_HOPS", "0") or 0)
    if hops:
        from werkzeug.middleware.proxy_fix import ProxyFix

        app.wsgi_app = ProxyFix(app.wsgi_app, x_for=hops, x_proto=hops, x_host=hops)
    state = SurveyState(
        config=config,
        store=store,
        admin_token=token,
        database=store.engine.url.render_as_string(hide_password=True),
        show_means=show_means
        if show_means is not None
        else os.environ.get("M2P_SHOW_MEANS", "") not in ("", "0"),
    )
    app.extensions[EXTENSION] = state
    web.init_app(app)  # first: its language hook runs before CSRF's check, so errors speak it too
    app.register_blueprint(participant.bp)
    app.register_blueprint(media.bp)
    app.register_blueprint(admin.bp)
    CSRFProtect(app)
    if state.show_means:
        store.log_admin("show_means_flag")  # every worker that starts with it: on the record
    return app
