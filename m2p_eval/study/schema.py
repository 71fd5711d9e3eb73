"""The study file, ``study.toml``: its schema and its one reader.

A study file has three parts (every key, its default and which stage reads it are listed in
``docs/formats.md``)::

    [study]       what to render: name, seed, model, clip length, frame rate and size, audio
    [[pieces]]    the performances: id, performer, take, midi, pose (human condition), beats
    [survey]      what participants see: replays, practice, completion, languages, texts

Paths are relative to the study file's folder. :func:`read_study` checks every value's type and
range and raises :class:`~m2p_eval.errors.InputError` with one sentence naming the table and key
(``study.toml [study] seed = 1.5; expected a whole number from 0 to ...``). It does not open the
files a study names: a stage checks the files it needs (:meth:`Study.check_render_inputs` for
``render``; the survey checks its clips), so a survey can run on a machine without the data.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import tomllib

from m2p_eval.errors import InputError
from m2p_eval.study.ids import CONDITION_NAME, CONDITIONS, RECORDED

#: The languages the survey speaks, and its texts in each (part of the contract: render draws
#: the attention checks' instructions with them).
LANGUAGES = ("en", "ja")
TEXTS = Path(__file__).parent / "texts"
#: The paper's five answers, in English, as written to results.csv's ``rating_label``.
RATING_LABELS = {
    1: "clearly generated",
    2: "probably generated",
    3: "can't tell",
    4: "probably human",
    5: "clearly human",
}
#: The side-by-side designs' five answers, likewise.
SIDE_LABELS = {
    1: "left clearly",
    2: "left probably",
    3: "no preference",
    4: "right probably",
    5: "right clearly",
}
#: Clip length in seconds when a study file does not say (the paper's 15 s).
DEFAULT_CLIP_S = 15.0
#: Seconds a rating may come before the clip's end (network and clocks), with min_watch_fraction.
WATCH_TOLERANCE_S = 0.5
#: The largest seed (stimulus ids and excerpts are keyed by it).
MAX_SEED = 2**63 - 1


@dataclass(frozen=True)
class StudyPiece:
    """One performance of the study: both of its clips show the same excerpt of it."""

    piece_id: str
    midi: Path | None
    pose: Path | None
    beats: Path | None
    performer: str = ""
    take: str = ""


@dataclass(frozen=True)
class AttentionCheck:
    """A clip whose right answer is known: any rating in ``answers``."""

    file: Path
    answers: tuple[int, ...]


@dataclass(frozen=True)
class Question:
    """One "about you" question: a choice among ``options`` (value, labels by language) or text."""

    question_id: str
    label: dict[str, str]
    options: tuple[tuple[str, dict[str, str]], ...] = ()
    kind: str = "choice"
    required: bool = True


@dataclass(frozen=True)
class SurveySettings:
    """The ``[survey]`` table: what a participant sees and may do."""

    replays: int = 0
    #: A rating is refused sooner than this share of its clip's length after the server first
    #: served its page (less a tolerance for network and clocks, WATCH_TOLERANCE_S).
    min_watch_fraction: float = 1.0
    separate_pieces: bool = True
    practice_trials: int = 1
    practice_clips: tuple[Path, ...] = ()
    #: Attention checks ``render`` makes (a drawn instruction asks for an answer); 0: none.
    generated_checks: int = 0
    attention_checks: tuple[AttentionCheck, ...] = ()
    completion_code: str = ""
    completion_url: str = ""
    #: Before the practice: how many notes do you hear? Twice wrong: screened out politely.
    sound_check: bool = False
    screened_code: str = ""
    screened_url: str = ""
    #: No enrolment without Prolific's PROLIFIC_PID in the link.
    require_prolific: bool = False
    #: A participant's id derived from their Prolific id and the study's name and seed (reruns
    #: give the same people the same orders: the demo), not drawn at random.
    ids_from_prolific: bool = False
    #: Enrolment closes when this many count (0: no limit) ...
    max_participants: int = 0
    #: ... a participant who rated nothing for this many minutes no longer counting.
    release_unrated_after_min: float = 30.0
    #: A pause screen after every this many clips (0: none; None: about every 5 minutes).
    break_every: int | None = None
    #: "The video does not play" reports a participant may send (each skips that clip).
    max_video_reports: int = 2
    #: Participants the study aims for (the admin view's target; 0: ``max_participants``).
    target_participants: int = 0
    #: The admin view counts a participant silent this long as dropped (0: twice the study's
    #: expected length).
    dropped_after_min: float = 0.0
    #: Stimuli a participant rates (0: every one): a balanced subset, each piece at most once.
    clips_per_participant: int = 0
    languages: tuple[str, ...] = LANGUAGES
    #: Every text a participant reads, by language: the defaults with ``[survey.text.en]`` etc.
    texts: dict[str, dict[str, str]] = field(default_factory=dict)
    #: The "about you" questions (``[[survey.questions]]``, else the paper's).
    questions: tuple[Question, ...] = ()


#: What participants judge: ``rating`` (one clip at a time, five points from clearly generated
#: to clearly human: the paper's), ``preference`` (two conditions' motion of one excerpt side by
#: side: which looks more human?) or ``appropriateness`` (one condition's motion made for the
#: excerpt that plays beside its motion made for another excerpt: which fits the music?).
DESIGNS = ("rating", "preference", "appropriateness")

#: The ``[study]`` keys: every one decides how a clip looks or sounds (render hashes them).
RENDER_SETTINGS = (
    "name",
    "seed",
    "model",
    "background",
    "clip_s",
    "fps",
    "width",
    "height",
    "velocity",
    "soundfont",
    "conditions",
    "hand_marks",
    "max_silence_s",
)
#: ``[study.models]``: a checkpoint for each generated system, and the design (each hashed by
#: render where present, so that a rating study's clips hash as they did before either existed).
STUDY_KEYS = (*RENDER_SETTINGS, "models", "design")

PIECE_KEYS = ("id", "performer", "take", "midi", "pose", "beats")
SURVEY_KEYS = (
    "replays",
    "min_watch_fraction",
    "separate_pieces",
    "practice_trials",
    "practice_clips",
    "generated_checks",
    "attention_checks",
    "completion_code",
    "completion_url",
    "sound_check",
    "screened_code",
    "screened_url",
    "require_prolific",
    "ids_from_prolific",
    "max_participants",
    "release_unrated_after_min",
    "break_every",
    "max_video_reports",
    "target_participants",
    "dropped_after_min",
    "clips_per_participant",
    "languages",
    "text",
    "questions",
)


@dataclass(frozen=True)
class Study:
    """A whole study file, read and checked (``fps`` frames a second, ``width`` x ``height`` px)."""

    path: Path
    name: str
    seed: int
    model: Path | None
    background: Path | None
    clip_s: float
    fps: float
    width: int
    height: int
    velocity: int
    soundfont: Path | None
    conditions: tuple[str, ...]
    hand_marks: bool
    max_silence_s: float
    pieces: tuple[StudyPiece, ...] = field(default_factory=tuple)
    survey: SurveySettings = field(default_factory=SurveySettings)
    #: ``[study.models]``: each generated system's checkpoint, by condition name.
    models: dict[str, Path] = field(default_factory=dict)
    #: One of DESIGNS.
    design: str = "rating"

    @property
    def side_by_side(self) -> bool:
        """Whether each stimulus shows two motions side by side (preference, appropriateness)."""
        return self.design != "rating"

    @property
    def clip_frames(self) -> int:
        return round(self.clip_s * self.fps)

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


class _Table:
    """One TOML table's values, each checked with one error style: ``WHERE key = value; expected``."""

    def __init__(self, values: object, where: str, root: Path) -> None:
        if not isinstance(values, dict):
            raise InputError(f"{where} is not a table.")
        self.values, self.where, self.root = values, where, root

    def refuse_unknown(self, known: tuple[str, ...]) -> None:
        unknown = sorted(set(self.values) - set(known))
        if unknown:
            raise InputError(
                f"{self.where} has the unknown key(s) {', '.join(unknown)}; "
                f"expected some of {', '.join(known)}."
            )

    def fail(self, key: str, expected: str) -> InputError:
        return InputError(f"{self.where} {key} = {self.values.get(key)!r}; expected {expected}.")

    def whole(self, key: str, default: int, low: int, high: int) -> int:
        value = self.values.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.fail(key, f"a whole number from {low} to {high}")
        return value

    def number(self, key: str, default: float, low: float, high: float) -> float:
        value = self.values.get(key, default)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
            or not low <= value <= high
        ):
            raise self.fail(key, f"a number from {low:g} to {high:g}")
        return float(value)

    def flag(self, key: str, default: bool) -> bool:
        value = self.values.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, "true or false")
        return value

    def text(self, key: str, default: str = "") -> str:
        value = self.values.get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, "a string in quotes")
        return value

    def choices(self, key: str, default: tuple[str, ...], allowed: tuple[str, ...]) -> tuple:
        value = self.values.get(key, list(default))
        if (
            not isinstance(value, list)
            or not value
            or any(v not in allowed for v in value)
            or len(set(value)) != len(value)
        ):
            raise InputError(
                f"{self.where} {key} = {value!r}; expected some of {list(allowed)}, each once."
            )
        return tuple(value)

    def path(self, key: str) -> Path | None:
        """A path relative to the study file's folder; empty or absent: None."""
        value = self.text(key)
        return resolve(self.root, value) if value else None


def resolve(root: Path, value: str | PathLike[str]) -> Path:
    """``value`` as a path: absolute as given, else relative to ``root`` (the study's folder)."""
    path = Path(value)
    return path if path.is_absolute() else root / path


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
    root = path.parent
    study = _Table(data.get("study", {}), f"{path} [study]", root)
    study.refuse_unknown(STUDY_KEYS)
    conditions = _conditions(study)
    models = _models(study, conditions)
    width, height = study.whole("width", 720, 16, 4096), study.whole("height", 480, 16, 4096)
    if width % 2 or height % 2:
        raise InputError(
            f"{study.where} width and height must be even (H.264 yuv420p); got {width}x{height}."
        )
    design = _design(study, conditions)
    survey = _survey(data.get("survey", {}), f"{path} [survey]", root)
    if design != "rating":
        survey = dataclasses.replace(survey, texts=design_texts(survey.texts, design))
    return Study(
        path=path,
        name=study.text("name", path.stem),
        seed=study.whole("seed", 0, 0, MAX_SEED),
        model=study.path("model"),
        background=study.path("background"),
        clip_s=study.number("clip_s", DEFAULT_CLIP_S, 0.5, 600.0),
        fps=study.number("fps", 30.0, 1.0, 240.0),
        width=width,
        height=height,
        velocity=study.whole("velocity", 64, 1, 127),
        soundfont=study.path("soundfont"),
        conditions=conditions,
        hand_marks=study.flag("hand_marks", False),
        max_silence_s=study.number("max_silence_s", 2.0, 0.0, 600.0),
        pieces=_pieces(data.get("pieces", []), path),
        survey=survey,
        models=models,
        design=design,
    )


def design_texts(texts: dict[str, dict[str, str]], design: str) -> dict[str, dict[str, str]]:
    """A side-by-side design's texts: its ``<design>_question`` and ``_instructions_body`` as
    ``question`` and ``instructions_body``, and ``side_1..5`` as the five ``rating_`` answers."""
    changed = {}
    for language, table in texts.items():
        table = dict(table)
        table["question"] = table[f"{design}_question"]
        table["instructions_body"] = table[f"{design}_instructions_body"]
        for value in RATING_LABELS:
            table[f"rating_{value}"] = table[f"side_{value}"]
        changed[language] = table
    return changed


def _design(study: _Table, conditions: tuple[str, ...]) -> str:
    design = study.text("design", "rating")
    if design not in DESIGNS:
        raise study.fail("design", f"one of {', '.join(DESIGNS)}")
    if design == "preference" and len(conditions) < 2:
        raise InputError(
            f'{study.where} design = "preference" compares conditions side by side; expected at '
            f"least two conditions, not {list(conditions)}."
        )
    return design


def _conditions(study: _Table) -> tuple[str, ...]:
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


def _models(study: _Table, conditions: tuple[str, ...]) -> dict[str, Path]:
    """``[study.models]``: a checkpoint path for each generated condition it names."""
    table = _Table(study.values.get("models", {}), f"{study.where[:-1]}.models]", study.root)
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
        piece = _Table(item, f"{path} [[pieces]] #{index}", path.parent)
        piece_id = str(piece.values.get("id", "")).strip()
        if not piece_id:
            raise InputError(f"{piece.where} has no id.")
        piece.where += f" ({piece_id})"
        piece.refuse_unknown(PIECE_KEYS)
        pieces.append(
            StudyPiece(
                piece_id,
                piece.path("midi"),
                piece.path("pose"),
                piece.path("beats"),
                piece.text("performer"),
                piece.text("take"),
            )
        )
    ids = [p.piece_id for p in pieces]
    if len(set(ids)) != len(ids):
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        raise InputError(f"{path}: the piece id(s) {', '.join(repeated)} appear twice.", path)
    return tuple(pieces)


def _survey(values: object, where: str, root: Path) -> SurveySettings:
    survey = _Table(values, where, root)
    survey.refuse_unknown(SURVEY_KEYS)
    practice = survey.values.get("practice_clips", [])
    if not isinstance(practice, list) or not all(isinstance(p, str) and p for p in practice):
        raise InputError(f"{where} practice_clips must be a list of MP4 files.")
    url = _address(survey, "completion_url")
    return SurveySettings(
        replays=survey.whole("replays", 0, 0, 100),
        min_watch_fraction=survey.number("min_watch_fraction", 1.0, 0.0, 1.0),
        separate_pieces=survey.flag("separate_pieces", True),
        practice_trials=survey.whole("practice_trials", 1, 0, 100),
        practice_clips=tuple(resolve(root, p) for p in practice),
        generated_checks=survey.whole("generated_checks", 0, 0, 20),
        attention_checks=_attention_checks(survey.values.get("attention_checks", []), where, root),
        completion_code=survey.text("completion_code"),
        completion_url=url,
        sound_check=survey.flag("sound_check", False),
        screened_code=survey.text("screened_code"),
        screened_url=_address(survey, "screened_url"),
        require_prolific=survey.flag("require_prolific", False),
        ids_from_prolific=survey.flag("ids_from_prolific", False),
        max_participants=survey.whole("max_participants", 0, 0, 1_000_000),
        release_unrated_after_min=survey.number("release_unrated_after_min", 30.0, 1.0, 10_080.0),
        break_every=survey.whole("break_every", 0, 0, 10_000)
        if "break_every" in survey.values
        else None,
        max_video_reports=survey.whole("max_video_reports", 2, 0, 100),
        target_participants=survey.whole("target_participants", 0, 0, 1_000_000),
        dropped_after_min=survey.number("dropped_after_min", 0.0, 0.0, 10_080.0),
        clips_per_participant=survey.whole("clips_per_participant", 0, 0, 100_000),
        languages=survey.choices("languages", LANGUAGES, LANGUAGES),
        texts=_texts(survey.values.get("text", {}), where),
        questions=parse_questions(survey.values["questions"], where)
        if "questions" in survey.values
        else default_questions(),
    )


def _address(table: _Table, key: str) -> str:
    url = table.text(key)
    if url and not url.startswith(("https://", "http://")):
        raise table.fail(key, "an http(s) address")
    return url


def _attention_checks(items: object, where: str, root: Path) -> tuple[AttentionCheck, ...]:
    if not isinstance(items, list):
        raise InputError(f"{where} attention_checks must be [[survey.attention_checks]] tables.")
    checks = []
    for index, item in enumerate(items, start=1):
        check = _Table(item, f"{where} [[survey.attention_checks]] #{index}", root)
        file = check.values.get("file", "")
        if not isinstance(file, str) or not file:
            raise check.fail("file", "the check clip's path (relative to the study file)")
        answers = check.values.get("answers", [])
        if (
            not isinstance(answers, list)
            or not answers
            or any(isinstance(a, bool) or a not in RATING_LABELS for a in answers)
        ):
            raise check.fail("answers", "a list of ratings 1 to 5")
        checks.append(AttentionCheck(resolve(root, file), tuple(sorted(answers))))
    return tuple(checks)


def default_texts() -> dict[str, dict[str, str]]:
    """The survey's own texts, by language (``texts/en.toml``, ``texts/ja.toml``)."""
    return {
        language: tomllib.loads((TEXTS / f"{language}.toml").read_text(encoding="utf-8"))
        for language in LANGUAGES
    }


def default_questions() -> tuple[Question, ...]:
    """The paper's "about you" questions (``texts/questions.toml``)."""
    path = TEXTS / "questions.toml"
    return parse_questions(tomllib.loads(path.read_text(encoding="utf-8"))["questions"], str(path))


def _texts(values: object, where: str) -> dict[str, dict[str, str]]:
    """The survey's texts with the study's ``[survey.text.<language>]`` replacing any of them."""
    if not isinstance(values, dict):
        raise InputError(f"{where} text must be tables such as [survey.text.en].")
    texts = default_texts()
    for language, table in values.items():
        if language not in LANGUAGES or not isinstance(table, dict):
            raise InputError(
                f"{where} [survey.text.{language}]: expected a table for one of {', '.join(LANGUAGES)}."
            )
        unknown = sorted(set(table) - set(texts["en"]))
        if unknown:
            raise InputError(
                f"{where} [survey.text.{language}] has unknown key(s) {', '.join(unknown)}; "
                f"the keys are those of {TEXTS / 'en.toml'}."
            )
        texts[language].update({str(k): str(v) for k, v in table.items()})
    return texts


def parse_questions(items: Any, where: str) -> tuple[Question, ...]:
    """Questions from a list of tables (the survey's default questions file is read by it too)."""
    if not isinstance(items, list):
        raise InputError(f"{where} questions must be [[survey.questions]] tables.")
    questions, ids = [], set()
    for index, item in enumerate(items, start=1):
        at = f"{where} [[survey.questions]] #{index}"
        if not isinstance(item, dict):
            raise InputError(f"{at} is not a table.")
        question_id = str(item.get("id", "")).strip()
        if not question_id.isidentifier() or question_id in ids:
            raise InputError(
                f"{at}: id {question_id!r} must be a unique name of letters, digits, _."
            )
        ids.add(question_id)
        label = item.get("label", {})
        label = {"en": label} if isinstance(label, str) else dict(label)
        kind = item.get("type", "choice")
        if kind not in ("choice", "text"):
            raise InputError(f"{at} ({question_id}): type {kind!r}; expected choice or text.")
        options = []
        for option in item.get("options", []):
            if isinstance(option, str):
                option = {"value": option, "en": option}
            if not isinstance(option, dict) or not str(option.get("value", "")):
                raise InputError(f"{at} ({question_id}): every option needs a value.")
            labels = {k: str(v) for k, v in option.items() if k != "value"}
            options.append((str(option["value"]), labels))
        if kind == "choice" and len(options) < 2:
            raise InputError(f"{at} ({question_id}): a choice needs at least two options.")
        required = item.get("required", True)
        if not isinstance(required, bool):
            raise InputError(
                f"{at} ({question_id}): required = {required!r}; expected true or false."
            )
        questions.append(Question(question_id, label, tuple(options), kind, required))
    return tuple(questions)
