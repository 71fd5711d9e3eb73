"""How a stage declares a command: its sub-parser beside its handler.

Each stage's ``commands.py`` has ``COMMANDS``, a mapping of command name to a function that adds
the command's sub-parser (its arguments, defaults, help and example) with :func:`add_command`;
:mod:`m2p_eval.cli` only lists those modules in the study's flow order. A ``commands.py`` imports
nothing heavy at its top (no PyTorch, SciPy, pandas, OpenCV, Flask, SQLAlchemy, matplotlib), so
``--help`` stays fast; its handlers import what they need. Help texts state defaults with
``%(default)s``, so the help says what the parser does.
"""

from __future__ import annotations

import argparse
import textwrap
from collections.abc import Callable, Sequence
from types import ModuleType

#: A command's handler: the parsed arguments in, the exit status out.
Handler = Callable[[argparse.Namespace], int]
#: What adds one command to the ``m2p-eval`` parser.
Declaration = Callable[["argparse._SubParsersAction[argparse.ArgumentParser]"], None]


def add_command(
    sub: argparse._SubParsersAction,
    name: str,
    summary: str,
    example: str,
    handler: Handler,
    description: str = "",
) -> argparse.ArgumentParser:
    """Add the sub-parser of command ``name``, run by ``handler``; returns it for its arguments."""
    parser = sub.add_parser(
        name,
        help=summary,
        description=(description or summary),
        epilog="example:\n" + textwrap.indent(example.strip(), "  "),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(handler=handler)
    return parser


def add_seed(parser: argparse.ArgumentParser, what: str = "seed of everything random") -> None:
    """The ``--seed`` option every command that draws anything has (default 0)."""
    parser.add_argument("--seed", type=int, default=0, help=f"{what} (default %(default)s)")


def run_command(module: ModuleType, argv: Sequence[str]) -> int:
    """Run one command of a stage's ``commands`` module as ``m2p-eval ARGV`` would (the demo's
    steps); bad input raises :class:`~m2p_eval.errors.InputError` as it does there."""
    parser = argparse.ArgumentParser(prog="m2p-eval")
    module.COMMANDS[argv[0]](parser.add_subparsers())
    args = parser.parse_args(list(argv))
    return int(args.handler(args) or 0)
