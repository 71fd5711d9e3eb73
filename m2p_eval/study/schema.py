"""The study file, ``study.toml``: its schema and its one reader.

A study file has three parts (every key, its default and which stage reads it are listed in
``docs/formats.md``)::

    [study]       what to render: name, seed, model, clip length, frame rate and size, audio
    [[pieces]]    the performances: id, performer, take, midi, pose (human condition), beats
    [survey]      what participants see: replays, practice, completion, languages, texts

Each key is declared once, as a field of its table's dataclass (:class:`Study`,
:class:`StudyPiece`, :class:`~m2p_eval.study.survey_settings.SurveySettings`) made by
:func:`~m2p_eval.study.settings.setting`, with its default, bounds and documentation.

Paths are relative to the study file's folder. :func:`read_study` checks every value's type and
range and raises :class:`~m2p_eval.errors.InputError` with one sentence naming the table and key
(``study.toml [study] seed = 1.5; expected a whole number from 0 to ...``). It does not open the
files a study names: a stage checks the files it needs (:meth:`Study.check_render_inputs` for
``render``; the survey checks its clips), so a survey can run on a machine without the data.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import tomllib

from m2p_eval.errors import InputError
from m2p_eval.study.ids import CONDITION_NAME, CONDITIONS, RECORDED
from m2p_eval.study.settings import (
    Table,
    keys,
    read_setting,
    read_settings,
    resolve,
    setting,
    settings_of,
)
from m2p_eval.study.survey_settings import (
    WATCH_TOLERANCE_S,
    AttentionCheck,
    SurveySettings,
    read_survey_settings,
)
from m2p_eval.study.survey_texts import (
    LANGUAGES,
    RATING_LABELS,
    SIDE_LABELS,
    TEXTS,
    Question,
    default_questions,
    default_texts,
    design_texts,
    parse_questions,
)

__all__ = [
    "DEFAULT_CLIP_S",
    "DESIGNS",
    "LANGUAGES",
    "MAX_SEED",
    "PIECE_KEYS",
    "RATING_LABELS",
    "RENDER_SETTINGS",
    "SIDE_LABELS",
    "STUDY_KEYS",
    "SURVEY_KEYS",
    "TEXTS",
    "WATCH_TOLERANCE_S",
    "AttentionCheck",
    "Question",
    "Study",
    "StudyPiece",
    "SurveySettings",
    "default_questions",
    "default_texts",
    "parse_questions",
    "read_study",
    "resolve",
]

#: Clip length in seconds when a study file does not say (the paper's 15 s).
DEFAULT_CLIP_S = 15.0
#: The largest seed (stimulus ids and excerpts are keyed by it).
MAX_SEED = 2**63 - 1
#: What participants judge: ``rating`` (one clip at a time, five points from clearly generated
#: to clearly human: the paper's), ``preference`` (two conditions' motion of one excerpt side by
#: side: which looks more human?) or ``appropriateness`` (one condition's motion made for the
#: excerpt that plays beside its motion made for another excerpt: which fits the music?).
DESIGNS = ("rating", "preference", "appropriateness")


#: Side-by-side clips: the two halves are this many pixels apart (a dark bar; even, for H.264).
#: Part of the contract: render draws it, the survey sizes the video's box with it.
DIVIDER_PX = 8


@dataclass(frozen=True)
class StudyPiece:
    """One performance of the study: both of its clips show the same excerpt of it."""

    piece_id: str = setting(
        doc="piece id (written to manifest.csv and results.csv `piece`)",
        key="id",
        kind="custom",
        type_text="string",
        default_text="required, unique",
        allowed_text="any",
    )
    performer: str = setting("", "performer, for the manifest")
    take: str = setting("", "take id, for the manifest")
    midi: Path | None = setting(
        None, "MIDI performance", kind="path", default_text="required by render"
    )
    pose: Path | None = setting(
        None,
        "recorded pose CSV (the human condition)",
        kind="path",
        default_text="required by render if `conditions` has `human`",
    )
    beats: Path | None = setting(
        None, "ASAP beat file", kind="path", default_text="none (MIDI tempo map)"
    )


@dataclass(frozen=True)
class Study:
    """A whole study file, read and checked (``fps`` frames a second, ``width`` x ``height`` px)."""

    path: Path
    name: str = setting(
        "",
        "study name; keys the stimulus ids with `seed`",
        kind="custom",
        type_text="string",
        default_text="the study file's name without `.toml`",
        allowed_text="any",
    )
    seed: int = setting(
        0,
        "draws the excerpts and keys the ids",
        low=0,
        high=MAX_SEED,
        allowed_text="0 to 2^63 - 1",
    )
    model: Path | None = setting(
        None,
        "checkpoint for the condition named `generated`; its `fps` must equal `fps`",
        kind="path",
        allowed_text="existing file; required if `conditions` has `generated` and "
        "`[study.models]` gives it none",
    )
    background: Path | None = setting(
        None,
        "still of the camera behind the skeleton",
        kind="path",
        default_text="none (a drawn keyboard)",
        allowed_text="existing PNG/JPEG",
    )
    clip_s: float = setting(DEFAULT_CLIP_S, "clip length, seconds", low=0.5, high=600.0)
    fps: float = setting(30.0, "frames a second of the clips", low=1.0, high=240.0)
    width: int = setting(
        720, "clip width, pixels", low=16, high=4096, allowed_text="16 to 4096, even"
    )
    height: int = setting(
        480, "clip height, pixels", low=16, high=4096, allowed_text="16 to 4096, even"
    )
    velocity: int = setting(64, "every note-on plays at this MIDI velocity", low=1, high=127)
    soundfont: Path | None = setting(
        None,
        "General MIDI soundfont",
        kind="path",
        default_text="none (TimGM6mb, shipped with pretty_midi)",
        allowed_text="existing `.sf2`",
    )
    loudness_lufs: float = setting(
        -23.0,
        "every clip's integrated loudness (ITU-R BS.1770), LUFS: one gain a piece, the same "
        "for its conditions, true peak at most -1 dBTP",
        low=-70.0,
        high=-5.0,
    )
    conditions: tuple[str, ...] = setting(
        CONDITIONS,
        "conditions to render: `human` is the recorded motion; every other condition is a "
        "generated system, with a checkpoint in `[study.models]` (or, for `generated`, `model`)",
        kind="custom",
        type_text="list of strings",
        default_text='`["human", "generated"]`',
        allowed_text="names of a letter, then letters, digits, `_` or `-` (at most 32), each "
        "once, not empty",
    )
    hand_marks: bool = setting(False, "draw the authors' translucent hand ellipses")
    max_silence_s: float = setting(
        2.0,
        "no excerpt holds a longer stretch without a sounding note, seconds",
        low=0.0,
        high=600.0,
    )
    pieces: tuple[StudyPiece, ...] = field(default_factory=tuple)
    survey: SurveySettings = field(default_factory=SurveySettings)
    models: dict[str, Path] = setting(
        doc="each generated system's checkpoint, by condition name (below)",
        kind="custom",
        default_factory=dict,
        type_text="table `[study.models]`",
        default_text="none",
        allowed_text="existing files, one a generated condition",
    )
    design: str = setting(
        "rating",
        "what participants judge (below)",
        kind="custom",
        default_text='`"rating"`',
        type_text="string",
        allowed_text=", ".join(f"`{d}`" for d in DESIGNS),
    )

    @property
    def side_by_side(self) -> bool:
        """Whether each stimulus shows two motions side by side (preference, appropriateness)."""
        return self.design != "rating"

    @property
    def clip_frames(self) -> int:
        return round(self.clip_s * self.fps)

    @property
    def clip_size_px(self) -> tuple[int, int]:
        """A stimulus clip's (width, height) in pixels: the frame's, or side by side two frames
        and the divider between them (:data:`DIVIDER_PX`)."""
        if self.side_by_side:
            return 2 * self.width + DIVIDER_PX, self.height
        return self.width, self.height

    @property
    def systems(self) -> tuple[str, ...]:
        """The generated conditions (every condition but the recorded motion), in study order."""
        return tuple(c for c in self.conditions if c != RECORDED)

    def checkpoint(self, condition: str) -> Path | None:
        """The checkpoint that generates ``condition``: ``[study.models]``'s, else (for the
        condition named ``generated``) ``model``; None for the recorded motion."""
        if condition == RECORDED:
            return None
        return self.models.get(condition, self.model if condition == "generated" else None)

    def render_settings(self) -> dict[str, str]:
        """The settings that decide a clip's pixels and sound, as text (hashed by render)."""
        settings = {key: str(getattr(self, key)) for key in RENDER_SETTINGS}
        if self.models:  # absent from a two-condition study, whose hashes stay as they were
            settings["models"] = str(sorted((k, str(v)) for k, v in self.models.items()))
        if self.side_by_side:
            settings["design"] = self.design
        return settings

    def check_render_inputs(self) -> None:
        """Check what ``render`` needs: pieces, the model, and every file they name."""
        where = f"{self.path} [study]"
        if not self.pieces:
            raise InputError(f"{self.path} lists no [[pieces]].", self.path)
        if self.design == "appropriateness" and len(self.pieces) < 2:
            raise InputError(
                f'{where} design = "appropriateness" pairs each piece\'s motion with another '
                f"piece's; expected at least two [[pieces]], not {len(self.pieces)}.",
                self.path,
            )
        for system in self.systems:
            if system in self.models:
                _existing(self.models[system], f"{where} models.{system}", required=True)
            elif system == "generated":
                _existing(self.model, f"{where} model", required=True)
            else:
                raise InputError(
                    f"{self.path} [study.models] has no checkpoint for the condition {system!r}; "
                    f'expected a line {system} = "model.pt".'
                )
        _existing(self.background, f"{where} background")
        _existing(self.soundfont, f"{where} soundfont")
        for index, piece in enumerate(self.pieces, start=1):
            at = f"{self.path} [[pieces]] #{index} ({piece.piece_id})"
            _existing(piece.midi, f"{at} midi", required=True)
            _existing(piece.pose, f"{at} pose", required=RECORDED in self.conditions)
            _existing(piece.beats, f"{at} beats")


def _existing(path: Path | None, where: str, required: bool = False) -> None:
    if path is None:
        if required:
            raise InputError(f"{where} is empty; expected a file path.")
        return
    if not path.exists():
        raise InputError(f"{where}: {path} does not exist.")


#: The ``[study]`` keys that decide how a clip looks or sounds (render hashes them, in this
#: order); ``models`` and ``design`` are hashed only where present (:meth:`Study.render_settings`).
RENDER_SETTINGS = tuple(key for key in keys(Study) if key not in ("models", "design"))
STUDY_KEYS = keys(Study)
PIECE_KEYS = keys(StudyPiece)
SURVEY_KEYS = keys(SurveySettings)


def read_study(path: str | PathLike[str]) -> Study:
    """Read and check a study file; InputError names the table and key that is wrong."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"{path} does not exist; expected the study file (write one with 'm2p-eval study init').",
            path,
        )
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"{path} is not valid TOML ({error}).", path) from None
    unknown = sorted(set(data) - {"study", "pieces", "survey"})
    if unknown:
        raise InputError(
            f"{path} has the unknown table(s) {', '.join(unknown)}; expected [study], "
            "[[pieces]] and [survey].",
            path,
        )
    values = _study_settings(Table(data.get("study", {}), f"{path} [study]", path.parent), path)
    survey = read_survey_settings(data.get("survey", {}), f"{path} [survey]", path.parent)
    if values["design"] != "rating":
        survey = dataclasses.replace(survey, texts=design_texts(survey.texts, values["design"]))
    return Study(path=path, pieces=_pieces(data.get("pieces", []), path), survey=survey, **values)


def _study_settings(study: Table, path: Path) -> dict[str, Any]:
    """The ``[study]`` table's settings, by field name."""
    study.refuse_unknown(STUDY_KEYS)
    conditions = _conditions(study)
    models = _models(study, conditions)
    declared = dict(settings_of(Study))
    width, height = (read_setting(study, declared[key]) for key in ("width", "height"))
    if width % 2 or height % 2:
        raise InputError(
            f"{study.where} width and height must be even (H.264 yuv420p); got {width}x{height}."
        )
    design = _design(study, conditions)
    return read_settings(
        Study,
        study,
        {
            "name": lambda table: table.text("name", path.stem),
            "conditions": lambda table: conditions,
            "models": lambda table: models,
            "design": lambda table: design,
        },
    )


def _design(study: Table, conditions: tuple[str, ...]) -> str:
    design = study.text("design", "rating")
    if design not in DESIGNS:
        raise study.fail("design", f"one of {', '.join(DESIGNS)}")
    if design == "preference" and len(conditions) < 2:
        raise InputError(
            f'{study.where} design = "preference" compares conditions side by side; expected at '
            f"least two conditions, not {list(conditions)}."
        )
    return design


def _conditions(study: Table) -> tuple[str, ...]:
    """``conditions``: unique names, ``human`` (the recorded motion) and any generated systems."""
    value = study.values.get("conditions", list(CONDITIONS))
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(v, str) and CONDITION_NAME.fullmatch(v) for v in value)
        or len(set(value)) != len(value)
    ):
        raise InputError(
            f"{study.where} conditions = {value!r}; expected a list of unique names (a letter, "
            'then letters, digits, _ or -), such as ["human", "generated"].'
        )
    return tuple(value)


def _models(study: Table, conditions: tuple[str, ...]) -> dict[str, Path]:
    """``[study.models]``: a checkpoint path for each generated condition it names."""
    table = Table(study.values.get("models", {}), f"{study.where[:-1]}.models]", study.root)
    models = {}
    for name in table.values:
        if name not in conditions or name == RECORDED:
            raise InputError(
                f"{table.where} names {name!r}, which is not one of the generated conditions "
                f"{list(c for c in conditions if c != RECORDED)}."
            )
        models[name] = table.path(name)
        if models[name] is None:
            raise table.fail(name, "the system's checkpoint (a .pt file)")
    return models


def _pieces(items: object, path: Path) -> tuple[StudyPiece, ...]:
    if not isinstance(items, list):
        raise InputError(f"{path} pieces must be [[pieces]] tables.", path)
    pieces = []
    for index, item in enumerate(items, start=1):
        piece = Table(item, f"{path} [[pieces]] #{index}", path.parent)
        piece.where += f" ({_piece_id(piece)})"
        pieces.append(StudyPiece(**read_settings(StudyPiece, piece, {"piece_id": _piece_id})))
    ids = [p.piece_id for p in pieces]
    if len(set(ids)) != len(ids):
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        raise InputError(f"{path}: the piece id(s) {', '.join(repeated)} appear twice.", path)
    return tuple(pieces)


def _piece_id(piece: Table) -> str:
    piece_id = str(piece.values.get("id", "")).strip()
    if not piece_id:
        raise InputError(f"{piece.where} has no id.")
    return piece_id
