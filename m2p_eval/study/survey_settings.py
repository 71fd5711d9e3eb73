"""The study file's ``[survey]`` table: what a participant sees and may do, each key declared once.

Every field of :class:`SurveySettings` is a :func:`~m2p_eval.study.settings.setting`: its default,
bounds and documentation, from which the reader (:func:`read_survey_settings`), the lines that
``study init`` writes and the ``[survey]`` table of ``docs/formats.md`` all come.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from m2p_eval.errors import InputError
from m2p_eval.study.settings import Table, read_settings, resolve, setting
from m2p_eval.study.survey_texts import (
    LANGUAGES,
    RATING_LABELS,
    Question,
    default_questions,
    parse_questions,
    read_texts,
)

#: Seconds a rating may come before the clip's end (network and clocks), with min_watch_fraction.
WATCH_TOLERANCE_S = 0.5


@dataclass(frozen=True)
class AttentionCheck:
    """A clip whose right answer is known: any rating in ``answers``."""

    file: Path
    answers: tuple[int, ...]


_PROLIFIC_URL = 'e.g. "https://app.prolific.com/submissions/complete?cc={code}"'


@dataclass(frozen=True)
class SurveySettings:
    """The ``[survey]`` table: what a participant sees and may do."""

    replays: int = setting(
        0,
        "extra plays allowed after the first",
        low=0,
        high=100,
        note="extra plays allowed after the first (the paper: none)",
    )
    min_watch_fraction: float = setting(
        1.0,
        "the server refuses an answer that comes sooner than this share of the clip's length "
        f"(less {WATCH_TOLERANCE_S} s for network and clocks) after it first served the trial "
        "page; 0 turns the check off (simulated raters)",
        low=0.0,
        high=1.0,
        note="the server refuses an answer sooner than this share of the clip",
    )
    separate_pieces: bool = setting(
        True,
        "never two clips of one piece one after the other; refused if impossible (one piece has "
        "more than half the clips)",
        note="never two clips of one piece one after the other",
    )
    practice_trials: int = setting(
        1,
        "practice clips shown first (not analysed); `render` makes this many from stretches of "
        "the takes that no stimulus shows",
        low=0,
        high=100,
        note="practice clips first (not analysed): render cuts them elsewhere",
    )
    practice_clips: tuple[Path, ...] = setting(
        (),
        "your own practice videos instead (served as they are, not padded to the clips' length)",
        kind="custom",
        type_text="list of paths",
        default_text="`[]`",
        allowed_text="existing MP4 files",
        note="your own practice videos (MP4) instead of render's",
        init="[]",
    )
    generated_checks: int = setting(
        0,
        "attention checks `render` makes: a clip like the others over which, at a random moment, "
        'a line of text asks for a given answer ("Please answer: probably generated"), one clip '
        "a language, each participant shown the one in their language; 0 for an exact "
        "replication of the paper",
        low=0,
        high=20,
        default_text="0 (`study init` writes 2)",
        init="2",
        note="attention checks render makes (0: none, as the paper)",
    )
    attention_checks: tuple[AttentionCheck, ...] = setting(
        (),
        "your own clips with a known answer (served as they are)",
        kind="custom",
        type_text="array of tables",
        default_text="`[]`",
        allowed_text="see below",
        example='[[survey.attention_checks]]\nfile = "checks/answer-1.mp4"\nanswers = [1]',
        commented=True,
        note="a clip whose answer is known, for screening raters",
    )
    completion_code: str = setting(
        "",
        "one code for every participant; empty: a code each (`M2P-` and 8 hex digits)",
        note="one code for all (e.g. Prolific's); empty: a code each",
    )
    completion_url: str = setting(
        "",
        "where the last page sends the participant; `{code}` is replaced by the completion code",
        kind="address",
        note=_PROLIFIC_URL,
    )
    sound_check: bool = setting(
        False,
        "before the practice, a page plays a few notes (`render` makes three versions, 2 to 5 "
        "notes, one length) and asks how many; a wrong answer gets another version, two wrong "
        "answers screen the participant out",
        default_text="false (`study init` writes true)",
        init="true",
        note="first: how many notes do you hear? (twice wrong: screened out)",
    )
    screened_code: str = setting(
        "",
        "the code shown to a participant screened out by the sound check (e.g. Prolific's "
        '"screened out" code); with `sound_check`, `serve` refuses to start without it or '
        "`screened_url`",
        default_text='`""` (`study init` writes `SCREENED-` and 8 hex digits of the study\'s own)',
        note='the screened-out code (Prolific: your "screened out" code)',
    )
    screened_url: str = setting(
        "",
        "where the screened-out page sends them; `{code}` is replaced by `screened_code`",
        kind="address",
        note=_PROLIFIC_URL,
    )
    require_prolific: bool = setting(
        False,
        "no enrolment without Prolific's `PROLIFIC_PID` in the link (a page says to start from "
        "Prolific)",
        note="true: no one enrols without Prolific's PROLIFIC_PID",
    )
    enrolments_per_minute: int = setting(
        5,
        "new participants one network address may enrol within any 60 s; the next one reads a "
        "page asking them to wait a minute (0: no limit). The addresses are kept for that "
        "minute only",
        low=0,
        high=100_000,
        note="enrolments one address may make a minute (0: no limit)",
    )
    ids_from_prolific: bool = setting(
        False,
        "a participant's id derived from their Prolific id and the study's name and seed instead "
        "of drawn at random: reruns of the study give the same people the same ids and orders "
        "(the demo sets it); anyone who knows the name and seed can link such ids to Prolific "
        "ids, so real studies leave it false",
        note="true: ids derived from Prolific's (reruns: the same orders)",
    )
    max_participants: int = setting(
        0,
        "enrolment closes, with a page saying so, once this many have rated a clip (an "
        "enrolment alone takes no place; 0: no limit); those already enrolled carry on, so a "
        "few more may finish",
        low=0,
        high=1_000_000,
        note="enrolment closes at this many (0: no limit)",
    )
    release_unrated_after_min: float = setting(
        30.0,
        "a participant who has rated nothing and was last seen longer ago than this many "
        "minutes no longer holds a balanced subset's slot (`clips_per_participant`)",
        low=1.0,
        high=10_080.0,
        init="30",
        note="who rated nothing for this long frees their slot",
    )
    break_every: int | None = setting(
        None,
        "a pause screen after every this many clips, ended by the participant (0: none); its "
        "time is recorded (`break_before_s`) and left out of every other time",
        kind="whole",
        low=0,
        high=10_000,
        default_text="about every 5 minutes of clips: round(300 / (mean clip length + 6 s))",
        init="14",
        commented=True,
        note="a pause screen every this many clips (default: about\n"
        "every 5 minutes of clips; 0: no breaks)",
    )
    max_video_reports: int = setting(
        2,
        'how often a participant may press "the video does not play" (each press records a '
        "report and skips that clip; then the button is gone)",
        low=0,
        high=100,
        note="'the video does not play' reports (each skips a clip)",
    )
    target_participants: int = setting(
        0,
        "participants the study aims for: the admin view shows complete pairs per piece against "
        "it (0: `max_participants`); it also shows the votes (ratings and participants given the "
        "clip) per piece and condition",
        low=0,
        high=1_000_000,
        note="the admin view's target (0: max_participants)",
    )
    dropped_after_min: float = setting(
        0.0,
        "the admin view counts a participant silent this long as dropped (0: twice the study's "
        "expected length, 2 min plus each clip's length and 6 s)",
        low=0.0,
        high=10_080.0,
        init="0",
        note="silent this long: dropped (0: twice the expected time)",
    )
    clips_per_participant: int = setting(
        0,
        "stimuli each participant sees (0: one of every cell); else a balanced subset, each "
        "piece at most once (a Latin square; below). Needs a clip of every piece in every cell",
        low=0,
        high=100_000,
        allowed_text="0 to the number of pieces",
        note="stimuli each participant sees (0: all); else a balanced\n"
        "subset, each piece at most once (a Latin square)",
    )
    languages: tuple[str, ...] = setting(
        LANGUAGES,
        "languages offered; chosen by the browser, switchable on every page",
        kind="custom",
        type_text="list of strings",
        default_text="`" + str(list(LANGUAGES)).replace("'", '"') + "`",
        allowed_text=f"some of {', '.join(f'`{code}`' for code in LANGUAGES)}, each once, not empty",
        note="chosen by the browser, switchable on every page",
    )
    #: Every text a participant reads, by language: the defaults with ``[survey.text.en]`` etc.
    texts: dict[str, dict[str, str]] = setting(
        doc="replace any survey text",
        key="text",
        kind="custom",
        default_factory=dict,
        type_text="tables `[survey.text.en]`, `[survey.text.ja]`",
        default_text="the built-in texts",
        allowed_text="keys of `texts/en.toml`",
        example='[survey.text.en]\nconsent_body = "..."',
        commented=True,
        note="any text of m2p_eval/study/texts/en.toml",
    )
    questions: tuple[Question, ...] = setting(
        (),
        'replaces the default "about you" questions',
        kind="custom",
        type_text="array of tables",
        default_text="`texts/questions.toml`",
        allowed_text="see below",
        example='[[survey.questions]]\nid = "handedness"\nlabel = "Which hand do you write with?"'
        '\noptions = ["left", "right"]',
        commented=True,
        note='an "about you" question (the paper\'s three if none)',
    )


def read_survey_settings(values: object, where: str, root: Path) -> SurveySettings:
    """The ``[survey]`` table read and checked; ``where`` names it in errors (file and table)."""
    survey = Table(values, where, root)
    return SurveySettings(
        **read_settings(
            SurveySettings,
            survey,
            {
                "practice_clips": lambda table: _practice_clips(table),
                "attention_checks": lambda table: _attention_checks(
                    table.values.get("attention_checks", []), where, root
                ),
                "languages": lambda table: table.choices("languages", LANGUAGES, LANGUAGES),
                "texts": lambda table: read_texts(table.values.get("text", {}), where),
                "questions": lambda table: (
                    parse_questions(table.values["questions"], where)
                    if "questions" in table.values
                    else default_questions()
                ),
            },
        )
    )


def _practice_clips(survey: Table) -> tuple[Path, ...]:
    practice = survey.values.get("practice_clips", [])
    if not isinstance(practice, list) or not all(isinstance(p, str) and p for p in practice):
        raise InputError(f"{survey.where} practice_clips must be a list of MP4 files.")
    return tuple(resolve(survey.root, p) for p in practice)


def _attention_checks(items: object, where: str, root: Path) -> tuple[AttentionCheck, ...]:
    if not isinstance(items, list):
        raise InputError(f"{where} attention_checks must be [[survey.attention_checks]] tables.")
    checks = []
    for index, item in enumerate(items, start=1):
        check = Table(item, f"{where} [[survey.attention_checks]] #{index}", root)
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
