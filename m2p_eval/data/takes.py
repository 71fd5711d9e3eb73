"""A data set of takes: ``takes.csv`` and, per take, a MIDI file, a pose file and a beat file.

``takes.csv`` has the columns ``take_id, performer, piece, midi, pose, beats, fps`` (more are
kept but not read); paths are relative to the folder holding it; ``beats`` may be empty (the
MIDI's tempo and metre map is used then). A take's timeline is its pose file's: frame k at k / fps
seconds. The piano roll and metric features are built over the same frames, and the target motion
is the pose normalised per take (mean x, mean y, one pooled standard deviation), as in the paper.
"""

from __future__ import annotations

import hashlib
import io
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from m2p_eval.errors import InputError
from m2p_eval.music.beats import Beats, beats_from_midi, metric_features, read_beat_annotations
from m2p_eval.music.midi import read_midi
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.normalization import Normalization, fit_normalization, normalize
from m2p_eval.pose.pose_file import read_pose_csv

TAKE_COLUMNS = ("take_id", "performer", "piece", "midi", "pose", "beats", "fps")
#: The columns the project writes in takes.csv (synth-data, live): those read, then the source.
TAKES_CSV_COLUMNS = (*TAKE_COLUMNS, "source")
# A pose file may end a little before the last note-off (the camera stopped) or run on after it.
POSE_SHORTFALL_LIMIT_S = 1.0


@dataclass(frozen=True)
class Take:
    """One performance as listed in takes.csv (paths resolved)."""

    take_id: str
    performer: str
    piece: str
    midi: Path
    pose: Path
    beats: Path | None
    fps: float


@dataclass(eq=False)
class TakeData:
    """A take loaded for training and evaluation, all on the pose file's frames."""

    take: Take
    piano_roll: np.ndarray  # float32 (128, n_frames), binary
    metric: np.ndarray  # float32 (3, n_frames), one-hot metric class
    target: np.ndarray  # float32 (n_frames, 16), normalised pose, x0, y0, x1, y1, ...
    xy: np.ndarray  # float64 (n_frames, 8, 2), pixels
    normalization: Normalization
    beats: Beats
    #: The notes' onset times, seconds, sorted (a repeated note is two, as the roll cannot say).
    onsets_s: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return self.target.shape[0]


def read_takes(data_dir: str | Path) -> list[Take]:
    """The takes listed in ``data_dir/takes.csv``, checked: columns, files, one frame rate."""
    data_dir = Path(data_dir)
    path = data_dir / "takes.csv" if data_dir.is_dir() else data_dir
    if not path.is_file():
        raise InputError(f"{path} does not exist; expected a data set folder with takes.csv.", path)
    root = path.parent
    try:
        _, table = takes_table(path)
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as error:
        raise InputError(f"{path} could not be read as CSV ({error}).", path) from None
    missing = [c for c in TAKE_COLUMNS if c not in table.columns]
    if missing:
        raise InputError(
            f"{path} lacks the column(s) {', '.join(missing)}; expected {', '.join(TAKE_COLUMNS)}.",
            path,
        )
    if table.empty:
        raise InputError(f"{path} lists no takes.", path)
    takes: list[Take] = []
    seen: set[str] = set()
    for row_number, row in enumerate(table.itertuples(index=False), start=2):
        where = f"{path}, row {row_number}"
        take_id = row.take_id.strip()
        if not take_id:
            raise InputError(f"{where}: take_id is empty.", path)
        if take_id in seen:
            raise InputError(f"{where}: take_id {take_id!r} appears twice.", path)
        seen.add(take_id)
        try:
            fps = float(row.fps)
        except ValueError:
            fps = math.nan
        if not (math.isfinite(fps) and fps > 0):
            raise InputError(
                f"{where}: fps {row.fps!r} is not a positive number of frames a second.", path
            )
        files = {}
        for column in ("midi", "pose", "beats"):
            value = getattr(row, column).strip()
            if not value:
                if column == "beats":
                    files[column] = None
                    continue
                raise InputError(f"{where}: the {column} column is empty.", path)
            file = (root / value).resolve() if not Path(value).is_absolute() else Path(value)
            if not file.exists():
                raise InputError(f"{where}: the {column} file {value} does not exist.", path)
            files[column] = file
        takes.append(
            Take(
                take_id,
                row.performer.strip(),
                row.piece.strip(),
                files["midi"],
                files["pose"],
                files["beats"],
                fps,
            )
        )
    rates = sorted({t.fps for t in takes})
    if len(rates) > 1:
        raise InputError(
            f"{path} mixes frame rates ({', '.join(f'{r:g}' for r in rates)} fps); "
            "expected one frame rate for every take (resample the pose files).",
            path,
        )
    return takes


def load_take(take: Take, fps: float | None = None) -> TakeData:
    """Read a take's files and build its inputs and normalised target on the pose's frames."""
    if fps is not None and not math.isclose(take.fps, fps, rel_tol=1e-9):
        raise InputError(
            f"take {take.take_id} is at {take.fps:g} fps but the model runs at {fps:g} fps; "
            "expected the same frame rate.",
            take.pose,
        )
    performance = read_midi(take.midi)
    pose = read_pose_csv(take.pose, take.fps)
    beats = read_beat_annotations(take.beats) if take.beats else beats_from_midi(performance)
    n_frames = pose.n_frames
    pose_end_s = n_frames / take.fps
    last_offset_s = float(performance.notes[:, 1].max())
    if pose_end_s < last_offset_s - POSE_SHORTFALL_LIMIT_S:
        raise InputError(
            f"{take.pose} has {n_frames} frames ({pose_end_s:.1f} s at {take.fps:g} fps) but "
            f"{take.midi.name} plays until {last_offset_s:.1f} s; expected the pose to cover the "
            "performance (is the fps right?).",
            take.pose,
        )
    if pose_end_s > 2 * last_offset_s + 10:
        raise InputError(
            f"{take.pose} lasts {pose_end_s:.1f} s at {take.fps:g} fps but {take.midi.name} only "
            f"{last_offset_s:.1f} s; expected them to cover the same performance (is the fps right?).",
            take.pose,
        )
    normalization = fit_normalization(pose.xy)
    target = normalize(pose.xy, normalization).reshape(n_frames, -1).astype(np.float32)
    return TakeData(
        take=take,
        piano_roll=piano_roll(performance.notes, take.fps, n_frames),
        metric=metric_features(beats, n_frames, take.fps),
        target=target,
        xy=pose.xy,
        normalization=normalization,
        beats=beats,
        onsets_s=np.sort(performance.notes[:, 0]),
    )


def load_takes(
    takes: Iterable[Take], fps: float | None = None, progress: bool = True
) -> list[TakeData]:
    takes = list(takes)
    return [
        load_take(t, fps)
        for t in tqdm(takes, desc="loading takes", unit="take", disable=not progress)
    ]


def select_takes(
    takes: Iterable[Take],
    performer: str | None = None,
    pieces: Iterable[str] | None = None,
    exclude_pieces: Iterable[str] = (),
) -> list[Take]:
    """Filter takes by performer and piece (None = all)."""
    wanted = None if pieces is None else set(pieces)
    excluded = set(exclude_pieces)
    return [
        t
        for t in takes
        if (performer is None or t.performer == performer)
        and (wanted is None or t.piece in wanted)
        and t.piece not in excluded
    ]


def fingerprint(takes: Iterable[Take]) -> str:
    """SHA-256 over the take ids and the bytes of every file they read: names the training data."""
    digest = hashlib.sha256()
    for take in sorted(takes, key=lambda t: t.take_id):
        digest.update(take.take_id.encode())
        for file in (take.midi, take.pose, take.beats):
            if file is not None:
                digest.update(hashlib.sha256(file.read_bytes()).digest())
    return digest.hexdigest()


def mean_normalization(data: Iterable[TakeData]) -> Normalization:
    """The average of the takes' normalisations: where and how large the training pianists sat."""
    norms = [d.normalization for d in data]
    return Normalization(
        float(np.mean([n.mean_x for n in norms])),
        float(np.mean([n.mean_y for n in norms])),
        float(np.mean([n.std for n in norms])),
    )


def takes_table(path: Path) -> tuple[str, pd.DataFrame]:
    """A takes.csv's leading ``#`` lines (as written) and its table, every cell a string (a
    ``#`` inside a cell, as in a take id ``etude #4``, is the cell's)."""
    from m2p_eval.provenance import strip_header

    text = Path(path).read_text(encoding="utf-8")
    _, body = strip_header(text)
    header = text[: len(text) - len(body)]
    return header, pd.read_csv(io.StringIO(body), dtype=str, keep_default_na=False)


def listed_takes(folder: Path) -> set[str]:
    """The take ids ``folder/takes.csv`` lists (none where it has no takes.csv)."""
    takes = Path(folder) / "takes.csv"
    if not takes.exists():
        return set()
    return set(takes_table(takes)[1].get("take_id", []))


def append_take(folder: Path, row: dict[str, str], header: str) -> Path:
    """Add ``row`` to ``folder/takes.csv`` (made with :data:`TAKES_CSV_COLUMNS` if absent; a
    column only ``row`` has is added, empty for the other takes) and write it atomically; its
    ``#`` lines are kept, and ``header``'s added where not there yet. A take id already listed
    is refused."""
    from m2p_eval.files import write_atomically

    takes = Path(folder) / "takes.csv"
    kept, table = (
        takes_table(takes) if takes.exists() else ("", pd.DataFrame(columns=TAKES_CSV_COLUMNS))
    )
    if row["take_id"] in set(table.get("take_id", [])):
        raise InputError(
            f"{takes} already lists the take {row['take_id']}; expected a new take id.", takes
        )
    table = pd.concat([table, pd.DataFrame([row])], ignore_index=True).fillna("")
    added = "".join(line + "\n" for line in header.splitlines() if line not in kept.splitlines())
    write_atomically(takes, kept + added + table.to_csv(index=False))
    return takes
