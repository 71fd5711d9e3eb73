"""The survey under its production server (gunicorn) on a free loopback port, for the demo,
the benchmark and the tests: started, waited for, and stopped by whoever starts it; and the
request handler of Werkzeug's server where gunicorn is missing (Windows), which names no
version. (gunicorn's own ``Server`` header is ``gunicorn``, without one.)"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import requests
from werkzeug.serving import WSGIRequestHandler

#: What the survey's server says it is, in the ``Server`` header: no name of a version.
SERVER_NAME = "m2p-eval"


class NamelessHandler(WSGIRequestHandler):
    """Werkzeug's request handler, its ``Server`` header without Werkzeug's and Python's
    versions."""

    def version_string(self) -> str:
        return SERVER_NAME


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextlib.contextmanager
def production_server(
    study: Path,
    db: str,
    workers: int = 4,
    threads: int = 4,
    admin_token: str = "",
    log: Path | None = None,
) -> Iterator[tuple[str, subprocess.Popen]]:
    """The survey under gunicorn on a free loopback port; yields its address and process.
    ``log`` receives the server's standard error (default: discarded)."""
    port = free_port()
    environment = dict(os.environ, M2P_STUDY=str(study), M2P_DB=db)
    environment["M2P_ADMIN_TOKEN"] = admin_token or os.urandom(16).hex()
    environment.setdefault("M2P_SECRET_KEY", os.urandom(16).hex())
    sink = open(log, "ab") if log else None  # noqa: SIM115 (closed when the server stops)
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gunicorn",
            "--workers",
            str(workers),
            "--threads",
            str(threads),
            "--bind",
            f"127.0.0.1:{port}",
            "--graceful-timeout",
            "5",
            "m2p_eval.survey.app:create_app()",
        ],
        env=environment,
        stdout=subprocess.DEVNULL,
        stderr=sink or subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(base + "/healthz", process)
        yield base, process
    finally:
        process.terminate()
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        if sink:
            sink.close()


def wait_for_http(url: str, process: subprocess.Popen | None = None, timeout_s: float = 60) -> None:
    """Return once ``url`` answers 200; raise if ``process`` exits or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while True:
        if process is not None and process.poll() is not None:
            raise RuntimeError(f"the server exited with status {process.returncode}")
        # a server still starting may accept the connection and answer late: try again
        with contextlib.suppress(requests.ConnectionError, requests.Timeout):
            if requests.get(url, timeout=2).status_code == 200:
                return
        if time.monotonic() > deadline:
            raise TimeoutError(f"{url} did not answer within {timeout_s:g} s")
        time.sleep(0.2)
