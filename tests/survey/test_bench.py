"""`m2p-eval bench survey` runs simulated participants against gunicorn and reports what it saw."""

from __future__ import annotations

import pytest

from m2p_eval.cli import main


@pytest.mark.slow
def test_bench_survey_counts_every_rating_and_prints_the_ratio(capsys):
    assert main(["bench", "survey", "--participants", "4", "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "4 simulated participants at once" in out and "33 rated clips" in out
    rows = {
        line.split()[0]: line.split()
        for line in out.splitlines()
        if line.strip().startswith(("GET", "POST"))
    }
    p50, p95, p99 = map(float, rows["POST"][-3:])
    assert 0 < p50 <= p95 <= p99
    assert "rating POST p95 / baseline p95:" in out and "ratings/s" in out


def test_bench_survey_refuses_nonsense(capsys):
    assert main(["bench", "survey", "--participants", "0"]) == 2
    assert "--participants and --workers must be at least 1" in capsys.readouterr().err
