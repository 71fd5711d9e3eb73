"""What made a file: ``# key: value`` header lines, and the sha256 of a file.

Every CSV the project writes (pose files, the manifest, results.csv, per_piece.csv, metrics,
experiment results) starts with such lines, so ``pandas.read_csv(path, comment="#")`` reads the
table and :func:`read_header` the provenance. A value is kept on one line (runs of white space,
newlines included, become one space). Like :mod:`m2p_eval.errors`, every stage may import this.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from os import PathLike
from pathlib import Path

from m2p_eval import __version__


def one_line(value: object) -> str:
    """``value`` as text on one line: runs of white space (newlines too) become one space."""
    return " ".join(str(value).split())


def made_by(command: str) -> str:
    """The ``made_by`` value: this package, its version and the command, e.g. ``m2p-eval 0.1.0 render``."""
    return f"m2p-eval {__version__} {command}"


def header_lines(provenance: Mapping[str, object]) -> list[str]:
    """The header as lines without line ends, ``# key: value`` each."""
    return [f"# {one_line(key)}: {one_line(value)}" for key, value in provenance.items()]


def header_text(provenance: Mapping[str, object]) -> str:
    """The header as text, each line ended by ``\\n`` (empty for no provenance)."""
    return "".join(line + "\n" for line in header_lines(provenance))


def parse_header(lines: Iterable[str]) -> dict[str, str]:
    """The ``key: value`` pairs of the comment lines among ``lines`` (other lines are ignored).

    A comment line without a colon (free text) is skipped; a later key replaces an earlier one.
    """
    provenance: dict[str, str] = {}
    for line in lines:
        stripped = line.strip()
        if not stripped.startswith("#"):
            continue
        key, sep, value = stripped[1:].partition(":")
        if sep and key.strip():
            provenance[key.strip()] = value.strip()
    return provenance


def read_header(path: str | PathLike[str]) -> dict[str, str]:
    """The provenance of a file: its leading ``# key: value`` lines, up to the first other line."""
    lines = []
    with open(path, encoding="utf-8-sig") as stream:
        for line in stream:
            if not line.lstrip().startswith("#"):
                break
            lines.append(line)
    return parse_header(lines)


def strip_header(text: str) -> tuple[dict[str, str], str]:
    """Split a file's text into its leading header (parsed) and the rest (the table)."""
    lines = text.splitlines(keepends=True)
    count = 0
    while count < len(lines) and lines[count].lstrip().startswith("#"):
        count += 1
    return parse_header(lines[:count]), "".join(lines[count:])


def file_sha256(path: str | PathLike[str]) -> str:
    """The SHA-256 of a file's bytes, as 64 hex digits (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(Path(path), "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
