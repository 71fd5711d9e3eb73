"""Every command the README and the documentation show is one m2p-eval accepts: each ``m2p-eval
...`` line of their code blocks (``$ `` prompts, continuation lines, ``&&`` chains, comments
taken off) parses with the command's own argument parser, so a renamed or removed option in the
docs fails here. What the commands print is run by the tests of each stage."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from m2p_eval.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def shown_commands(text: str) -> list[str]:
    """The m2p-eval command lines of a page's fenced code blocks (in a block with ``$ ``
    prompts, the prompted lines only: the others are what the commands printed)."""
    joined = re.sub(r"\\\n\s*", " ", text)  # continuation lines
    blocks = re.findall(r"^```[^\n]*\n(.*?)^```", joined, flags=re.M | re.S)
    commands = []
    for block in blocks:
        lines = [line.strip() for line in block.split("\n")]
        if any(line.startswith("$ ") for line in lines):
            lines = [line[2:] for line in lines if line.startswith("$ ")]
        for line in lines:
            for part in re.split(r"\s*(?:&&|;|\|)\s*", line):
                part = part.split("  #")[0].split(" # ")[0].strip()
                words = part.split()
                # "m2p-eval survey 'x': ..." is what serve prints, not a command
                if words[:1] == ["m2p-eval"] and (words[1] in COMMANDS or words[1][0] == "-"):
                    commands.append(part)
    return commands


def _cases():
    for page in PAGES:
        for command in shown_commands(page.read_text(encoding="utf-8")):
            yield pytest.param(command, id=f"{page.name}: {command[:60]}")


@pytest.mark.parametrize("command", list(_cases()))
def test_every_command_shown_parses(command):
    argv = shlex.split(command)[1:]
    name = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(name)
    if argv in (["--help"], ["--version"]):
        return
    try:
        args = parser.parse_args(argv)
    except SystemExit as stopped:
        pytest.fail(f"{command!r} does not parse (exit {stopped.code})")
    assert hasattr(args, "handler") or "--help" in argv, command


def test_the_pages_show_commands():
    """The check reads something: the command list page alone shows dozens."""
    assert len(shown_commands((ROOT / "docs" / "commands.md").read_text())) >= 25


def test_the_readme_stays_short():
    """What it is, the two commands, the study in six steps and where to read more: the rest
    is in docs/."""
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= 250, lines
