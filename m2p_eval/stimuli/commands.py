"""What ``m2p-eval study init`` and ``m2p-eval render`` do, behind the argument parsing."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from m2p_eval.data.takes import read_takes, select_takes
from m2p_eval.errors import InputError
from m2p_eval.stimuli.render import render_study
from m2p_eval.stimuli.study import read_study, study_text


def _relative(path: Path | None, root: Path) -> str:
    return "" if path is None else os.path.relpath(Path(path).resolve(), root.resolve())


def study_init_command(args: argparse.Namespace) -> int:
    output = Path(args.output)
    root = output.parent if str(output.parent) else Path(".")
    takes = read_takes(args.data)
    chosen = select_takes(
        takes, performer=args.performer, pieces=args.pieces.split(",") if args.pieces else None
    )
    if not chosen:
        raise InputError("no takes match --pieces / --performer in the data set.")
    groups: dict[tuple[str, str], list] = {}
    for take in chosen:
        groups.setdefault((take.performer, take.piece), []).append(take)
    pieces = []
    for (performer, piece), group in sorted(groups.items()):
        group = sorted(group, key=lambda t: t.take_id)
        if not 1 <= args.take <= len(group):
            raise InputError(f"--take {args.take}: {performer} played {piece} {len(group)} times.")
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
    model = _relative(Path(args.model), root) if args.model else ""
    name = args.name or Path(args.data).resolve().name
    root.mkdir(parents=True, exist_ok=True)
    output.write_text(study_text(name, args.seed, model, pieces, args.clip_s))
    read_study(output)  # what was written must read back
    print(
        f"wrote {output}: {len(pieces)} pieces x 2 conditions; edit it, then 'm2p-eval render {output}'"
    )
    return 0


def render_command(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, not {args.jobs}.")
    study = read_study(args.study)
    manifest, rendered, kept = render_study(study, args.out, jobs=args.jobs, force=args.force)
    print(f"wrote {manifest}: {rendered} clips rendered, {kept} unchanged and kept")
    print(f"check them before the study: {manifest.parent / 'index.html'} (experimenter only)")
    return 0
