"""Another web site, open in the user's Chromium, cannot drive the live page: its WebSocket and
POSTs (fetch and a form) to the live server are refused, and a rebound name (DNS rebinding:
attacker.test resolved to 127.0.0.1) gets no page; the live page itself plays under its CSP."""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from m2p_eval.live.server import LiveServer, create_app
from m2p_eval.live.session import LiveSession
from tests.helpers import CHROMIUM, CHROMIUM_FLAGS
from tests.live.helpers import small_checkpoint

pytestmark = pytest.mark.slow

ATTACKER_PAGE = """<!doctype html><html><body>
<iframe name="sink"></iframe>
<form id="form" action="TARGET/save" method="post" target="sink"></form>
<script>
window.results = {ws: "pending"};
const ws = new WebSocket("TARGET".replace("http", "ws") + "/ws?from=0");
ws.onopen = () => {
  results.ws = "open";
  ws.send(JSON.stringify({type: "note", kind: "on", pitch: 60, velocity: 90}));
};
ws.onmessage = () => { results.messages = (results.messages || 0) + 1; };
ws.onclose = (event) => { if (results.ws !== "open") results.ws = `closed ${event.code}`; };
for (const path of ["save", "restart"]) {
  fetch(`TARGET/${path}`, {method: "POST", mode: "no-cors", body: "x"})
    .then((r) => { results[path] = r.type; }, () => { results[path] = "failed"; });
}
document.getElementById("form").submit();
</script></body></html>"""


class Attacker:
    """Another origin on this computer (a port of its own) that serves ``ATTACKER_PAGE``."""

    def __init__(self, target: str) -> None:
        page = ATTACKER_PAGE.replace("TARGET", target).encode()

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "text/html")
                self.end_headers()
                self.wfile.write(page)

            def log_message(self, *args) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_port
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self) -> Attacker:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(timeout=5)


def test_another_origin_cannot_drive_the_live_page(tmp_path):
    from playwright.sync_api import sync_playwright

    session = LiveSession(small_checkpoint())
    app = create_app(session, tmp_path / "sessions", "small.pt")
    rules = "--host-resolver-rules=MAP attacker.test 127.0.0.1"
    with (
        LiveServer(app, session) as url,
        Attacker(url) as attacker,
        sync_playwright() as playwright,
    ):
        port = url.rsplit(":", 1)[1]
        browser = playwright.chromium.launch(
            executable_path=CHROMIUM, args=[*CHROMIUM_FLAGS, rules]
        )
        try:
            page = browser.new_page()
            for origin in (
                f"http://127.0.0.1:{attacker.port}",
                f"http://attacker.test:{attacker.port}",
            ):
                page.goto(origin + "/")
                page.wait_for_function(
                    "() => results.ws !== 'pending' && results.save && results.restart"
                )
                page.wait_for_timeout(500)  # a note, had it gone through, would be played
                results = page.evaluate("() => results")
                assert results["ws"].startswith("closed") and "messages" not in results
            rebound = page.goto(f"http://attacker.test:{port}/")
            rebound_text = page.inner_text("body")
            own = browser.new_page()  # the page itself: its socket opens under its CSP
            errors: list[str] = []
            own.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            own.goto(url + "/")
            own.wait_for_function("() => live.socket && live.socket.readyState === 1")
            own.evaluate("fetch('restart', {method: 'POST'})")
            own.wait_for_function("() => live.epoch === 1")
        finally:
            browser.close()
    assert rebound.status == 400 and "address it was started on" in rebound_text
    assert not session.notes and not (tmp_path / "sessions").exists()  # no note, no save
    assert session.epoch == 1  # the page's own restart only
    assert not [e for e in errors if "Content Security Policy" in e]
