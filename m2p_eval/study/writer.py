"""Writing a study file: a complete ``study.toml`` with a comment on every setting.

The text is checked by reading it back (:func:`~m2p_eval.study.schema.read_study`, and the files
render needs) before it replaces the file, so what is written always reads.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from collections.abc import Sequence
from os import PathLike
from pathlib import Path

from m2p_eval.files import write_atomically
from m2p_eval.study.ids import CONDITIONS
from m2p_eval.study.schema import DEFAULT_CLIP_S, Study, read_study

COMMENT_COLUMN = 31


def _quote(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _setting(assignment: str, comment: str) -> str:
    return f"{assignment:<{COMMENT_COLUMN}}# {comment}"


def study_text(
    name: str,
    seed: int,
    model: str,
    pieces: Sequence[dict[str, str]],
    clip_s: float = DEFAULT_CLIP_S,
    conditions: tuple[str, ...] = CONDITIONS,
    background: str = "",
    fps: float = 30.0,
    width: int = 720,
    height: int = 480,
    models: dict[str, str] | None = None,
    design: str = "rating",
) -> str:
    """A complete study file (``fps`` frames a second, ``width`` x ``height`` pixels);
    ``models``: a checkpoint for each generated system, by condition name."""
    conditions_line = "conditions = [" + ", ".join(_quote(c) for c in conditions) + "]"
    if "human" not in conditions:
        conditions_line += "   # no recorded poses: generated only"
    lines = [
        "# m2p-eval study file: what 'm2p-eval render' makes and 'm2p-eval serve' shows.",
        "# Paths are relative to this file's folder. docs/formats.md lists every key.",
        "",
        "[study]",
        f"name = {_quote(name)}",
        f"seed = {seed}                       # draws the excerpts and the stimulus ids",
        f"model = {_quote(model)}   # checkpoint for the generated condition",
        f"background = {_quote(background)}                # a still of your camera (PNG/JPEG); empty: a drawn keyboard",
        f"clip_s = {clip_s}                  # clip length in seconds (the paper: 15)",
        _setting(f"fps = {fps:g}", "frames a second of the clips (the model's)"),
        _setting(f"width = {width}", "pixels (even): the camera frame's"),
        _setting(f"height = {height}", "pixels (even)"),
        "velocity = 64                  # every note-on at this velocity (the paper: one fixed velocity)",
        'soundfont = ""                 # a General MIDI .sf2; empty: TimGM6mb, shipped with pretty_midi',
        conditions_line,
        _setting(
            f"design = {_quote(design)}",
            "rating (one clip, 5 points) | preference | appropriateness (side by side)",
        ),
        "hand_marks = false             # the authors' translucent hand ellipses",
        "max_silence_s = 2.0            # no excerpt holds a longer stretch without a sounding note",
        "",
    ]
    if models:
        lines += ["[study.models]                 # each generated system's checkpoint"]
        lines += [f"{name} = {_quote(path)}" for name, path in models.items()]
        lines += [""]
    lines += [
        "# What 'm2p-eval serve' shows participants.",
        "[survey]",
        "replays = 0                    # extra plays allowed after the first (the paper: none)",
        "min_watch_fraction = 1.0       # the server refuses an answer sooner than this share of the clip",
        "separate_pieces = true         # never two clips of one piece one after the other",
        "practice_trials = 1            # practice clips first (not analysed): render cuts them elsewhere",
        "generated_checks = 2           # attention checks render makes (0: none, as the paper)",
        'completion_code = ""           # one code for all (e.g. Prolific\'s); empty: a code each',
        'completion_url = ""            # e.g. "https://app.prolific.com/submissions/complete?cc={code}"',
        "sound_check = true             # first: how many notes do you hear? (twice wrong: screened out)",
        'screened_code = ""             # the screened-out code (Prolific: a "screened out" code)',
        'screened_url = ""              # e.g. "https://app.prolific.com/submissions/complete?cc={code}"',
        "require_prolific = false       # true: no one enrols without Prolific's PROLIFIC_PID",
        "max_participants = 0           # enrolment closes at this many (0: no limit)",
        "release_unrated_after_min = 30 # who rated nothing for this long stops counting",
        "# break_every = 14             # a pause screen every this many clips (default: about",
        "#                              # every 5 minutes of clips; 0: no breaks)",
        "max_video_reports = 2          # 'the video does not play' reports (each skips a clip)",
        "target_participants = 0        # the admin view's target (0: max_participants)",
        "dropped_after_min = 0          # silent this long: dropped (0: twice the expected time)",
        "clips_per_participant = 0      # stimuli each participant sees (0: all); else a balanced",
        "#                              # subset, each piece at most once (a Latin square)",
        'languages = ["en", "ja"]       # chosen by the browser, switchable on every page',
        "# [[survey.attention_checks]]  # a clip whose answer is known, for screening raters",
        '# file = "checks/answer-1.mp4"',
        "# answers = [1]",
        "# [survey.text.en]             # any text of m2p_eval/study/texts/en.toml",
        '# consent_body = "..."',
        "",
    ]
    for piece in pieces:
        lines += [
            "[[pieces]]",
            f"id = {_quote(piece['id'])}",
            f"performer = {_quote(piece.get('performer', ''))}",
            f"take = {_quote(piece.get('take', ''))}",
            f"midi = {_quote(piece['midi'])}",
            f"pose = {_quote(piece.get('pose', ''))}     # recorded motion: the human condition",
            f"beats = {_quote(piece.get('beats', ''))}",
            "",
        ]
    return "\n".join(lines)


def write_study(path: str | PathLike[str], text: str) -> Study:
    """Write ``text`` to ``path`` only once it reads back as a renderable study; returns it."""
    path = Path(path)
    draft = write_atomically(path.with_name(f".{path.name}.draft"), text)
    try:
        study = read_study(draft)
        study.check_render_inputs()
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            draft.unlink()
        raise
    os.replace(draft, path)
    return dataclasses.replace(study, path=path)  # the same folder: every path reads the same
