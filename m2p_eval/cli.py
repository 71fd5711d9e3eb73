"""The one entry point, ``m2p-eval``: a registry of the commands in the study's flow order.

Each command is declared (arguments, defaults, help, example) and handled in its stage's
``commands`` module (see :mod:`m2p_eval.command`); this module only lists them and imports the
one that runs. Bad input ends with one sentence on standard error and exit status 2 (see
:mod:`m2p_eval.errors`); nothing half-written is left behind.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from m2p_eval import __version__
from m2p_eval.errors import InputError

#: Every command and the module that declares it, in the order a study flows.
COMMANDS = {
    # inputs: MIDI, beats and poses; data sets of takes
    "inspect": "m2p_eval.data.commands",
    "import-pose": "m2p_eval.pose.commands",
    "import-video": "m2p_eval.data.commands",
    "synth-data": "m2p_eval.data.commands",
    # the model: import the authors' network, train, generate
    "import-weights": "m2p_eval.model.commands",
    "train": "m2p_eval.model.commands",
    "generate": "m2p_eval.model.commands",
    # evaluation: objective metrics and the paper's experiments
    "evaluate": "m2p_eval.evaluation.commands",
    "fgd-encoder": "m2p_eval.evaluation.commands",
    "experiment": "m2p_eval.evaluation.commands",
    # the study, its stimuli, its survey, its analysis
    "study": "m2p_eval.study.commands",
    "render": "m2p_eval.stimuli.commands",
    "serve": "m2p_eval.survey.commands",
    "export": "m2p_eval.survey.commands",
    "analyze": "m2p_eval.analysis.commands",
    # live: play a keyboard, watch the pianist
    "live": "m2p_eval.live.commands",
    # all of it at once, and speed
    "demo": "m2p_eval.demo.commands",
    "bench": "m2p_eval.bench",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``m2p-eval``: with ``command`` (a known name), only that command's module
    is imported; else every command's, for the list in ``--help``."""
    parser = argparse.ArgumentParser(
        prog="m2p-eval",
        description=(
            "Perception studies of generated pianist motion: the MIDI2Pose model "
            "(Li and Maezawa, ISMIR 2018), its stimuli, survey and analysis."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run 'm2p-eval COMMAND --help' for a command's options and an example.",
    )
    parser.add_argument("--version", action="version", version=f"m2p-eval {__version__}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")
    names = [command] if command in COMMANDS else list(COMMANDS)
    for name in names:
        importlib.import_module(COMMANDS[name]).COMMANDS[name](sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command)
    args = parser.parse_args(argv)
    if not hasattr(args, "handler"):
        parser.print_help()
        return 0
    try:
        return int(args.handler(args) or 0)
    except InputError as error:
        message = " ".join(str(error).split())  # one line, whatever a library put in it
        print(f"m2p-eval: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("m2p-eval: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (| head): stop quietly, as Unix tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
