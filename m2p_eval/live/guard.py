"""The live page is its user's alone: requests must name the bound address in ``Host`` (no DNS
rebinding), a WebSocket or POST must come from the page's own origin, and every answer carries
the survey's security headers where they apply (the live page uses Web MIDI and a WebSocket),
from a server that names no version.

The allowed ``Host`` values are the bound address with its port, ``localhost`` with it where
the address is a loopback one, and any IP literal with it where the address is a wildcard
(0.0.0.0, ::): a rebinding attack needs a domain name. A script that drives the page sends the
page's ``Origin`` (``http://127.0.0.1:5050``) as a browser does.
"""

from __future__ import annotations

import ipaddress

from flask import Flask, Response, request
from werkzeug.serving import WSGIRequestHandler

from m2p_eval.live.app_state import app_state

#: The live page's server name, with no version (Werkzeug's names its own and Python's).
SERVER_NAME = "m2p-eval"
#: The survey's headers (m2p_eval/survey/web.py), restated: tests/live/test_guard.py checks
#: that they agree.
SAME_AS_SURVEY = {
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "same-origin",
    "Cross-Origin-Opener-Policy": "same-origin",
    "Cross-Origin-Resource-Policy": "same-origin",
}
HSTS = "max-age=31536000"
#: The survey's policy, but a MIDI keyboard may play the page (Web MIDI, this origin only).
PERMISSIONS_POLICY = (
    "accelerometer=(), camera=(), display-capture=(), geolocation=(), gyroscope=(), "
    "magnetometer=(), microphone=(), midi=(self), payment=(), usb=()"
)
#: The survey's CSP, with the page's own WebSocket (``{ws}``: ws or wss, and its host).
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; media-src 'self'; "
    "img-src 'self' data:; connect-src 'self' {ws}; frame-ancestors 'none'; "
    "form-action 'self'; base-uri 'none'"
)


def allowed_hosts(host: str, port: int | None) -> frozenset[str]:
    """The host names a server bound at ``host`` answers for, each as ``NAME:PORT`` (``*``: any
    IP literal; no port: any, as Flask's test client sends ``localhost``)."""
    bare = host.strip("[]").lower()
    names = {f"[{bare}]" if ":" in bare else bare}
    try:
        address = ipaddress.ip_address(bare)
    except ValueError:
        address = None
    if address is not None and address.is_loopback:
        names.add("localhost")
    if address is not None and address.is_unspecified:
        names.add("*")  # bound to every address: any IP literal, never a domain name
    return frozenset(f"{n}:{'*' if port is None else port}" for n in names)


def host_allowed(value: str, allowed: frozenset[str]) -> bool:
    """Whether the ``Host`` header ``value`` names the bound address (its port, when given,
    the bound port: some WebSocket clients send the name alone)."""
    name, port = value.lower(), ""
    if not name.endswith("]") and ":" in name:
        name, _, port = name.rpartition(":")
    for entry in allowed:
        bound_name, _, bound_port = entry.rpartition(":")
        name_ok = name == bound_name or (bound_name == "*" and _ip_literal(name))
        if name_ok and port in ("", bound_port) or name_ok and bound_port == "*":
            return True
    return False


def _ip_literal(name: str) -> bool:
    try:
        ipaddress.ip_address(name.strip("[]"))
    except ValueError:
        return False
    return True


def install(app: Flask) -> None:
    """Check every request of ``app`` and add the headers to every answer."""
    app.before_request(_check)
    app.after_request(_headers)


def _check() -> Response | None:
    """Refuse a request for another host (400) or a WebSocket or POST from another origin
    (403), each with one sentence."""
    if not host_allowed(request.host, app_state().allowed_hosts):
        return _refusal(400, "this server answers for the address it was started on only")
    upgrade = request.headers.get("Upgrade", "").lower() == "websocket"
    if upgrade or request.method not in ("GET", "HEAD", "OPTIONS"):
        own = f"{request.scheme}://{request.host}".lower()
        has_port = ":" in request.host.rsplit("]", 1)[-1]
        with_port = own if has_port else f"{own}:{request.environ.get('SERVER_PORT', '')}"
        if request.headers.get("Origin", "").lower() not in (own, with_port):
            return _refusal(403, f"only the live page itself ({with_port}) may do this")
    return None


def _refusal(status: int, sentence: str) -> Response:
    return _headers(Response(sentence + "\n", status=status, mimetype="text/plain"))


def _headers(response: Response) -> Response:
    """The security headers of every answer (the page, its files, JSON, refusals)."""
    ws = ("wss://" if request.is_secure else "ws://") + request.host
    response.headers["Content-Security-Policy"] = CSP.format(ws=ws)
    response.headers.update(SAME_AS_SURVEY)
    response.headers["Permissions-Policy"] = PERMISSIONS_POLICY
    if request.is_secure:
        response.headers["Strict-Transport-Security"] = HSTS
    return response


class RequestHandler(WSGIRequestHandler):
    """Werkzeug's request handler, naming no version in ``Server``."""

    def version_string(self) -> str:
        return SERVER_NAME
