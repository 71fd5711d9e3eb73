"""What one analysis holds (:class:`Analysis`) and how it becomes files (:func:`write`).

Every design's analysis ends as the same object: its tables (each a CSV file), its figures (PNG
and PDF bytes), the report's blocks (written as report.md and report.html) and the content of
results.json. :func:`write` stages every file in a folder beside the output folder and moves
them in at the end, so an interrupted run leaves no half-written output.
"""

from __future__ import annotations

import io
import os
import platform
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from m2p_eval import __version__
from m2p_eval.analysis.figures import FigureFiles
from m2p_eval.analysis.report import Block, write_report
from m2p_eval.analysis.settings import FORMATS
from m2p_eval.errors import InputError
from m2p_eval.provenance import header_text
from m2p_eval.spreadsheet import spreadsheet_frame


@dataclass(frozen=True)
class CommandLine:
    """The report's ``command:`` line: the ``m2p-eval analyze`` call that makes these files,
    finished by :func:`write` with the output folder."""

    source: str
    options: str

    def text(self, folder: str | Path) -> str:
        return f"command: m2p-eval analyze {self.source} -o {folder}{self.options}"


@dataclass
class Analysis:
    """One study's analysis, every output in memory.

    ``design``: ``paired`` (human and generated, each participant rating both), ``conditions``
    (three or more conditions, or balanced subsets that pair nothing), ``preference`` or
    ``appropriateness`` (side by side). ``tables``: file name -> table, each written as CSV
    under the shared provenance header; ``figures``: file stem -> {"png": bytes, "pdf":
    bytes}; ``blocks``: the report (headings, paragraphs, tables, figures by file name);
    ``results``: results.json's content; ``flags``: the participants flagged (participant_id,
    reasons) and ``excluded`` those left out; ``console``: what the command prints.
    """

    design: str
    summary: str
    title: str
    provenance: dict[str, str]
    tables: dict[str, pd.DataFrame]
    figures: dict[str, FigureFiles]
    blocks: list[Block]
    results: dict[str, object]
    flags: pd.DataFrame
    excluded: list[str]
    console: list[str] = field(default_factory=list)
    #: the files the command lists before and after the report's, as it names them
    listed: tuple[list[str], list[str]] = ([], [])

    def files(self, formats: set[str] | tuple[str, ...] = FORMATS) -> str:
        """The written files as the command lists them: ``per_piece.csv, figure.png/.pdf, ...``."""
        reports = [
            f"report.{f}" if f != "json" else "results.json" for f in FORMATS if f in formats
        ]
        return ", ".join([*self.listed[0], *reports, *self.listed[1]])


def csv_with_provenance(table: pd.DataFrame, provenance: dict[str, str]) -> str:
    """A table as CSV text under ``# key: value`` provenance lines (floats to 10 digits; text
    guarded as :mod:`m2p_eval.spreadsheet` says)."""
    buffer = io.StringIO()
    buffer.write(header_text(provenance))
    spreadsheet_frame(table).to_csv(buffer, index=False, lineterminator="\n", float_format="%.10g")
    return buffer.getvalue()


def parse_formats(text: str) -> set[str]:
    """``md,html,json`` -> {"md", "html", "json"}; anything else is refused."""
    formats = {f.strip() for f in text.split(",") if f.strip()}
    if not formats or formats - set(FORMATS):
        raise InputError(
            f"--format {text!r}: expected some of {', '.join(FORMATS)}, comma-separated."
        )
    return formats


def write(
    analysis: Analysis, folder: str | Path, formats: set[str] | tuple[str, ...] = FORMATS
) -> Path:
    """Write every output of ``analysis`` into ``folder`` in one step: the tables (CSV), the
    figures (PNG, PDF), then the report in ``formats`` (md, html, json); returns the folder.

    >>> import tempfile
    >>> from m2p_eval.analysis import analyze, example_ratings
    >>> folder = Path(tempfile.mkdtemp()) / "analysis"
    >>> sorted(p.name for p in write(analyze(example_ratings()), folder, {"md"}).iterdir())[:4]
    ['answers.pdf', 'answers.png', 'answers_by_piece.pdf', 'answers_by_piece.png']
    """
    unknown = set(formats) - set(FORMATS)
    if unknown:
        raise InputError(f"formats {sorted(unknown)}: expected some of {', '.join(FORMATS)}.")
    out = Path(folder)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".analyze-", dir=out.parent) as staging_name:
        staging = Path(staging_name)
        for name, table in analysis.tables.items():
            (staging / name).write_text(csv_with_provenance(table, analysis.provenance))
        for stem, files in analysis.figures.items():
            for fmt, data in files.items():
                (staging / f"{stem}.{fmt}").write_bytes(data)
        blocks = [_placed(block, staging, folder) for block in analysis.blocks]
        write_report(staging, blocks, analysis.title, set(formats), analysis.results)
        out.mkdir(parents=True, exist_ok=True)
        for path in sorted(staging.iterdir()):
            os.replace(path, out / path.name)
    return out


def _placed(block: Block, staging: Path, folder: str | Path) -> Block:
    """A block as written: a figure's file name as its staged path (the HTML embeds it), the
    command line with the output folder."""
    kind, content = block
    if kind == "img":
        name, alt = content
        return kind, (staging / name, alt)
    if kind == "list":
        return kind, [i.text(folder) if isinstance(i, CommandLine) else i for i in content]
    return block


def make_provenance(facts: dict, note: str | None, **entries: str) -> dict[str, str]:
    """The header every output file of one analysis shares: what made it, from which input,
    ``entries`` (settings, the difference's direction, ...), and the note line."""
    provenance = {
        "made_by": f"m2p-eval {__version__} analyze",
        "input": f"{facts['path']} (sha256 {facts['sha256']})",
        **entries,
    }
    if facts.get("pseudonym_key"):
        provenance["participants"] = "keyed pseudonyms of the file's ids (HMAC-SHA256)"
    if note:
        provenance["note"] = " ".join(note.split())
    return provenance


def note_blocks(provenance: dict[str, str]) -> list[Block]:
    """The report's note paragraph, when the analysis has a note."""
    return [("p", "Note: " + provenance["note"])] if "note" in provenance else []


def versions() -> dict[str, str]:
    """The versions of the software that computed the analysis."""
    import matplotlib
    import numpy as np
    import scipy

    return {
        "m2p-eval": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pandas": pd.__version__,
        "matplotlib": matplotlib.__version__,
    }
