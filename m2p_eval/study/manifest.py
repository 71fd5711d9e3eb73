"""The stimulus manifest, ``manifest.csv``: the only key from the stimulus ids to the conditions.

Columns: ``stimulus_id, piece, condition, performer, take, start_s, duration_s, file, sha256``
and, after them, ``inputs_sha256`` (a hash of everything the clip was made from, so rendering
again can skip clips whose inputs have not changed), ``kind, item, answers, language``
(practice clips and attention checks, which render makes from excerpts that are not stimuli)
and, in side-by-side studies only, ``right_condition, left_source, right_source``. Leading ``# key: value`` lines say what made
the file (:mod:`m2p_eval.provenance`). Rows are sorted by stimulus id, an order that says nothing;
``file`` is the clip's name beside the manifest, ``<stimulus_id>.mp4``. ``render`` writes it, the
survey and the demo read it.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from os import PathLike
from pathlib import Path

from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically
from m2p_eval.provenance import file_sha256, header_text, strip_header
from m2p_eval.study.ids import CONDITION_NAME


@dataclass(frozen=True)
class ManifestRow:
    """One rendered clip (``start_s`` and ``duration_s`` in seconds of the performance)."""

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
    #: ``stimulus`` (analysed), ``practice``, ``check`` (an attention check) or ``sound`` (the
    #: sound check's notes, no skeleton; ``answers`` is how many).
    kind: str = "stimulus"
    #: The practice or check this clip is (its language variants share it); empty for stimuli.
    item: str = ""
    #: A check's right answers (ratings, e.g. ``2``); empty otherwise.
    answers: str = ""
    #: The language of a check's drawn instruction; empty otherwise.
    language: str = ""
    #: The clip's audio as synthesised: its integrated loudness (LUFS, ITU-R BS.1770) and the
    #: gain render gave it (dB; a piece's conditions share it), both to 0.01; empty in a
    #: manifest from before loudness normalisation.
    loudness_lufs: str = ""
    gain_db: str = ""
    #: Side-by-side designs: the right half's condition (``condition`` is the left half's) ...
    right_condition: str = ""
    #: ... and, for appropriateness, the piece whose excerpt each half's motion was made for
    #: (the clip's own piece: the matched half; another: the mismatched one). Empty otherwise.
    left_source: str = ""
    right_source: str = ""

    @property
    def side_by_side(self) -> bool:
        return bool(self.right_condition)

    @property
    def matched_side(self) -> str:
        return matched_side(self.piece, self.left_source)


def matched_side(piece: str, left_source: str) -> str:
    """Appropriateness: ``left`` or ``right``, the half whose motion was made for the clip's
    own piece (whose music plays); empty for other clips."""
    if not left_source:
        return ""
    return "left" if left_source == piece else "right"


COLUMNS = tuple(f.name for f in fields(ManifestRow))
#: Written only by side-by-side studies (a rating study's manifest is as it always was).
SIDE_COLUMNS = ("right_condition", "left_source", "right_source")
#: The first nine columns are required; render's own bookkeeping and the kinds are optional
#: (a manifest without ``kind`` lists stimuli only).
REQUIRED = COLUMNS[:9]
KINDS = ("stimulus", "practice", "check", "sound")


def write_manifest(
    path: str | PathLike[str], rows: Iterable[ManifestRow], provenance: Mapping[str, object]
) -> Path:
    """Write atomically, rows sorted by stimulus id."""
    buffer = io.StringIO()
    buffer.write(header_text(provenance))
    rows = sorted(rows, key=lambda r: r.stimulus_id)
    columns = COLUMNS if any(r.side_by_side for r in rows) else COLUMNS[: -len(SIDE_COLUMNS)]
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        record = {key: value for key, value in asdict(row).items() if key in columns}
        record["start_s"] = f"{row.start_s:.6f}"
        record["duration_s"] = f"{row.duration_s:.6f}"
        writer.writerow(record)
    return write_atomically(path, buffer.getvalue())


def read_manifest(path: str | PathLike[str]) -> list[ManifestRow]:
    """Read a manifest, checking its columns and values; InputError names the row."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"{path} does not exist; render the study first (run 'm2p-eval render study.toml').",
            path,
        )
    _, table = strip_header(path.read_text(encoding="utf-8"))
    reader = csv.DictReader(line for line in table.splitlines() if line.strip())
    missing = [c for c in REQUIRED if c not in (reader.fieldnames or [])]
    if missing:
        raise InputError(
            f"{path} lacks the column(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}.", path
        )
    rows, seen = [], set()
    for number, record in enumerate(reader, start=2):
        where = f"{path} row {number}"
        clip_id = (record["stimulus_id"] or "").strip()
        if not clip_id or not clip_id.isalnum():
            raise InputError(f"{where}: stimulus_id {clip_id!r} is not a plain id.", path)
        if clip_id in seen:
            raise InputError(f"{where}: stimulus_id {clip_id} appears twice.", path)
        seen.add(clip_id)
        kind = record.get("kind") or "stimulus"
        if kind not in KINDS:
            raise InputError(f"{where}: kind {kind!r}; expected one of {', '.join(KINDS)}.", path)
        if not CONDITION_NAME.fullmatch(record["condition"] or "") and (
            kind == "stimulus" or record["condition"]
        ):
            raise InputError(
                f"{where}: condition {record['condition']!r}; expected a condition's name "
                "(human, generated or a system's).",
                path,
            )
        try:
            start_s, duration_s = float(record["start_s"]), float(record["duration_s"])
        except (TypeError, ValueError):
            raise InputError(
                f"{where}: start_s and duration_s must be numbers of seconds.", path
            ) from None
        rows.append(
            ManifestRow(
                clip_id,
                record["piece"],
                record["condition"],
                record["performer"] or "",
                record["take"] or "",
                start_s,
                duration_s,
                record["file"],
                record["sha256"],
                record.get("inputs_sha256", "") or "",
                kind,
                record.get("item", "") or "",
                record.get("answers", "") or "",
                record.get("language", "") or "",
                record.get("loudness_lufs", "") or "",
                record.get("gain_db", "") or "",
                *(_side(record, key, where, path) for key in SIDE_COLUMNS),
            )
        )
    if not rows:
        raise InputError(f"{path} lists no clips.", path)
    return rows


def _side(record: dict, key: str, where: str, path: Path) -> str:
    value = (record.get(key) or "").strip()
    if key == "right_condition" and value and not CONDITION_NAME.fullmatch(value):
        raise InputError(f"{where}: right_condition {value!r}; expected a condition's name.", path)
    return value


def clip_path(manifest_path: str | PathLike[str], row: ManifestRow) -> Path:
    """The absolute path of a row's clip (beside the manifest)."""
    return (Path(manifest_path).parent / row.file).resolve()


def check_clips(
    manifest_path: str | PathLike[str], rows: Iterable[ManifestRow], hashes: bool = True
) -> None:
    """Check that every row's clip is beside the manifest and (``hashes``) matches its sha256."""
    manifest_path = Path(manifest_path)
    for number, row in enumerate(rows, start=2):
        where = f"{manifest_path} row {number}"
        file = clip_path(manifest_path, row)
        if not file.is_file():
            raise InputError(
                f"{where}: clip {row.file} does not exist beside the manifest.", manifest_path
            )
        if hashes and file_sha256(file) != row.sha256:
            raise InputError(
                f"{where}: {row.file} does not match its sha256; render the study again.",
                manifest_path,
            )
