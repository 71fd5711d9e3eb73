"""The security headers of every answer the survey gives: Permissions-Policy, COOP and CORP
always, HSTS where cookies are Secure or the request came over HTTPS, and a ``Server`` header
that names no version (Werkzeug's server, where gunicorn is missing; gunicorn's own)."""

from __future__ import annotations

import threading
import urllib.request

import pytest
from werkzeug.serving import make_server

from m2p_eval.survey.app import create_app
from m2p_eval.survey.server import SERVER_NAME, NamelessHandler, production_server
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.web import HSTS, PERMISSIONS_POLICY
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant


@pytest.fixture
def study(tmp_path):
    return tiny_survey_study(tmp_path, pieces=2)


def _app(study, tmp_path):
    url = f"sqlite:///{tmp_path / 'headers.db'}"
    return create_app(study, url, admin_token="t", announce=False)


def _answers(app) -> dict[str, dict[str, str]]:
    """The headers of one answer of each kind: pages, a clip, JSON, errors, static files."""
    person = Participant(app)
    person.enrol()
    position, clip = person.trial()
    client = person.client
    requests = {
        "trial page": lambda: client.get("/trial"),
        "clip": lambda: client.get(f"/clips/{clip}.mp4", headers={"Range": "bytes=0-99"}),
        "rating": lambda: person.rate(position, clip, 3),
        "refused rating": lambda: person.rate(position, clip, 9),
        "admin sign-in": lambda: client.get("/admin"),
        "admin JSON": lambda: client.get(
            "/admin/progress.json", headers={"Authorization": "Bearer t"}
        ),
        "not found": lambda: client.get("/nowhere"),
        "static": lambda: client.get("/static/copy.js"),
        "health": lambda: client.get("/healthz"),
    }
    answers = {}
    for what, ask in requests.items():
        with ask() as response:
            answers[what] = dict(response.headers)
    return answers


def test_every_answer_carries_the_isolation_headers_and_no_hsts_over_plain_http(study, tmp_path):
    app = _app(study, tmp_path)
    for what, headers in _answers(app).items():
        assert headers["Permissions-Policy"] == PERMISSIONS_POLICY, what
        assert headers["Cross-Origin-Opener-Policy"] == "same-origin", what
        assert headers["Cross-Origin-Resource-Policy"] == "same-origin", what
        assert "Strict-Transport-Security" not in headers, what
    assert "camera=()" in PERMISSIONS_POLICY and "microphone=()" in PERMISSIONS_POLICY
    survey_state(app).store.engine.dispose()


def test_hsts_with_secure_cookies_or_behind_https(study, tmp_path, monkeypatch):
    app = _app(study, tmp_path)
    over_https = app.test_client().get("/", base_url="https://survey.example")
    assert over_https.headers["Strict-Transport-Security"] == HSTS
    assert "Strict-Transport-Security" not in app.test_client().get("/").headers
    survey_state(app).store.engine.dispose()
    monkeypatch.setenv("M2P_SECURE_COOKIES", "1")
    secure = _app(study, tmp_path)
    for what, headers in _answers(secure).items():
        assert headers["Strict-Transport-Security"] == HSTS, what
    assert HSTS.startswith("max-age=") and int(HSTS.split("=")[1]) >= 180 * 86400
    survey_state(secure).store.engine.dispose()


def test_werkzeugs_server_names_no_version(study, tmp_path):
    """`serve` without gunicorn (Windows) runs Werkzeug's server with NamelessHandler."""
    app = _app(study, tmp_path)
    server = make_server("127.0.0.1", 0, app, threaded=True, request_handler=NamelessHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        for path in ("/", "/healthz", "/nowhere"):
            try:
                response = urllib.request.urlopen(f"http://127.0.0.1:{server.port}{path}")
            except urllib.error.HTTPError as error:  # the 404 is an answer too
                response = error
            with response:  # (closed: no socket left for the garbage collector)
                assert response.headers.get_all("Server") == [SERVER_NAME], path
                assert response.headers["Cross-Origin-Opener-Policy"] == "same-origin"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()
        survey_state(app).store.engine.dispose()


@pytest.mark.slow  # starts gunicorn
def test_gunicorns_server_header_names_no_version(study, tmp_path):
    with (
        production_server(study, f"sqlite:///{tmp_path / 'g.db'}", workers=1, threads=1) as (
            base,
            _process,
        ),
        urllib.request.urlopen(base + "/") as response,
    ):
        assert response.headers.get_all("Server") == ["gunicorn"]
        assert response.headers["Permissions-Policy"] == PERMISSIONS_POLICY
