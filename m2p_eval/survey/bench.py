"""``m2p-eval bench survey``: rating POSTs a second and their latency under many participants.

The survey runs under the production command (gunicorn, ``--workers``) on a throwaway SQLite
database (or ``--db``); simulated participants take the whole survey over HTTP at once. The
baseline, measured in the same run with the same concurrency, is ``GET /healthz``: a round trip
through gunicorn and Flask that touches no database, so the ratio says what storing a rating
adds. Without ``--study`` the clips are placeholder files (no clip is downloaded).
"""

from __future__ import annotations

import os
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import requests

from m2p_eval import __version__
from m2p_eval.provenance import file_sha256, made_by
from m2p_eval.study import (
    CONDITIONS,
    ManifestRow,
    Workspace,
    derived_id,
    stimulus_id,
    write_manifest,
)
from m2p_eval.survey.server import production_server
from m2p_eval.survey.simulate import SimulatedParticipant


def placeholder_study(root: Path, pieces: int) -> Path:
    """A study file and manifest over placeholder clips (the benchmark never plays them)."""
    study = root / "study.toml"
    workspace = Workspace.of(study)
    stimuli = workspace.stimuli_dir()
    stimuli.mkdir(parents=True)
    rows = []
    clips = [
        (stimulus_id("bench", 0, f"P{i:02d}", c), f"P{i:02d}", c, "stimulus")
        for i in range(pieces)
        for c in CONDITIONS
    ]
    practice = derived_id("bench", 0, "practice", "0")
    clips.append((practice, "P00", "human", "practice"))  # one practice clip, as render makes
    for clip_id, piece, condition, kind in clips:
        clip = stimuli / f"{clip_id}.mp4"
        clip.write_bytes(f"placeholder {clip_id}".encode())
        row = (clip_id, piece, condition, "", "", 0.0, 15.0, clip.name, file_sha256(clip), "")
        rows.append(ManifestRow(*row, kind=kind, item="" if kind == "stimulus" else clip_id))
    write_manifest(
        workspace.manifest(), rows, {"made_by": made_by("bench survey (placeholder clips)")}
    )
    # simulated participants answer at once (no server-side watching for them), all from
    # this machine's one address (no limit of enrolments per address)
    study.write_text(
        '[study]\nname = "bench"\nseed = 0\n[survey]\nmin_watch_fraction = 0.0\n'
        "enrolments_per_minute = 0\n"
    )
    return study


def _percentiles(values: list[float]) -> tuple[float, float, float]:
    array = np.asarray(values) * 1000
    return tuple(float(np.percentile(array, q)) for q in (50, 95, 99))


def run_survey_benchmark(
    participants: int = 100,
    pieces: int = 16,
    workers: int = 4,
    study: str | None = None,
    db: str | None = None,
    seed: int = 0,
) -> dict[str, float]:
    """Run the benchmark, print its table, and return the figures."""
    with tempfile.TemporaryDirectory(prefix="m2p-bench-survey-") as folder:
        root = Path(folder)
        study_path = Path(study).resolve() if study else placeholder_study(root, pieces)
        url = db or f"sqlite:///{root / 'bench.sqlite'}"
        with production_server(study_path, url, workers=workers) as (base, _server):

            def health(_k: int) -> list[float]:
                session, times = requests.Session(), []
                for _ in range(20):
                    started = time.perf_counter()
                    session.get(base + "/healthz", timeout=30).raise_for_status()
                    times.append(time.perf_counter() - started)
                return times

            with ThreadPoolExecutor(max_workers=participants) as pool:
                baseline = [t for times in pool.map(health, range(participants)) for t in times]
            people = [
                SimulatedParticipant(
                    base,
                    lambda clip, _v, k=k: 1 + (int(clip, 16) + k) % 5,
                    prolific_pid=f"bench-{seed}-{k}",
                    seed=seed * 100_003 + k,
                )
                for k in range(participants)
            ]
            started = time.perf_counter()
            with ThreadPoolExecutor(max_workers=participants) as pool:
                list(pool.map(lambda person: person.run(), people))
            elapsed = time.perf_counter() - started
    latencies = [t for person in people for t in person.rating_latencies_s]
    p50, p95, p99 = _percentiles(latencies)
    b50, b95, b99 = _percentiles(baseline)
    figures = {
        "participants": participants,
        "rating_posts": len(latencies),
        "seconds": elapsed,
        "ratings_per_s": len(latencies) / elapsed,
        "rating_p50_ms": p50,
        "rating_p95_ms": p95,
        "rating_p99_ms": p99,
        "baseline_p95_ms": b95,
        "p95_ratio": p95 / b95,
    }
    print(
        f"m2p-eval {__version__} bench survey: {participants} simulated participants at once, "
        f"gunicorn --workers {workers}, {url.split(':')[0]}, {os.cpu_count()} CPU cores"
    )
    print(
        f"  every participant: consent, questions, instructions, {len(latencies) // participants} rated clips"
    )
    print(f"  {'':28}{'p50 ms':>9}{'p95 ms':>9}{'p99 ms':>9}")
    print(f"  {'GET /healthz (baseline)':28}{b50:9.1f}{b95:9.1f}{b99:9.1f}")
    print(f"  {'POST /rate':28}{p50:9.1f}{p95:9.1f}{p99:9.1f}")
    print(f"  rating POST p95 / baseline p95: {figures['p95_ratio']:.2f}x")
    print(
        f"  throughput: {figures['ratings_per_s']:.0f} ratings/s over {elapsed:.1f} s "
        f"(each with the page loads between ratings)"
    )
    return figures
