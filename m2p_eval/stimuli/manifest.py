"""The stimulus manifest: the only key from the random stimulus ids to pieces and conditions.

``manifest.csv`` has DESIGN.md's columns ``stimulus_id, piece, condition, performer, take,
start_s, duration_s, file, sha256`` and, after them, ``inputs_sha256`` (a hash of everything the
clip was made from, so rendering again can skip clips whose inputs have not changed). Lines
starting with ``#`` say what made the file.

Stimulus ids are HMAC-SHA256 of the piece and condition keyed by the study's name and seed, cut
to 12 hex digits: the same study gives the same ids (reproducible), and without the seed nobody
can tell from an id which piece or condition it is. File names are ``<stimulus_id>.mp4``.
"""

from __future__ import annotations

import csv
import hashlib
import hmac
import io
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically

CONDITIONS = ("human", "generated")


@dataclass(frozen=True)
class ManifestRow:
    """One rendered clip."""

    stimulus_id: str
    piece: str
    condition: str
    performer: str
    take: str
    start_s: float
    duration_s: float
    file: str
    sha256: str
    inputs_sha256: str


COLUMNS = tuple(f.name for f in fields(ManifestRow))


def stimulus_id(study_name: str, seed: int, piece: str, condition: str) -> str:
    """A 12-hex-digit id that reveals neither piece nor condition without the study's seed."""
    key = f"{study_name}\x00{seed}".encode()
    return hmac.new(key, f"{piece}\x00{condition}".encode(), hashlib.sha256).hexdigest()[:12]


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(
    path: str | Path, rows: Iterable[ManifestRow], provenance: Mapping[str, str]
) -> Path:
    """Write atomically, rows sorted by stimulus id (an order that says nothing)."""
    path = Path(path)
    buffer = io.StringIO()
    for key, value in provenance.items():
        buffer.write(f"# {key}: {' '.join(str(value).split())}\n")
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in sorted(rows, key=lambda r: r.stimulus_id):
        record = asdict(row)
        record["start_s"] = f"{row.start_s:.6f}"
        record["duration_s"] = f"{row.duration_s:.6f}"
        writer.writerow(record)
    write_atomically(path, buffer.getvalue())
    return path


def read_manifest(path: str | Path) -> list[ManifestRow]:
    """Read a manifest, checking its columns and values; InputError names the row."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"{path} does not exist; run 'm2p-eval render' to make the stimuli first.", path
        )
    lines = [
        line for line in path.read_text(encoding="utf-8").splitlines() if not line.startswith("#")
    ]
    reader = csv.DictReader(lines)
    missing = [c for c in COLUMNS[:-1] if c not in (reader.fieldnames or [])]
    if missing:
        raise InputError(
            f"{path} lacks the column(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}.", path
        )
    rows = []
    for number, record in enumerate(reader, start=2):
        where = f"{path}, row {number}"
        if record["condition"] not in CONDITIONS:
            raise InputError(
                f"{where}: condition {record['condition']!r}; expected human or generated.", path
            )
        try:
            start_s, duration_s = float(record["start_s"]), float(record["duration_s"])
        except ValueError:
            raise InputError(
                f"{where}: start_s and duration_s must be numbers of seconds.", path
            ) from None
        rows.append(
            ManifestRow(
                record["stimulus_id"],
                record["piece"],
                record["condition"],
                record["performer"],
                record["take"],
                start_s,
                duration_s,
                record["file"],
                record["sha256"],
                record.get("inputs_sha256", "") or "",
            )
        )
    ids = [r.stimulus_id for r in rows]
    if len(set(ids)) != len(ids):
        raise InputError(f"{path} lists a stimulus_id twice.", path)
    return rows
