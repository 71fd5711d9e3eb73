"""``m2p-eval bench TARGET``: speed measurements, each declared by its stage's ``commands``
module (``add_bench``) and printed as ratios against a baseline measured in the same run."""

from __future__ import annotations

import argparse
import importlib

from m2p_eval.command import add_command

#: The benchmarks, in the study's flow order, and the stage module that declares each.
TARGETS = {
    "video": "m2p_eval.data.commands",
    "model": "m2p_eval.model.commands",
    "stimuli": "m2p_eval.stimuli.commands",
    "survey": "m2p_eval.survey.commands",
    "live": "m2p_eval.live.commands",
}


def add_bench(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "bench",
        "measure speed: a video's poses, the model (offline, online, a reference loop), stimulus rendering, the survey under load",
        "m2p-eval bench model\nm2p-eval bench model --checkpoint authors.pt --seconds 60\n"
        "m2p-eval bench stimuli --clips 32 --jobs 2\nm2p-eval bench survey --participants 100\n"
        "m2p-eval bench live\nm2p-eval bench video",
        lambda args: p.error("name what to measure: " + ", ".join(TARGETS)),
    )
    targets = p.add_subparsers(title="what to measure", metavar="TARGET")
    for module in TARGETS.values():
        importlib.import_module(module).add_bench(targets)


COMMANDS = {"bench": add_bench}
