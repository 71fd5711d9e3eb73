"""``m2p-eval demo``: the whole study on the built-in synthetic data, rated by simulated raters."""

from __future__ import annotations

import argparse
from pathlib import Path

from m2p_eval.command import add_command, add_seed
from m2p_eval.model.config import OBJECTIVES


def add_demo(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "demo",
        "the whole study on the built-in synthetic data, rated by simulated raters",
        "m2p-eval demo\nm2p-eval demo --out demo/ --participants 18 --quick\n"
        "m2p-eval demo --design preference --out demo-preference/\n"
        "m2p-eval demo --conditions 3 --out demo-three/   # and the model without beats\n"
        "m2p-eval demo --objective lively --out demo-lively/   # a livelier training objective",
        demo_command,
        description=(
            "Make the virtual-pianist data set, train MIDI2Pose, write a study, render its clips, "
            "serve the survey on localhost to simulated raters (who answer from what each clip "
            "shows, with noise), export results.csv and analyse it. Every output says that its "
            "data are synthetic and its raters simulated."
        ),
    )
    p.add_argument("--out", default="demo", help="output folder (default %(default)s/)")
    p.add_argument(
        "--participants",
        type=int,
        default=18,
        help="simulated raters (default %(default)s, as the paper)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a small data set, a 2-epoch model and 6 s clips: about a minute",
    )
    add_seed(p, "seed of every step")
    p.add_argument(
        "--jobs", type=int, default=2, help="clips rendered in parallel (default %(default)s)"
    )
    p.add_argument(
        "--design",
        choices=("rating", "preference", "appropriateness"),
        default="rating",
        help="what the raters judge: rating (one clip at a time, the paper's), preference "
        "(which of two looks more human) or appropriateness (which fits the music); default "
        "%(default)s",
    )
    p.add_argument(
        "--conditions",
        type=int,
        choices=(2, 3),
        help="2: the recorded motion and the model; 3: and the model trained without its beat "
        "branch (default: 2 for rating, 3 for the side-by-side designs)",
    )

    p.add_argument(
        "--objective",
        choices=list(OBJECTIVES),
        default="paper",
        help="the training objective of the demo's model(s) (default %(default)s: the paper's), velocity or "
        "lively (see m2p-eval experiment objective)",
    )


def demo_command(args: argparse.Namespace) -> int:
    from m2p_eval.demo.run import run_demo

    return run_demo(
        Path(args.out),
        args.participants,
        args.quick,
        args.seed,
        args.jobs,
        args.design,
        args.conditions,
        args.objective,
    )


COMMANDS = {"demo": add_demo}
