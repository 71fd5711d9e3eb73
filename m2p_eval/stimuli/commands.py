"""``m2p-eval render`` (the study's clips and manifest) and ``m2p-eval bench stimuli``."""

from __future__ import annotations

import argparse

from m2p_eval.command import add_command, add_seed
from m2p_eval.errors import InputError


def add_render(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "render",
        "render the study's clips (MP4, H.264/AAC) and stimuli/manifest.csv",
        "m2p-eval render study.toml\nm2p-eval render study.toml --out stimuli/ --jobs 2 --force",
        render_command,
        description=(
            "Render one MP4 per piece and condition: the same excerpt and the same fixed-velocity "
            "FluidSynth audio for both conditions, the skeleton from the recorded pose (human) or "
            "the model (generated). Clips whose inputs have not changed are kept."
        ),
    )
    p.add_argument("study", help="the study file (study.toml)")
    p.add_argument("--out", help="output folder (default: stimuli/ beside the study file)")
    p.add_argument(
        "--jobs", type=int, default=1, help="clips rendered in parallel (default %(default)s)"
    )
    p.add_argument("--force", action="store_true", help="render every clip again")


COMMANDS = {"render": add_render}


def render_command(args: argparse.Namespace) -> int:
    from m2p_eval.stimuli.render import render_study
    from m2p_eval.study import read_study

    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, not {args.jobs}.")
    study = read_study(args.study)
    manifest, rendered, kept = render_study(study, args.out, jobs=args.jobs, force=args.force)
    print(f"wrote {manifest}: {rendered} clips rendered, {kept} unchanged and kept")
    print(f"check them before the study: {manifest.parent / 'index.html'} (experimenter only)")
    return 0


def add_bench(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "stimuli",
        "what one 15 s clip costs (synthesis, drawing, encoding) beside ffmpeg alone",
        "m2p-eval bench stimuli\nm2p-eval bench stimuli --clips 32 --jobs 2",
        bench_command,
    )
    p.add_argument(
        "--clips",
        type=int,
        default=0,
        help="also render this many clips in parallel (default %(default)s)",
    )
    p.add_argument(
        "--jobs", type=int, default=2, help="worker processes for --clips (default %(default)s)"
    )
    add_seed(p, "seed of the test clip")


def bench_command(args: argparse.Namespace) -> int:
    from m2p_eval.stimuli.bench import run_stimuli_benchmark

    if args.clips < 0 or args.jobs < 1:
        raise InputError("--clips must be at least 0 and --jobs at least 1.")
    run_stimuli_benchmark(clips=args.clips, jobs=args.jobs, seed=args.seed)
    return 0
