"""200 simulated participants at once against the production server command (gunicorn, four
workers), some resubmitting answers, some reloading pages, and one worker killed mid-run:
afterwards exactly one row per participant and stimulus, none lost, none duplicated, none
changed, and the balanced subsets (three conditions, four of twelve clips each) still balanced:
every slot given once, every cell as often as the Latin square says. On SQLite (the default) and
on a real PostgreSQL server."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import pytest
import sqlalchemy as sa

from m2p_eval.survey.config import read_survey_config
from m2p_eval.survey.export import results_csv
from m2p_eval.survey.order import balanced_subset
from m2p_eval.survey.server import production_server
from m2p_eval.survey.simulate import SimulatedParticipant
from m2p_eval.survey.storage import Store, make_engine, participants, ratings
from tests.helpers import tiny_survey_study

pytestmark = pytest.mark.slow  # the whole module: make test-quick leaves it out

PARTICIPANTS = 200


def _workers(master: int) -> set[int]:
    found = subprocess.run(["pgrep", "-P", str(master)], capture_output=True, text=True)
    return {int(pid) for pid in found.stdout.split()}


def _rater(seed: int):
    return lambda clip, _video: 1 + (int(clip, 16) + seed) % 5


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_many_participants_a_killed_worker_and_nothing_lost(backend, tmp_path, request):
    study = tiny_survey_study(
        tmp_path,
        pieces=4,
        conditions=("human", "beats", "nobeats"),
        survey="clips_per_participant = 4\nenrolments_per_minute = 0\n",  # one address
    )
    if backend == "sqlite":
        db = f"sqlite:///{tmp_path / 'survey.sqlite'}"
    else:
        import psycopg

        url = sa.engine.make_url(request.getfixturevalue("postgres_url"))
        with psycopg.connect(
            host=url.host, port=url.port, user="postgres", dbname="postgres", autocommit=True
        ) as conn:
            conn.execute("CREATE DATABASE load_test")
        db = url.set(database="load_test").render_as_string(hide_password=False)
    config = read_survey_config(study)
    people = [
        SimulatedParticipant(
            "",
            _rater(k),
            prolific_pid=f"load-{k:03d}",
            resubmit=0.3 if k % 3 == 0 else 0.0,
            reload=0.3 if k % 3 == 1 else 0.0,
            seed=k,
        )
        for k in range(PARTICIPANTS)
    ]
    log = tmp_path / "server.log"
    with production_server(study, db, workers=4, log=log) as (base, server):
        for person in people:
            person.base_url = base
        before = _workers(server.pid)
        assert len(before) == 4
        killed = []

        def kill_one_worker_mid_run() -> None:
            while sum(len(p.answers) for p in people) < PARTICIPANTS * config.n_trials // 3:
                time.sleep(0.05)
            victim = min(_workers(server.pid))
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

        killer = threading.Thread(target=kill_one_worker_mid_run, daemon=True)
        killer.start()
        started = time.perf_counter()
        with ThreadPoolExecutor(max_workers=PARTICIPANTS) as pool:
            results = list(pool.map(lambda person: person.run(), people))
        elapsed = time.perf_counter() - started
        killer.join(timeout=5)
        assert killed, "the worker was not killed"
        deadline = time.monotonic() + 20
        while len(_workers(server.pid)) < 4 and time.monotonic() < deadline:
            time.sleep(0.1)
        after = _workers(server.pid)
        assert killed[0] not in after and len(after) == 4  # gunicorn replaced it
    retried = sum(p.failures for p in people)
    posts = sum(len(p.rating_latencies_s) for p in people)
    print(
        f"\n{backend}: {PARTICIPANTS} participants, {posts} rating POSTs in {elapsed:.1f} s, "
        f"{retried} requests retried after the kill"
    )
    store = Store(make_engine(db))
    try:
        with store.engine.connect() as conn:
            stored = conn.execute(
                sa.select(
                    participants.c.prolific_pid,
                    ratings.c.clip_id,
                    ratings.c.rating,
                    ratings.c.position,
                ).select_from(
                    ratings.join(
                        participants, participants.c.participant_id == ratings.c.participant_id
                    )
                )
            ).all()
            done = conn.execute(
                sa.select(sa.func.count())
                .select_from(participants)
                .where(participants.c.step == "done")
            ).scalar()
        text, counts = results_csv(store)
        store_slots = store.assignment_counts()
    finally:
        store.engine.dispose()
    assert done == PARTICIPANTS and counts["completed"] == PARTICIPANTS
    assert len(stored) == PARTICIPANTS * config.n_trials  # none lost, none duplicated
    by_person: dict[str, dict[str, int]] = {}
    positions: dict[str, list[int]] = {}
    for pid, clip, rating, position in stored:
        by_person.setdefault(pid, {})[clip] = rating
        positions.setdefault(pid, []).append(position)
    for k, answers in enumerate(results):
        pid = f"load-{k:03d}"
        assert by_person[pid] == answers  # exactly what each participant answered
        assert sorted(positions[pid]) == list(range(config.n_trials))
    assert counts["rows"] == PARTICIPANTS * config.n_stimuli
    # balanced under load and faults: slots 0..199 once each, so each cell as in the square
    assert store_slots == dict.fromkeys(range(PARTICIPANTS), 1)
    expected = Counter(
        cell for slot in range(PARTICIPANTS) for cell in balanced_subset(config, slot)
    )
    given = Counter(
        (config.clips[clip].piece, config.clips[clip].condition)
        for answers in results
        for clip in answers
        if config.clips[clip].kind == "trial"
    )
    assert given == expected and max(given.values()) - min(given.values()) <= 1
