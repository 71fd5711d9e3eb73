"""``m2p-eval study init``: write a study file for a data set or a folder of MIDI performances.

The frame rate is the data set's takes' (the model must have been trained at it) or, for a folder of
MIDI performances, the model's; the frame size is the
background still's, else the data set's camera frame (``width``/``height`` columns of takes.csv,
or the ``frame`` of a synthetic data set's dataset.json), else 720 x 480, said so on the terminal.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from m2p_eval.command import add_command, add_seed
from m2p_eval.errors import InputError
from m2p_eval.study.schema import DEFAULT_CLIP_S, DESIGNS

DEFAULT_FRAME = (720, 480)


def add_study(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "study",
        "write a study file (study.toml) for a data set: every piece, sensible defaults, comments",
        "m2p-eval study init data/ --model model.pt -o study.toml\n"
        "m2p-eval study init data/ --model model.pt -o study.toml --performer A --pieces P01,P02 --take 2\n"
        "m2p-eval study init performances/ --model authors.pt -o study.toml   # MIDI only: generated\n"
        "m2p-eval study init data/ --model beats=a.pt --model nobeats=b.pt -o study.toml   # 3 conditions",
        study_init_command,
        description=(
            "Write a study file: one piece a performer and piece of a data set (takes.csv), or "
            "one a MIDI file of a folder of performances (generated condition only). The frame "
            "rate is the model's; the frame size the background's, else the data set's camera "
            "frame."
        ),
    )
    p.add_argument("action", choices=["init"], help="init: write a new study file")
    p.add_argument(
        "data",
        help="data set folder (with takes.csv), or a folder of MIDI performances (generated only)",
    )
    p.add_argument(
        "--model",
        action="append",
        metavar="[NAME=]CKPT",
        help="checkpoint of a generated condition: CKPT alone is the condition 'generated'; "
        "NAME=CKPT names a system (repeat for several systems in one study)",
    )
    p.add_argument("-o", "--output", required=True, help="study file to write (study.toml)")
    p.add_argument("--pieces", help="only these pieces, comma-separated")
    p.add_argument("--performer", help="only this performer's takes")
    p.add_argument(
        "--take",
        type=int,
        default=1,
        help="which take of each performer and piece (default %(default)s)",
    )
    p.add_argument("--background", help="a still of your camera (PNG/JPEG) behind the skeleton")
    p.add_argument(
        "--unseen",
        action="store_true",
        help="for each performer and piece, the first take the --model was not trained on",
    )
    p.add_argument("--name", help="study name (default: the data folder's name)")
    p.add_argument(
        "--design",
        choices=DESIGNS,
        default="rating",
        help="what participants judge: rating (one clip at a time, the paper's), preference or "
        "appropriateness (two motions side by side; default %(default)s)",
    )
    add_seed(p, "study seed: excerpts and stimulus ids")
    p.add_argument(
        "--clip-s",
        type=float,
        default=DEFAULT_CLIP_S,
        help="clip length in seconds (default %(default)s)",
    )


COMMANDS = {"study": add_study}


def _relative(path: Path | None, root: Path) -> str:
    return "" if path is None else os.path.relpath(Path(path).resolve(), root.resolve())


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
            }
        )
    return pieces


def _take_pieces(args: argparse.Namespace, takes: list, trained: set[str], root: Path) -> list:
    """Pieces from a data set: one take for each performer and piece, the ``--take``-th, or with
    ``--unseen`` the first one the model was not trained on."""
    from m2p_eval.data.takes import select_takes

    chosen = select_takes(
        takes,
        performer=args.performer,
        pieces=args.pieces.split(",") if args.pieces else None,
    )
    if not chosen:
        raise InputError("no takes match --pieces / --performer in the data set.")
    groups: dict[tuple[str, str], list] = {}
    for take in chosen:
        groups.setdefault((take.performer, take.piece), []).append(take)
    pieces = []
    for (performer, piece), group in sorted(groups.items()):
        group = sorted(group, key=lambda t: t.take_id)
        if args.unseen:
            unseen = [t for t in group if t.take_id not in trained]
            if not unseen:
                raise InputError(
                    f"--unseen: the model was trained on every take of {performer} playing {piece}."
                )
            take = unseen[0]
        elif not 1 <= args.take <= len(group):
            raise InputError(f"--take {args.take}: {performer} played {piece} {len(group)} times.")
        else:
            take = group[args.take - 1]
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


def image_size(path: Path) -> tuple[int, int]:
    """Width and height of an image file in pixels."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"--background {path} is not an image OpenCV can read.", path)
    return int(image.shape[1]), int(image.shape[0])


def dataset_frame(data: Path) -> tuple[int, int] | None:
    """The camera frame (width, height in pixels) a data set records, or None where it has none.

    From takes.csv's optional ``width`` and ``height`` columns (one size for every take), else
    from the ``frame`` of the ``dataset.json`` that ``m2p-eval synth-data`` writes.
    """
    import pandas as pd

    table = pd.read_csv(data / "takes.csv", dtype=str, keep_default_na=False, comment="#")
    if {"width", "height"} <= set(table.columns):
        sizes = set(zip(table["width"], table["height"], strict=True))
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


def _frame_size(args: argparse.Namespace, data: Path, performances_only: bool) -> tuple[int, int]:
    """The clips' frame size: the background's, else the data set's, else the default (said)."""
    size = image_size(Path(args.background)) if args.background else None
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


def parse_models(values: list[str]) -> dict[str, str]:
    """``--model`` values -> checkpoint path by condition name (a bare path: ``generated``)."""
    from m2p_eval.study.ids import CONDITION_NAME, RECORDED

    models: dict[str, str] = {}
    for value in values:
        name, sep, path = value.partition("=")
        if not sep or not CONDITION_NAME.fullmatch(name):
            name, path = "generated", value
        if name == RECORDED or name in models or not path:
            raise InputError(
                f"--model {value}: expected CKPT or NAME=CKPT, each name once and not "
                f"{RECORDED!r} (the recorded motion)."
            )
        models[name] = path
    return models


def study_init_command(args: argparse.Namespace) -> int:
    from m2p_eval.study.ids import CONDITIONS, RECORDED
    from m2p_eval.study.writer import study_text, write_study

    output = Path(args.output)
    root = output.parent if str(output.parent) else Path(".")
    data = Path(args.data)
    if args.background and not Path(args.background).is_file():
        raise InputError(f"--background {args.background} does not exist; expected a PNG or JPEG.")
    if not (math.isfinite(args.clip_s) and args.clip_s > 0):
        raise InputError(f"--clip-s must be a positive number of seconds, not {args.clip_s}.")
    models = parse_models(args.model or [])
    checkpoints = {}
    if models:
        from m2p_eval.model.checkpoint import Checkpoint

        checkpoints = {name: Checkpoint.load(path) for name, path in models.items()}
    checkpoint = next(iter(checkpoints.values()), None)
    if args.unseen and checkpoint is None:
        raise InputError("--unseen needs --model: the checkpoint whose training takes to avoid.")
    performances_only = data.is_dir() and not (data / "takes.csv").exists()
    if performances_only:
        pieces = _midi_pieces(data, root)
        if not pieces:
            raise InputError(
                f"{data} has neither a takes.csv (a data set) nor any .mid files (performances)."
            )
        if checkpoint is None:
            raise InputError(
                f"{data} holds performances without poses: only the generated condition can be "
                "made, so --model is needed."
            )
        fps = checkpoint.config.fps
        if len({each.config.fps for each in checkpoints.values()}) > 1:
            raise InputError(
                "the --model checkpoints run at different frame rates ("
                + ", ".join(f"{n}: {c.config.fps:g} fps" for n, c in checkpoints.items())
                + "); expected one frame rate for every system of a study."
            )
    else:
        from m2p_eval.data.takes import read_takes

        takes = read_takes(data)
        trained: set[str] = set()
        if args.unseen:  # no system was trained on a take of the study
            for each in checkpoints.values():
                trained |= set(each.training_data.get("train_takes", "").split(","))
        pieces = _take_pieces(args, takes, trained, root)
        fps = takes[0].fps
        for name, each in checkpoints.items():
            if abs(each.config.fps - fps) > 1e-9:
                raise InputError(
                    f"{models[name]} runs at {each.config.fps:g} fps but the takes of {data} at "
                    f"{fps:g} fps; expected a model trained at the data set's frame rate."
                )
    width, height = _frame_size(args, data, performances_only)
    if list(models) in ([], ["generated"]):  # the paper's two conditions
        systems, model, named = ("generated",), models.get("generated", ""), {}
    else:
        systems, model = tuple(models), ""
        named = {name: _relative(Path(path), root) for name, path in models.items()}
    conditions = systems if performances_only else (RECORDED, *systems)
    text = study_text(
        args.name or data.resolve().name,
        args.seed,
        _relative(Path(model), root) if model else "",
        pieces,
        args.clip_s,
        conditions if named else (("generated",) if performances_only else CONDITIONS),
        _relative(Path(args.background), root) if args.background else "",
        fps=fps,
        width=width,
        height=height,
        models=named,
        design=args.design,
    )
    write_study(output, text)
    frame = f"{width}x{height} px at {fps:g} fps"
    if performances_only:
        print(
            f"wrote {output}: {len(pieces)} performances, generated condition only (no recorded "
            f"poses in {data}), {frame}; edit it, then 'm2p-eval render {output}'"
        )
    else:
        print(
            f"wrote {output}: {len(pieces)} pieces x {len(conditions)} conditions "
            f"({', '.join(conditions)}), {frame}; edit it, then 'm2p-eval render {output}'"
        )
    return 0
