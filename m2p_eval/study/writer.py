"""Writing a study file: a complete ``study.toml`` with a comment on every setting.

The text is checked by reading it back (:func:`~m2p_eval.study.schema.read_study`, and the files
render needs) before it replaces the file, so what is written always reads.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from collections.abc import Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any

from m2p_eval.files import write_atomically
from m2p_eval.study.ids import CONDITIONS, derived_id
from m2p_eval.study.schema import DEFAULT_CLIP_S, Study, SurveySettings, read_study
from m2p_eval.study.settings import COMMENT_COLUMN, template_lines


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
    survey: Mapping[str, Any] | None = None,
    texts: Mapping[str, Mapping[str, str]] | None = None,
) -> str:
    """A complete study file (``fps`` frames a second, ``width`` x ``height`` pixels);
    ``models``: a checkpoint for each generated system, by condition name; ``survey``: values
    of ``[survey]`` (by :class:`~m2p_eval.study.schema.SurveySettings` field) instead of the
    ones ``study init`` writes; ``texts``: ``[survey.text.<language>]`` tables."""
    lines = [
        "# m2p-eval study file: what 'm2p-eval render' makes and 'm2p-eval serve' shows.",
        "# Paths are relative to this file's folder. docs/formats.md lists every key.",
        "",
        *_study_lines(name, seed, model, clip_s, conditions, background, fps, width, height),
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
    survey = {"screened_code": screened_code(name, seed), **(survey or {})}
    lines += _survey_lines(survey, texts or {})
    for piece in pieces:
        lines += _piece_lines(piece)
    return "\n".join(lines)


def screened_code(name: str, seed: int) -> str:
    """The screened-out code ``study init`` writes (``SCREENED-`` and 8 hex digits of the
    study's name and seed), so that the sound check never ends a study without a code; replace
    it with your recruiter's (Prolific: the "screened out" code)."""
    return "SCREENED-" + derived_id(name, seed, "screened code")[:8].upper()


def _study_lines(
    name: str,
    seed: int,
    model: str,
    clip_s: float,
    conditions: tuple[str, ...],
    background: str,
    fps: float,
    width: int,
    height: int,
) -> list[str]:
    """``[study]``'s lines up to ``conditions`` (a test checks that every key is written)."""
    conditions_line = "conditions = [" + ", ".join(_quote(c) for c in conditions) + "]"
    if "human" not in conditions:
        conditions_line += "   # no recorded poses: generated only"
    return [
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
        "loudness_lufs = -23            # every clip at this loudness (EBU R 128), one gain a piece",
        conditions_line,
    ]


def _survey_lines(values: Mapping[str, Any], texts: Mapping[str, Mapping[str, str]]) -> list[str]:
    """``[survey]``: every key from its declaration (:mod:`m2p_eval.study.survey_settings`)."""
    lines = [
        "# What 'm2p-eval serve' shows participants.",
        "[survey]",
        *template_lines(SurveySettings, values),
    ]
    for language, table in texts.items():
        lines += [f"[survey.text.{language}]"]
        lines += [f"{key} = {_quote(text)}" for key, text in table.items()]
    return [*lines, ""]


def _piece_lines(piece: Mapping[str, str]) -> list[str]:
    """One ``[[pieces]]`` table."""
    return [
        "[[pieces]]",
        f"id = {_quote(piece['id'])}",
        f"performer = {_quote(piece.get('performer', ''))}",
        f"take = {_quote(piece.get('take', ''))}",
        f"midi = {_quote(piece['midi'])}",
        f"pose = {_quote(piece.get('pose', ''))}     # recorded motion: the human condition",
        f"beats = {_quote(piece.get('beats', ''))}",
        "",
    ]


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
