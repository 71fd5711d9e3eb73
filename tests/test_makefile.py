"""The README's two commands set up what each needs: ``make demo`` none of the tests' browsers,
database server or packages; ``make test`` all of them (read from make's dry run)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: What only the tests use: three browser engines, their display and decoders, a database server,
#: the test packages.
TESTS_ONLY = (
    "chromium",
    "firefox-esr",
    "webkit2gtk-driver",
    "xvfb",
    "gstreamer1.0-libav",
    "postgresql",
    ".[test",
)


def _dry_run(target: str, tmp_path: Path) -> str:
    """What ``make TARGET`` would run on a machine with nothing set up (a new virtual env)."""
    done = subprocess.run(
        ["make", "-n", target, f"VENV={tmp_path / 'venv'}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stdout


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_demo_installs_none_of_the_tests_packages(tmp_path):
    demo = _dry_run("demo", tmp_path)
    assert "m2p-eval demo" in demo and "scripts/install-system-packages.sh" in demo
    assert "-e '.[mixed]'" in demo  # the demo's analysis fits the mixed model
    assert [name for name in TESTS_ONLY if name in demo] == []
    test = _dry_run("test", tmp_path)
    assert [name for name in TESTS_ONLY if name not in test] == []
    assert "pytest -n 3" in test and "mkdocs build --strict" in test  # CI builds the docs
