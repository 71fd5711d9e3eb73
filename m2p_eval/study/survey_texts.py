"""The survey's words: its texts by language and its "about you" questions, with the study's
replacements (``[survey.text.<language>]``, ``[[survey.questions]]``) read and checked."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomllib

from m2p_eval.errors import InputError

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
#: The scale in one phrase, for methods texts and provenance lines.
RATING_SCALE = f"1 = {RATING_LABELS[1]} ... 5 = {RATING_LABELS[5]}"
#: Its two ends, likewise.
RATING_ENDS = f"1 = {RATING_LABELS[1]}, 5 = {RATING_LABELS[5]}"
#: The side-by-side designs' five answers, likewise.
SIDE_LABELS = {
    1: "left clearly",
    2: "left probably",
    3: "no preference",
    4: "right probably",
    5: "right clearly",
}


@dataclass(frozen=True)
class Question:
    """One "about you" question: a choice among ``options`` (value, labels by language) or text."""

    question_id: str
    label: dict[str, str]
    options: tuple[tuple[str, dict[str, str]], ...] = ()
    kind: str = "choice"
    required: bool = True


def design_texts(texts: dict[str, dict[str, str]], design: str) -> dict[str, dict[str, str]]:
    """A side-by-side design's texts: its ``<design>_question``, ``_consent_body`` and
    ``_instructions_body`` as ``question``, ``consent_body`` and ``instructions_body``, and
    ``side_1..5`` as the five ``rating_`` answers; a text the study replaced is kept."""
    defaults = default_texts()
    changed = {}
    for language, table in texts.items():
        table = dict(table)
        replaced = {
            "question": f"{design}_question",
            "consent_body": f"{design}_consent_body",
            "instructions_body": f"{design}_instructions_body",
            **{f"rating_{value}": f"side_{value}" for value in RATING_LABELS},
        }
        for key, source in replaced.items():
            if table[key] == defaults[language][key]:
                table[key] = table[source]
        changed[language] = table
    return changed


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


def read_texts(values: object, where: str) -> dict[str, dict[str, str]]:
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
