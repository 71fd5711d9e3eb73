"""``m2p-eval serve`` (the survey), ``m2p-eval export`` (results.csv) and ``m2p-eval bench survey``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from m2p_eval.command import add_command, add_seed
from m2p_eval.errors import InputError

SERVE_DESCRIPTION = """\
Serve the study's survey (consent, about you, instructions, a sound check, practice, every
clip in each participant's own random order with pauses, a completion code) and the
experimenter's admin page. Ratings are kept in a SQLite database under survey/ beside the
study file unless --db names another.

The experimenter's page: http://HOST:PORT/admin
  Sign in with the admin token: the value of M2P_ADMIN_TOKEN if set, else one made once,
  kept in the database and printed at start. The page shows who is where, where people
  drop out, completion times, suspicious raters (from the server's own clock), complete
  human/generated pairs per piece, clips that fail to play, a results.csv download, and a
  switch to close and reopen enrolment. Mean ratings stay hidden until asked for (each look
  is logged) unless --show-means is given. GET /admin/progress.json with the header
  "Authorization: Bearer TOKEN" gives the same as JSON.

Prolific: give Prolific the study URL
  https://HOST/?PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}
  and set [survey] completion_code / completion_url (and require_prolific) in study.toml.

In production: HTTPS in front (e.g. nginx), PostgreSQL, several workers:
  M2P_ADMIN_TOKEN=... M2P_SECURE_COOKIES=1 M2P_PROXY_HOPS=1 m2p-eval serve study.toml \\
    --host 127.0.0.1 --port 8000 --workers 4 --db postgresql+psycopg://survey@localhost/survey
or under gunicorn directly (see m2p_eval/survey/app.py for every M2P_* setting)."""


def add_serve(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "serve",
        "run the survey: participants rate the rendered clips in a browser",
        "m2p-eval serve study.toml\n"
        "m2p-eval serve study.toml --host 0.0.0.0 --port 8000 --workers 4 "
        "--db postgresql+psycopg://survey@localhost/survey",
        serve_command,
        description=SERVE_DESCRIPTION,
    )
    p.add_argument("study", help="the study file (study.toml), rendered with 'm2p-eval render'")
    p.add_argument(
        "--db", help="database URL (default: sqlite:///survey/survey.sqlite beside the study)"
    )
    p.add_argument(
        "--stimuli", help="the rendered clips' folder (default: stimuli/ beside the study)"
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default %(default)s)")
    p.add_argument("--port", type=int, default=5000, help="port (default %(default)s)")
    p.add_argument(
        "--workers", type=int, default=1, help="server processes (gunicorn; default %(default)s)"
    )
    p.add_argument("--threads", type=int, default=8, help="threads a process (default %(default)s)")
    p.add_argument("--access-log", action="store_true", help="print one line per request")
    p.add_argument(
        "--show-means",
        action="store_true",
        help="show the mean ratings on the admin page from the start (logged; default: hidden)",
    )


def add_export(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "export",
        "write the survey's ratings to results.csv (one row per rating)",
        "m2p-eval export study.toml -o results.csv\n"
        "m2p-eval export --db postgresql+psycopg://survey@localhost/survey -o results.csv",
        export_command,
    )
    p.add_argument("study", nargs="?", help="the study file (its default database)")
    p.add_argument("--db", help="database URL, as given to 'm2p-eval serve'")
    p.add_argument("-o", "--output", required=True, help="the CSV to write (results.csv)")
    p.add_argument(
        "--completed-only", action="store_true", help="only participants who finished the study"
    )
    p.add_argument("--note", help="a line to record in the file, e.g. 'pilot, lab 2'")


COMMANDS = {"serve": add_serve, "export": add_export}


def add_bench(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "survey",
        "the survey under load: ratings a second and response times, against a /healthz baseline",
        "m2p-eval bench survey\nm2p-eval bench survey --participants 100 --workers 4",
        bench_command,
    )
    p.add_argument(
        "--participants",
        type=int,
        default=100,
        help="simulated participants at once (default %(default)s)",
    )
    p.add_argument("--workers", type=int, default=4, help="gunicorn workers (default %(default)s)")
    p.add_argument("--study", help="a rendered study to serve (default: placeholder clips)")
    p.add_argument("--db", help="database URL (default: a throwaway SQLite file)")
    add_seed(p, "seed of the simulated participants")


def bench_command(args: argparse.Namespace) -> int:
    from m2p_eval.survey.bench import run_survey_benchmark

    if args.participants < 1 or args.workers < 1:
        raise InputError("--participants and --workers must be at least 1.")
    run_survey_benchmark(
        participants=args.participants,
        workers=args.workers,
        study=args.study,
        db=args.db,
        seed=args.seed,
    )
    return 0


def _database_error(url: str, error: Exception) -> InputError:
    import sqlalchemy as sa

    shown = sa.engine.make_url(url).render_as_string(hide_password=True)
    reason = " ".join(str(getattr(error, "orig", error)).split())[:200]
    return InputError(f"cannot use the database {shown} ({reason}).")


def serve_command(args: argparse.Namespace) -> int:
    import sqlalchemy as sa

    from m2p_eval.study import Workspace
    from m2p_eval.survey.app import create_app
    from m2p_eval.survey.state import survey_state

    try:
        app = create_app(
            args.study, args.db, args.stimuli, announce=False, show_means=args.show_means
        )
    except sa.exc.OperationalError as error:
        raise _database_error(args.db or "sqlite://", error) from None
    survey = survey_state(app)
    config = survey.config
    host = args.host if ":" not in args.host else f"[{args.host}]"
    base = f"http://{host}:{args.port}"
    subset = (
        f" of {len(config.cells)}, a balanced subset" if config.survey.clips_per_participant else ""
    )
    design = f", {config.study.design} design" if config.side_by_side else ""
    print(
        f"m2p-eval survey {config.study.name!r}: {config.n_trials} clips a participant "
        f"({config.n_practice} practice, {config.n_stimuli} stimuli{subset}{design}, "
        f"{len(config.of_kind('check'))} attention checks"
        f"{', after a sound check' if config.survey.sound_check else ''}); database {survey.database}"
    )
    print(
        f"  the consent page says it takes about {config.expected_minutes} minutes "
        f"({config.n_trials} clips of about {config.clip_s:.0f} s, answers and the first pages)"
    )
    print(
        f"  participants:  {base}/   (Prolific: {base}/?PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}&STUDY_ID={{{{%STUDY_ID%}}}}&SESSION_ID={{{{%SESSION_ID%}}}})"
    )
    print(f"  experimenter:  {base}/admin   admin token: {survey.admin_token}")
    print(f"  results:       m2p-eval export --db '{survey.database}' -o results.csv")
    print("  stop with Ctrl-C", flush=True)
    environment = {
        "M2P_STUDY": str(Path(args.study).resolve()),
        "M2P_DB": args.db or Workspace.of(config.study.path).database_url,
        "M2P_ADMIN_TOKEN": survey.admin_token,
        "M2P_SECRET_KEY": app.config["SECRET_KEY"],
    }
    if args.stimuli:
        environment["M2P_STIMULI"] = str(Path(args.stimuli).resolve())
    if args.show_means:
        environment["M2P_SHOW_MEANS"] = "1"
    try:
        from gunicorn.app.base import BaseApplication
    except ImportError:  # on Windows there is no gunicorn: Werkzeug's threaded server instead
        from m2p_eval.survey.server import NamelessHandler

        app.run(host=args.host, port=args.port, threaded=True, request_handler=NamelessHandler)
        return 0

    class Server(BaseApplication):
        def load_config(self) -> None:
            self.cfg.set("bind", f"{args.host}:{args.port}")
            self.cfg.set("workers", args.workers)
            self.cfg.set("threads", args.threads)
            self.cfg.set("accesslog", "-" if args.access_log else None)
            self.cfg.set("graceful_timeout", 5)

        def load(self):
            os.environ.update(environment)
            if args.workers == 1:
                return app
            return create_app(announce=False)

    Server().run()
    return 0


def export_command(args: argparse.Namespace) -> int:
    import sqlalchemy as sa

    from m2p_eval.study import Workspace
    from m2p_eval.survey.export import export_results
    from m2p_eval.survey.storage import Store, make_engine, participants

    if args.db:
        url = args.db
    elif args.study:
        study = Path(args.study)
        if not study.is_file():
            raise InputError(f"{study} does not exist; expected the study file (study.toml).")
        database = Workspace.of(study).database
        if not database.is_file():
            raise InputError(f"{database} does not exist; no one has taken the survey yet.")
        url = Workspace.of(study).database_url
    else:
        raise InputError("give the study file or --db URL of the survey's database.")
    if url.startswith("sqlite"):
        database = sa.engine.make_url(url).database
        if database and not Path(database).is_file():
            raise InputError(f"--db: {database} does not exist.")
    store = Store(make_engine(url))
    try:
        if not sa.inspect(store.engine).has_table(participants.name):
            raise InputError(f"{url} holds no survey; was it the database 'm2p-eval serve' used?")
        counts = export_results(store, args.output, args.completed_only, args.note or "")
    except sa.exc.OperationalError as error:
        raise _database_error(url, error) from None
    finally:
        store.engine.dispose()
    print(
        f"wrote {args.output}: {counts['rows']} ratings from {counts['participants']} "
        f"participant(s), {counts['completed']} completed",
        file=sys.stdout,
    )
    _print_flagged(Path(args.output))
    return 0


def _print_flagged(results: Path) -> None:
    """Who in the exported ratings deserves a look, and why: the rule /admin and analyze's
    flags.csv apply (:mod:`m2p_eval.study.screening`)."""
    from m2p_eval.study.screening import flag_participants, results_frame

    frame = results_frame(results.read_text(encoding="utf-8"))
    flags = flag_participants(frame) if len(frame) else frame
    if not len(flags):
        print("no participant flagged")
        return
    print(f"{len(flags)} participant(s) flagged (analyze lists them in flags.csv):")
    for row in flags.itertuples():
        print(f"  {row.participant_id}: {row.reasons}")
