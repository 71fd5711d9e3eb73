"""``m2p-eval live CKPT`` (play, and watch the pianist move in the browser) and ``m2p-eval bench
live``."""

from __future__ import annotations

import argparse
import re
import threading
from pathlib import Path

from m2p_eval.command import add_command, add_seed
from m2p_eval.errors import InputError


def add_live(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "live",
        "play a keyboard and watch the generated pianist move, in the browser",
        "m2p-eval live authors.pt                 # then open http://127.0.0.1:5050/\n"
        "m2p-eval live demo/model.pt --tempo 96 --metre 3/4   # a model with beat features\n"
        "m2p-eval live authors.pt --file performance.mid      # a file played in real time\n"
        "m2p-eval live authors.pt --port 'Digital Piano MIDI 1'  # a keyboard on the server",
        live_command,
        description=(
            "Serve a page that draws the generated skeleton over the keyboard as the study's "
            "clips do, lights the keys as they sound and plays them. Play on the picture's keys, "
            "the computer's keys or a MIDI keyboard plugged into the computer that runs the "
            "browser (Web MIDI); or from a MIDI port on the server (--port) or a file played in "
            "real time (--file). The page shows the model's own delay and the measured extra "
            "delay. 'Save session' writes the notes (MIDI) and the motion (pose CSV) as a take "
            "under --out."
        ),
    )
    p.add_argument("checkpoint", help="an m2p-eval checkpoint (.pt), e.g. authors.pt")
    p.add_argument("--file", help="a MIDI file played in real time from the page's first visit")
    p.add_argument("--port", help="a MIDI input port on this computer ('list' lists them)")
    p.add_argument("--tempo", type=float, metavar="BPM", help="start a metronome: beats a minute")
    p.add_argument("--metre", default="4/4", help="the metronome's metre (default %(default)s)")
    p.add_argument(
        "--smoothing",
        type=int,
        metavar="FRAMES",
        help="moving-average frames (odd; default the checkpoint's): fewer cut the delay",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default %(default)s)")
    p.add_argument(
        "--http-port", type=int, default=5050, help="port of the page (default %(default)s)"
    )
    p.add_argument(
        "--out", default="live-sessions", help="where saved sessions go (default %(default)s/)"
    )
    p.add_argument(
        "--background",
        metavar="IMAGE",
        help="a still of the camera (PNG/JPEG) under the skeleton, as the study's clips have it "
        "(default: the drawn keyboard)",
    )
    p.add_argument(
        "--study",
        help="a study.toml: its background and frame size (the clips' own picture)",
    )
    p.add_argument(
        "--keyboard",
        metavar="CORNERS",
        help="where the background's keys are, so that they light and can be played: the key "
        "bed's front-left, front-right, back-right and back-left corners, 'x,y x,y x,y x,y' px",
    )
    p.add_argument(
        "--keys",
        default="21-108",
        metavar="LOW-HIGH",
        help="the pitches of --keyboard's lowest and highest keys (default %(default)s: 88 keys)",
    )


def metronome_from(tempo: float | None, metre: str):
    """The metronome of ``--tempo`` and ``--metre`` (None without a tempo)."""
    from m2p_eval.live.session import Metronome

    if tempo is None:
        return None
    if not 20 <= tempo <= 300:
        raise InputError(f"--tempo {tempo:g}: expected 20-300 beats a minute.")
    match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", metre)
    if not match or int(match.group(1)) < 1 or int(match.group(2)) not in (1, 2, 4, 8, 16):
        raise InputError(f"--metre {metre!r}: expected beats/unit such as 3/4 or 6/8.")
    numerator, denominator = int(match.group(1)), int(match.group(2))
    compound = denominator == 8 and numerator % 3 == 0 and numerator > 3
    beats_per_bar = numerator // 3 if compound else numerator
    return Metronome(bpm=float(tempo), beats_per_bar=beats_per_bar)


def build_session(args: argparse.Namespace):
    """The checkpoint, the session and its sources from the options; one sentence if wrong."""
    from m2p_eval.live.session import LiveSession
    from m2p_eval.live.sources import FileSource
    from m2p_eval.model.checkpoint import Checkpoint

    checkpoint = Checkpoint.load(args.checkpoint)
    metronome = metronome_from(args.tempo, args.metre)
    if checkpoint.config.use_beats and metronome is None:
        raise InputError(
            f"{args.checkpoint} uses beat features, which a free player cannot give ahead; start "
            "a metronome (--tempo BPM --metre 3/4) or use a checkpoint without them (the "
            "authors' network, or one trained with --no-beat)."
        )
    if args.smoothing is not None and (args.smoothing < 1 or args.smoothing % 2 == 0):
        raise InputError(f"--smoothing {args.smoothing}: expected a positive odd number of frames.")
    source = FileSource(args.file) if args.file else None
    session = LiveSession(checkpoint, metronome, args.smoothing, file=source)
    return checkpoint, session


def live_picture(args: argparse.Namespace) -> dict:
    """``create_app``'s picture from ``--study``, ``--background``, ``--keyboard`` and
    ``--keys``: {} for the drawn keyboard."""
    from m2p_eval.stimuli.drawing import keyboard_polygons, load_background, parse_corners

    width, height, image = 720, 480, args.background
    if args.study:
        from m2p_eval.study import read_study

        study = read_study(args.study)
        width, height = study.width, study.height
        image = image or (str(study.background) if study.background else None)
    if image is None:
        if args.keyboard:
            raise InputError("--keyboard says where a background's keys are; give --background.")
        return {} if not args.study else {"width": width, "height": height}
    if not Path(image).is_file():
        raise InputError(f"--background {image} does not exist; expected a PNG or JPEG.")
    if not args.study:
        from m2p_eval.study.initialize import image_size

        width, height = image_size(Path(image))
    keys = []
    if args.keyboard:
        low, _, high = args.keys.partition("-")
        if not (low.isdigit() and high.isdigit() and 0 <= int(low) < int(high) <= 127):
            raise InputError(f"--keys {args.keys!r}: expected LOW-HIGH pitches, such as 21-108.")
        keys = keyboard_polygons(parse_corners(args.keyboard), int(low), int(high))
    background = load_background(image, width, height)
    return {"width": width, "height": height, "background": background, "keys": keys}


def live_command(args: argparse.Namespace) -> int:
    from m2p_eval.live.server import LiveServer, create_app
    from m2p_eval.live.sources import read_port
    from m2p_eval.model.midi_port import open_port

    if args.port == "list":
        open_port("list")  # prints the ports
        return 0
    _, session = build_session(args)
    picture = live_picture(args)
    port = open_port(args.port) if args.port else None
    sources = {"file": args.file, "port": args.port}
    app = create_app(session, args.out, Path(args.checkpoint).name, sources, **picture)
    if picture.get("background") is not None and not picture["keys"]:
        print("note: no --keyboard: the picture's keys do not light; play the computer's keys")
    if not session.checkpoint.config.use_beats and session.metronome is None:
        print("no metronome: the checkpoint runs without beat features")
    try:
        server = LiveServer(app, session, args.host, args.http_port)
    except OSError as error:
        if port is not None:
            port.close()
        raise InputError(
            f"--http-port {args.http_port}: cannot listen on {args.host}:{args.http_port} "
            f"({error.strerror or error}); another program may be using that port: choose "
            "another with --http-port (0 picks a free one)."
        ) from None
    stop = threading.Event()
    with server as url:
        if port is not None:
            threading.Thread(target=read_port, args=(port, session, stop), daemon=True).start()
        print(
            f"live: {url}/  (model delay {session.delay_s:.2f} s = {session.delay_frames} frames; "
            "Ctrl-C stops)",
            flush=True,
        )
        try:
            stop.wait()
        except KeyboardInterrupt:
            print("\nstopped")
        finally:
            stop.set()
            if port is not None:
                port.close()
    return 0


def add_bench(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "live",
        "the live page's delays: server processing per note and frame, key press to pose drawn",
        "m2p-eval bench live\nm2p-eval bench live --checkpoint authors.pt --seconds 30",
        bench_command,
    )
    p.add_argument(
        "--seconds", type=float, default=20.0, help="how long to play (default %(default)s)"
    )
    p.add_argument(
        "--interval", type=float, default=0.25, help="seconds between notes (default %(default)s)"
    )
    p.add_argument("--checkpoint", help="checkpoint to time (default: seeded authors' sizes)")
    add_seed(p, "seed of the notes and weights")


def bench_command(args: argparse.Namespace) -> int:
    from m2p_eval.live.bench import run_live_bench

    if not args.seconds > 0 or not args.interval > 0:
        raise InputError("--seconds and --interval must be positive numbers of seconds.")
    run_live_bench(args.checkpoint, args.seconds, args.interval, args.seed)
    return 0


COMMANDS = {"live": add_live}
