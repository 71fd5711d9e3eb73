"""``m2p-eval study init``: write a study file for a data set or a folder of MIDI performances.

The options are read here; :func:`m2p_eval.study.initialize.init_study` does the work (the frame
rate and size it takes from the model, the background or the data set are described there).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from m2p_eval.command import add_command, add_seed
from m2p_eval.errors import InputError
from m2p_eval.study.schema import DEFAULT_CLIP_S, DESIGNS


def add_study(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "study",
        "write a study file (study.toml) for a data set: every piece, sensible defaults, comments",
        "m2p-eval study init data/ --model model.pt -o study.toml\n"
        "m2p-eval study init data/ --model model.pt -o study.toml --performer A --pieces P01,P02 --take 2\n"
        "m2p-eval study init performances/ --model authors.pt -o study.toml   # MIDI only: generated\n"
        "m2p-eval study init performances/ --model authors.pt -o study.toml --pieces 4   # 4, seeded\n"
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
    p.add_argument(
        "--pieces",
        metavar="N|A,B",
        help="N: that many pieces, drawn with the seed; or the pieces named, comma-separated",
    )
    p.add_argument(
        "--piece",
        action="append",
        metavar="NAME",
        help="only this piece (repeatable): a data set's piece (P01) or a study piece's id "
        "(A_P01), or a MIDI file's path below the folder; with --pieces N, drawn from these",
    )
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


def parse_pieces(pieces: str | None, piece: list[str]) -> tuple[list[str] | None, int | None]:
    """``--pieces`` (a number, or names comma-separated) and ``--piece`` values -> (the names,
    None for all; how many to draw, None for all)."""
    names = [name.strip() for name in piece if name.strip()]
    count = None
    if pieces and pieces.strip().lstrip("-").isdigit():
        count = int(pieces)
        if count < 1:
            raise InputError(f"--pieces {pieces}: expected a number of pieces, at least 1.")
    elif pieces:
        names += [name.strip() for name in pieces.split(",") if name.strip()]
    return names or None, count


def study_init_command(args: argparse.Namespace) -> int:
    from m2p_eval.study.initialize import PieceChoice, init_study

    names, count = parse_pieces(args.pieces, args.piece or [])
    choice = PieceChoice(
        pieces=names, performer=args.performer, take=args.take, unseen=args.unseen, count=count
    )
    made = init_study(
        args.data,
        args.output,
        parse_models(args.model or []),
        name=args.name,
        seed=args.seed,
        clip_s=args.clip_s,
        design=args.design,
        choice=choice,
        background=args.background,
    )
    output, study = Path(args.output), made.study
    frame = f"{made.width}x{made.height} px at {made.fps:g} fps"
    if count is not None:
        chosen = ", ".join(piece.piece_id for piece in study.pieces)
        print(f"chose {count} of {made.offered} pieces (seed {args.seed}): {chosen}")
    if made.performances_only:
        systems = (
            "generated condition only"
            if study.conditions == ("generated",)
            else f"{len(study.conditions)} generated systems ({', '.join(study.conditions)})"
        )
        print(
            f"wrote {output}: {len(study.pieces)} performances, {systems} (no recorded poses "
            f"in {args.data}), {frame}; edit it, then 'm2p-eval render {output}'"
        )
    else:
        print(
            f"wrote {output}: {len(study.pieces)} pieces x {len(study.conditions)} conditions "
            f"({', '.join(study.conditions)}), {frame}; edit it, then 'm2p-eval render {output}'"
        )
    if study.survey.sound_check:
        print(
            f"  a participant the sound check screens out is shown the code "
            f"{study.survey.screened_code}: set screened_code (or screened_url) to your "
            'recruiter\'s (Prolific: the "screened out" code)'
        )
    return 0
