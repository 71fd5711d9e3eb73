"""A new study file for a data set or a folder of MIDI performances (``m2p-eval study init``).

The frame rate is the data set's takes' (the model must have been trained at it) or, for a folder
of MIDI performances, the model's; the frame size is the background still's, else the data set's
camera frame (``width``/``height`` columns of takes.csv, or the ``frame`` of a synthetic data set's
dataset.json), else 720 x 480, said so on the terminal.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from m2p_eval.errors import InputError
from m2p_eval.study.ids import CONDITIONS, RECORDED
from m2p_eval.study.schema import DEFAULT_CLIP_S, Study
from m2p_eval.study.seeding import study_rng
from m2p_eval.study.writer import study_text, write_study

DEFAULT_FRAME = (720, 480)


@dataclass(frozen=True)
class NewStudy:
    """What :func:`init_study` wrote: the study, read back, and how it was made."""

    study: Study
    #: Whether the data are MIDI performances without poses (the generated condition only).
    performances_only: bool
    fps: float
    width: int
    height: int
    #: How many pieces the data offered before ``PieceChoice.count`` drew some of them.
    offered: int = 0


@dataclass(frozen=True)
class PieceChoice:
    """Which pieces a study takes from its data: ``pieces`` (names, None: all; a data set's
    piece such as ``P01``, or a study piece's id such as ``A_P01`` or, for a folder of MIDI
    performances, its id or its path below the folder without ``.mid``), then ``count`` of
    them (None: all) drawn with the study's seed. From a data set: ``performer`` (None: all),
    the ``take``-th take of each performer and piece or, with ``unseen``, the first take the
    models were not trained on."""

    pieces: Sequence[str] | None = None
    performer: str | None = None
    take: int = 1
    unseen: bool = False
    count: int | None = None


def _relative(path: Path | None, root: Path) -> str:
    return "" if path is None else os.path.relpath(Path(path).resolve(), root.resolve())


def init_study(
    data: str | os.PathLike[str],
    output: str | os.PathLike[str],
    models: Mapping[str, str] | None = None,
    *,
    name: str | None = None,
    seed: int = 0,
    clip_s: float = DEFAULT_CLIP_S,
    design: str = "rating",
    choice: PieceChoice = PieceChoice(),
    background: str | None = None,
    survey: Mapping[str, Any] | None = None,
    texts: Mapping[str, Mapping[str, str]] | None = None,
) -> NewStudy:
    """Write the study file ``output`` for ``data``; ``models``: a checkpoint path for each
    generated condition (``{"generated": path}``: the paper's two conditions); ``survey`` and
    ``texts``: ``[survey]`` values instead of the written ones (see
    :func:`~m2p_eval.study.writer.study_text`). Clips of ``clip_s`` seconds."""
    output, data = Path(output), Path(data)
    root = output.parent if str(output.parent) else Path(".")
    if background and not Path(background).is_file():
        raise InputError(f"--background {background} does not exist; expected a PNG or JPEG.")
    if not (math.isfinite(clip_s) and clip_s > 0):
        raise InputError(f"--clip-s must be a positive number of seconds, not {clip_s}.")
    models = dict(models or {})
    checkpoints = _load_checkpoints(models)
    if choice.unseen and not checkpoints:
        raise InputError("--unseen needs --model: the checkpoint whose training takes to avoid.")
    performances_only = data.is_dir() and not (data / "takes.csv").exists()
    if performances_only:
        pieces, fps = _performance_pieces(data, root, checkpoints, choice)
    else:
        pieces, fps = _dataset_pieces(data, root, models, checkpoints, choice)
    offered = len(pieces)
    name = name or data.resolve().name
    pieces = _drawn(pieces, choice.count, name, seed)
    width, height = _frame_size(background, data, performances_only)
    if list(models) in ([], ["generated"]):  # the paper's two conditions
        systems, model, named = ("generated",), models.get("generated", ""), {}
    else:
        systems, model = tuple(models), ""
        named = {system: _relative(Path(path), root) for system, path in models.items()}
    conditions = systems if performances_only else (RECORDED, *systems)
    text = study_text(
        name,
        seed,
        _relative(Path(model), root) if model else "",
        pieces,
        clip_s,
        conditions if named else (("generated",) if performances_only else CONDITIONS),
        _relative(Path(background), root) if background else "",
        fps=fps,
        width=width,
        height=height,
        models=named,
        design=design,
        survey=survey,
        texts=texts,
    )
    study = write_study(output, text)
    return NewStudy(study, performances_only, fps, width, height, offered)


def _drawn(pieces: list[dict], count: int | None, name: str, seed: int) -> list[dict]:
    """``count`` of ``pieces`` (all with None), drawn with the study's seed, in their order."""
    if count is None:
        return pieces
    if not 1 <= count <= len(pieces):
        raise InputError(
            f"--pieces {count}: expected a number from 1 to {len(pieces)}, the pieces the data "
            "offer" + (" (after --piece / --performer)." if len(pieces) else ".")
        )
    chosen = study_rng(name, seed, "chosen pieces").choice(len(pieces), count, replace=False)
    return [pieces[index] for index in sorted(chosen)]


def _named(pieces: list[dict], names: Sequence[str] | None, data: Path) -> list[dict]:
    """The ``pieces`` that ``names`` name (a piece's ``id`` or one of its ``names``), in their
    order; all with None."""
    if not names:
        return pieces
    aliases = [{piece["id"], *piece.get("names", ())} for piece in pieces]
    unknown = [n for n in names if not any(n in each for each in aliases)]
    if unknown:
        ids = sorted(piece["id"] for piece in pieces)
        raise InputError(
            f"--piece {unknown[0]}: {data} has no such piece; expected one of "
            f"{', '.join(ids[:6])}" + (f" and {len(ids) - 6} more." if len(ids) > 6 else ".")
        )
    return [piece for piece, each in zip(pieces, aliases, strict=True) if each & set(names)]


def _load_checkpoints(models: Mapping[str, str]) -> dict:
    """Each condition's checkpoint, loaded (for its frame rate and training takes)."""
    if not models:
        return {}
    from m2p_eval.model.checkpoint import Checkpoint

    return {system: Checkpoint.load(path) for system, path in models.items()}


def _performance_pieces(
    data: Path, root: Path, checkpoints: dict, choice: PieceChoice
) -> tuple[list, float]:
    """A folder of MIDI performances' pieces (those ``choice`` names) and the models' one frame
    rate."""
    if choice.performer or choice.unseen or choice.take != 1:
        raise InputError(
            f"{data} is a folder of MIDI performances, one piece a file: --performer, --take "
            "and --unseen are for a data set (takes.csv); choose with --piece or --pieces."
        )
    pieces = _midi_pieces(data, root)
    if not pieces:
        raise InputError(
            f"{data} has neither a takes.csv (a data set) nor any .mid files (performances)."
        )
    if not checkpoints:
        raise InputError(
            f"{data} holds performances without poses: only the generated condition can be "
            "made, so --model is needed."
        )
    if len({each.config.fps for each in checkpoints.values()}) > 1:
        raise InputError(
            "the --model checkpoints run at different frame rates ("
            + ", ".join(f"{n}: {c.config.fps:g} fps" for n, c in checkpoints.items())
            + "); expected one frame rate for every system of a study."
        )
    pieces = [
        {key: value for key, value in piece.items() if key != "names"}
        for piece in _named(pieces, choice.pieces, data)
    ]
    return pieces, next(iter(checkpoints.values())).config.fps


def _dataset_pieces(
    data: Path, root: Path, models: Mapping[str, str], checkpoints: dict, choice: PieceChoice
) -> tuple[list, float]:
    """A data set's pieces (one take a performer and piece) and its takes' frame rate."""
    from m2p_eval.data.takes import read_takes

    takes = read_takes(data)
    trained: set[str] = set()
    if choice.unseen:  # no system was trained on a take of the study
        for each in checkpoints.values():
            trained |= set(each.training_data.get("train_takes", "").split(","))
    pieces = _take_pieces(choice, takes, trained, root, data)
    fps = takes[0].fps
    for system, each in checkpoints.items():
        if abs(each.config.fps - fps) > 1e-9:
            raise InputError(
                f"{models[system]} runs at {each.config.fps:g} fps but the takes of {data} at "
                f"{fps:g} fps; expected a model trained at the data set's frame rate."
            )
    return pieces, fps


def _midi_pieces(folder: Path, root: Path) -> list[dict[str, str]]:
    """Pieces from a folder of MIDI performances (no poses): each ``.mid`` below it, with its
    ASAP-style ``<name>_annotations.txt`` beat file where there is one."""
    pieces = []
    for midi in sorted(folder.rglob("*.mid")) + sorted(folder.rglob("*.midi")):
        beats = midi.with_name(midi.stem + "_annotations.txt")
        relative = midi.relative_to(folder).with_suffix("")
        pieces.append(
            {
                "id": "_".join(relative.parts),
                "performer": midi.stem,
                "take": str(relative),
                "midi": _relative(midi, root),
                "beats": _relative(beats, root) if beats.is_file() else "",
                "names": (relative.as_posix(), midi.relative_to(folder).as_posix()),
            }
        )
    return pieces


def _take_pieces(
    choice: PieceChoice, takes: list, trained: set[str], root: Path, data: Path
) -> list:
    """Pieces from a data set: one take for each performer and piece (those ``choice`` names),
    the ``take``-th, or with ``unseen`` the first one the model was not trained on."""
    from m2p_eval.data.takes import select_takes

    chosen = select_takes(takes, performer=choice.performer)
    if not chosen:
        raise InputError(f"--performer {choice.performer}: no take of the data set is theirs.")
    groups: dict[tuple[str, str], list] = {}
    for take in chosen:
        groups.setdefault((take.performer, take.piece), []).append(take)
    offered = [
        {"id": f"{performer}_{piece}", "names": (piece,), "key": (performer, piece)}
        for performer, piece in sorted(groups)
    ]
    pieces = []
    for entry in _named(offered, choice.pieces, data):
        performer, piece = entry["key"]
        group = sorted(groups[entry["key"]], key=lambda take: take.take_id)
        take = _one_take(choice, performer, piece, group, trained)
        pieces.append(
            {
                "id": f"{performer}_{piece}",
                "performer": performer,
                "take": take.take_id,
                "midi": _relative(take.midi, root),
                "pose": _relative(take.pose, root),
                "beats": _relative(take.beats, root),
            }
        )
    return pieces


def _one_take(choice: PieceChoice, performer: str, piece: str, group: list, trained: set[str]):
    """The take of ``group`` (one performer's takes of a piece, in order) that ``choice`` asks."""
    if choice.unseen:
        unseen = [t for t in group if t.take_id not in trained]
        if not unseen:
            raise InputError(
                f"--unseen: the model was trained on every take of {performer} playing {piece}."
            )
        return unseen[0]
    if not 1 <= choice.take <= len(group):
        raise InputError(f"--take {choice.take}: {performer} played {piece} {len(group)} times.")
    return group[choice.take - 1]


def image_size(path: Path) -> tuple[int, int]:
    """Width and height of an image file in pixels."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"--background {path} is not an image OpenCV can read.", path)
    return int(image.shape[1]), int(image.shape[0])


def dataset_frame(data: Path) -> tuple[int, int] | None:
    """The camera frame (width, height in pixels) a data set records, or None where it has none.

    From takes.csv's optional ``width`` and ``height`` columns (one size for every take that
    gives one), else from the ``frame`` of the ``dataset.json`` that ``m2p-eval synth-data``
    writes.
    """
    import pandas as pd

    table = pd.read_csv(data / "takes.csv", dtype=str, keep_default_na=False, comment="#")
    given = {"width", "height"} <= set(table.columns)
    known = table[(table["width"] != "") | (table["height"] != "")] if given else table[:0]
    if len(known):  # (the other takes of the data set: empty)
        sizes = set(zip(known["width"], known["height"], strict=True))
        try:
            (size,) = {(int(w), int(h)) for w, h in sizes}
        except ValueError:
            raise InputError(
                f"{data / 'takes.csv'}: width and height must be one whole number of pixels for "
                f"every take; found {sorted(sizes)}.",
                data / "takes.csv",
            ) from None
        return size
    description = data / "dataset.json"
    if description.is_file():
        frame = json.loads(description.read_text(encoding="utf-8")).get("frame", {})
        if "width_px" in frame and "height_px" in frame:
            return int(frame["width_px"]), int(frame["height_px"])
    return None


def _frame_size(background: str | None, data: Path, performances_only: bool) -> tuple[int, int]:
    """The clips' frame size: the background's, else the data set's, else the default (said)."""
    size = image_size(Path(background)) if background else None
    if size is None and not performances_only:
        size = dataset_frame(data)
    if size is None:
        print(
            f"note: {data} records no camera frame size; the study uses {DEFAULT_FRAME[0]}x"
            f"{DEFAULT_FRAME[1]} px (edit width and height, or give --background).",
            file=sys.stderr,
        )
        size = DEFAULT_FRAME
    return size[0] - size[0] % 2, size[1] - size[1] % 2  # H.264 (yuv420p) needs even sizes
