"""The survey's settings: the study file's ``[survey]`` table (read by :mod:`m2p_eval.study`),
the survey's own texts and questions, and the rendered clips the manifest lists.

The survey never imports the stimuli stage: it meets it in the manifest (:mod:`m2p_eval.study`).
Every key of ``[survey]`` is listed in ``docs/formats.md``; its texts and questions (the study's
``m2p_eval/study/texts/``, replaceable in ``[survey.text.en]`` and ``[[survey.questions]]``) come
read and checked from :mod:`m2p_eval.study`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

from m2p_eval.errors import InputError
from m2p_eval.study import (
    RATING_LABELS,
    ManifestRow,
    Question,
    Study,
    SurveySettings,
    Workspace,
    check_clips,
    clip_path,
    derived_id,
    read_manifest,
    read_study,
)
from m2p_eval.study.schema import WATCH_TOLERANCE_S, default_texts

__all__ = [
    "RATING_LABELS",
    "Clip",
    "Question",
    "SurveyConfig",
    "check_servable",
    "default_texts",
    "read_survey_config",
]


#: The row of a clip the study file names (practice_clips, attention_checks): no manifest row.
NO_ROW = ManifestRow("", "", "", "", "", 0.0, 0.0, "", "", "")


def _from_row(column: str) -> property:
    """A clip's value of one manifest column (``""`` or 0 for a file the study file names)."""
    return property(lambda clip: getattr(clip.row, column), doc=f"manifest.csv's ``{column}``.")


@dataclass(frozen=True)
class Clip:
    """One video the survey can show, known to participants only by ``clip_id``.

    ``kind`` is ``trial`` (a stimulus of the manifest, analysed), ``practice`` (not analysed) or
    ``check`` (an attention check, answered correctly by any rating in ``answers``). What the
    manifest says of it is its ``row``, read as ``clip.piece``, ``clip.duration_s`` (seconds;
    0 where the survey does not know it), ``clip.language`` and ``clip.item`` (a check
    version's), ``clip.right_condition`` (side by side: the right half's) and so on.
    """

    clip_id: str
    kind: str
    path: Path
    answers: tuple[int, ...] = ()
    row: ManifestRow = NO_ROW

    piece = _from_row("piece")
    condition = _from_row("condition")
    performer = _from_row("performer")
    take = _from_row("take")
    sha256 = _from_row("sha256")
    duration_s = _from_row("duration_s")
    language = _from_row("language")
    item = _from_row("item")
    right_condition = _from_row("right_condition")
    left_source = _from_row("left_source")
    right_source = _from_row("right_source")

    @property
    def cell(self) -> str:
        """What the clip compares, whichever side shows what: its condition; a preference
        pair's two conditions (``a vs b`` in sorted order); an appropriateness pair's one
        condition. A participant sees each (piece, cell) once, in one arrangement."""
        if self.right_condition and self.right_condition != self.condition:
            return " vs ".join(sorted((self.condition, self.right_condition)))
        return self.condition


#: Seconds a participant typically spends on a clip besides watching it (answering, loading).
ANSWER_S = 6.0
#: Seconds for consent, questions, instructions and the sound check, in the expected length.
SETUP_S = 120.0
#: The default break: about every this many seconds of clips.
BREAK_AFTER_S = 300.0


@dataclass(frozen=True)
class SurveyConfig:
    """A study as the survey serves it: the study file read (its ``[survey]`` settings as
    :attr:`survey`) and the clips it shows, from the manifest and the study file."""

    study: Study
    manifest_path: Path
    clips: dict[str, Clip]
    #: One Last-Modified time for every clip (the manifest's, seconds since the epoch).
    clips_modified: float = 0.0
    #: The language versions of render's attention checks and the sound check's clips, by id.
    versions: dict[str, Clip] = field(default_factory=dict)

    @property
    def survey(self) -> SurveySettings:
        """The study file's ``[survey]`` settings."""
        return self.study.survey

    @cached_property
    def clip_s(self) -> float:
        """A typical clip's length in seconds: the stimuli's mean (the manifest's)."""
        lengths = [c.duration_s for c in self.clips.values() if c.kind == "trial" and c.duration_s]
        return sum(lengths) / len(lengths) if lengths else 15.0

    @cached_property
    def break_every(self) -> int:
        """Clips between two pause screens (0: no breaks; ``[survey] break_every``, else about
        every BREAK_AFTER_S seconds of clips)."""
        if self.survey.break_every is not None:
            return self.survey.break_every
        return max(1, round(BREAK_AFTER_S / (self.clip_s + ANSWER_S)))

    def seconds_left(self, position: int, n_trials: int) -> float:
        """The expected seconds from the trial at ``position`` to the end of the study."""
        return max(0, n_trials - position) * (self.clip_s + ANSWER_S)

    @property
    def expected_s(self) -> float:
        """The study's expected length in seconds, from consent to the last answer (no breaks)."""
        return SETUP_S + self.seconds_left(0, self.n_trials)

    @property
    def expected_minutes(self) -> int:
        """The expected length in whole minutes, rounded up: what the consent page says."""
        return math.ceil(self.expected_s / 60)

    @cached_property
    def texts(self) -> dict[str, dict[str, str]]:
        """The participants' texts by language, the study's length filled in (``{minutes}`` of
        the consent page: :attr:`expected_minutes`)."""
        minutes = str(self.expected_minutes)
        return {
            language: {**table, "consent_body": table["consent_body"].replace("{minutes}", minutes)}
            for language, table in self.survey.texts.items()
        }

    @property
    def dropped_after_s(self) -> float:
        """Seconds of silence after which the admin view counts a participant as dropped."""
        return (
            60 * self.survey.dropped_after_min
            if self.survey.dropped_after_min
            else 2 * self.expected_s
        )

    @property
    def target(self) -> int:
        """Participants the study aims for (0: not set)."""
        return self.survey.target_participants or self.survey.max_participants

    @property
    def sounds(self) -> list[Clip]:
        """The sound check's versions (how many notes each plays is its ``answers``)."""
        return sorted(
            (c for c in self.versions.values() if c.kind == "sound"), key=lambda c: c.clip_id
        )

    def shown_as(self, clip_id: str, language: str) -> str:
        """The id of the file to show for ``clip_id``: a check in the participant's language."""
        for version in self.versions.values():
            if version.item == clip_id and version.language == language:
                return version.clip_id
        return clip_id

    def media(self, clip_id: str) -> Clip | None:
        """The clip or check version served at ``/clips/<clip_id>.mp4``."""
        return self.clips.get(clip_id) or self.versions.get(clip_id)

    def min_watch_s(self, clip_id: str) -> float:
        """Seconds after its page was first served before a rating of this clip is accepted."""
        clip = self.clips[clip_id]
        return max(0.0, clip.duration_s * self.survey.min_watch_fraction - WATCH_TOLERANCE_S)

    def of_kind(self, kind: str) -> list[Clip]:
        return sorted((c for c in self.clips.values() if c.kind == kind), key=lambda c: c.clip_id)

    @property
    def n_practice(self) -> int:
        """Practice trials a participant gets (no more than there are practice clips)."""
        return min(self.survey.practice_trials, len(self.of_kind("practice")))

    @property
    def side_by_side(self) -> bool:
        """Whether each stimulus shows two motions (preference, appropriateness)."""
        return self.study.side_by_side

    @cached_property
    def cells(self) -> dict[tuple[str, str], list[Clip]]:
        """Each (piece, cell)'s stimuli: one clip, or a side-by-side pair's two arrangements."""
        grouped: dict[tuple[str, str], list[Clip]] = {}
        for clip in self.of_kind("trial"):
            grouped.setdefault((clip.piece, clip.cell), []).append(clip)
        return grouped

    @property
    def n_stimuli(self) -> int:
        """Stimuli one participant rates: one of every cell, or ``clips_per_participant``."""
        return self.survey.clips_per_participant or len(self.cells)

    @property
    def n_trials(self) -> int:
        """Clips one participant sees: practice, the stimuli, every attention check."""
        return self.n_practice + self.n_stimuli + len(self.of_kind("check"))


def read_manifest_clips(path: Path, verify: bool = True) -> tuple[list[Clip], dict[str, Clip]]:
    """The manifest's clips, each checked to exist (and, with ``verify``, to match its hash):
    the ones a sequence holds (stimuli as ``trial``, practice, one ``check`` an attention check,
    by its item id) and every language version of the checks, by their own ids."""
    rows = read_manifest(path)
    check_clips(path, rows, hashes=verify)
    clips, versions = [], {}
    kinds = {"stimulus": "trial", "practice": "practice", "check": "check", "sound": "sound"}
    for row in rows:
        file = clip_path(path, row)  # absolute: Flask resolves relative paths elsewhere
        answers = tuple(int(a) for a in row.answers.split(",") if a)
        clip = Clip(row.stimulus_id, kinds[row.kind], file, answers, row)
        if row.kind in ("check", "sound"):  # served by their own ids, not held in a sequence
            versions[row.stimulus_id] = clip
            if row.kind == "sound":
                continue
            if row.item not in {c.clip_id for c in clips}:  # the check itself, by its item id
                check = replace(row, stimulus_id=row.item, sha256=row.item, language="", item="")
                clips.append(replace(clip, clip_id=row.item, row=check))
        else:
            clips.append(clip)
    return clips, versions


def _existing_file(path: Path, where: str) -> Path:
    if not path.is_file():
        raise InputError(
            f"{where}: {str(path)!r} is not a file (paths are relative to the study file)."
        )
    return path.resolve()


def check_servable(config: SurveyConfig) -> None:
    """What the survey refuses to start with, though the study reads (export and the admin
    view still read it): a sound check that would screen participants out with no code and no
    next step."""
    survey = config.survey
    if survey.sound_check and not (survey.screened_code or survey.screened_url):
        raise InputError(
            f"{config.study.path} [survey] sound_check = true, but screened_code and "
            "screened_url are empty: a participant it screens out would get no code and no next "
            'step; set screened_code (Prolific: your "screened out" code) or screened_url, or '
            "set sound_check = false."
        )


def read_survey_config(
    study_path: str | Path, stimuli_dir: str | Path | None = None, verify: bool = True
) -> SurveyConfig:
    """Read the study file's survey settings and its rendered clips; InputError names the field."""
    study = read_study(study_path)
    survey = study.survey
    where = f"{study.path} [survey]"
    manifest = Workspace.of(study.path).manifest(stimuli_dir)
    listed, versions = read_manifest_clips(manifest, verify)
    trials = [c for c in listed if c.kind == "trial"]
    clips = {c.clip_id: c for c in listed if c.kind != "practice" or not survey.practice_clips}
    name, seed = study.name, study.seed
    if survey.practice_clips:
        for index, value in enumerate(survey.practice_clips, start=1):
            path = _existing_file(value, f"{where} practice_clips #{index}")
            clip_id = derived_id(name, seed, "practice-file", path.name)
            clips[clip_id] = Clip(clip_id, "practice", path)
    for index, check in enumerate(survey.attention_checks, start=1):
        at = f"{where} [[survey.attention_checks]] #{index} file"
        path = _existing_file(check.file, at)
        clip_id = derived_id(name, seed, "check", path.name)
        clips[clip_id] = Clip(clip_id, "check", path, answers=check.answers)

    config = SurveyConfig(
        study=study,
        manifest_path=manifest,
        clips=clips,
        clips_modified=int(manifest.stat().st_mtime),
        versions=versions,
    )
    if survey.sound_check and not config.sounds:
        raise InputError(
            f"{where} sound_check = true, but {manifest} has no sound-check clips; render the "
            "study again ('m2p-eval render'), or set it to false."
        )
    if survey.clips_per_participant:
        _check_subsets(config, trials, where)
    elif survey.separate_pieces:
        pieces = [c.piece for c in trials]
        most = max(pieces.count(p) for p in set(pieces))
        if most > math.ceil(len(pieces) / 2):
            raise InputError(
                f"{where} separate_pieces = true, but with {len(set(pieces))} piece(s) the clips of "
                "one piece cannot all be kept apart; set it to false."
            )
    return config


def _check_subsets(config: SurveyConfig, trials: list[Clip], where: str) -> None:
    """Balanced subsets need every piece in every condition, and no more clips than pieces."""
    pieces = sorted({c.piece for c in trials})
    conditions = sorted({c.cell for c in trials})
    if config.survey.clips_per_participant > len(pieces):
        raise InputError(
            f"{where} clips_per_participant = {config.survey.clips_per_participant}, but the study has "
            f"{len(pieces)} piece(s) and a participant sees each piece at most once; expected "
            f"at most {len(pieces)} (or 0: every clip)."
        )
    cells = config.cells
    missing = [(p, c) for p in pieces for c in conditions if (p, c) not in cells]
    if missing or any(len(clips) != (2 if config.side_by_side else 1) for clips in cells.values()):
        shown = ", ".join(f"{p} {c}" for p, c in missing[:4]) or "a piece with two clips"
        raise InputError(
            f"{where} clips_per_participant needs one clip of every piece in every condition; "
            f"{config.manifest_path} lacks {shown}."
        )
