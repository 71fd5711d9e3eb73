"""One declaration for every setting of a study file: its key, default, bounds and documentation.

A settings dataclass (``[study]``'s :class:`~m2p_eval.study.schema.Study`, ``[survey]``'s
:class:`~m2p_eval.study.survey_settings.SurveySettings`, ``[[pieces]]``' ``StudyPiece``) declares each key
once, as a field made by :func:`setting`. Everything else comes from those fields: the keys a
table may hold (:func:`keys`), the checked reading of a value (:func:`read_settings`, through
:class:`Table`), the lines ``study init`` writes (:func:`template_lines`) and the table of
``docs/formats.md`` (:func:`markdown_table`, which a test compares with the file).

Kinds of value: ``whole`` (an integer from ``low`` to ``high``), ``number`` (a finite number from
``low`` to ``high``), ``flag`` (true or false), ``text`` (a string), ``address`` (empty or an
http(s) address), ``path`` (relative to the study file's folder; empty: none) and ``custom`` (read
by the schema's own code, documented by ``type_text`` and ``allowed_text``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass
from os import PathLike
from pathlib import Path
from typing import Any

from m2p_eval.errors import InputError

#: The column at which ``study init`` starts a setting's comment.
COMMENT_COLUMN = 31
_TYPE_TEXT = {
    "whole": "integer",
    "number": "number",
    "flag": "boolean",
    "text": "string",
    "address": "string",
    "path": "path",
}

_ALLOWED_TEXT = {
    "flag": "true/false",
    "text": "any",
    "address": "starts with `http://` or `https://`",
    "path": "an existing file",
}


@dataclass(frozen=True)
class Setting:
    """What a settings field declares about its key (see :func:`setting`)."""

    key: str
    doc: str
    kind: str
    default: Any
    low: float | None = None
    high: float | None = None
    type_text: str = ""
    default_text: str = ""
    allowed_text: str = ""
    #: ``study init``: the value it writes (TOML text; empty: the default), its comment (lines
    #: after the first continue under it) and, for a table, a commented example instead.
    init: str = ""
    note: str = ""
    example: str = ""
    commented: bool = False

    @property
    def type_name(self) -> str:
        """The value's type in words (the docs' Type column)."""
        return self.type_text or _TYPE_TEXT[self.kind]

    @property
    def allowed(self) -> str:
        """The values accepted, in words (the docs' Allowed column)."""
        if self.allowed_text:
            return self.allowed_text
        if self.kind in ("whole", "number"):
            return f"{_plain(self.low)} to {_plain(self.high)}"
        return _ALLOWED_TEXT[self.kind]

    @property
    def default_shown(self) -> str:
        """The default in words (the docs' Default column)."""
        if self.default_text:
            return self.default_text
        if self.default is None:
            return "none"
        quoted = self.kind in ("text", "address")
        return f"`{toml_value(self.default)}`" if quoted else toml_value(self.default)


def setting(
    default: Any = MISSING,
    doc: str = "",
    *,
    kind: str = "",
    low: float | None = None,
    high: float | None = None,
    key: str = "",
    default_factory: Callable[[], Any] | Any = MISSING,
    **more: Any,
) -> Any:
    """A settings field: its default, one line of documentation and how its key is read.

    ``kind`` follows from the default's type where not given (int: whole, float: number, bool:
    flag, str: text); ``low`` and ``high`` bound a whole or number; ``key`` is the study file's
    name of it (default: the field's). ``more``: :class:`Setting`'s texts for the docs and for
    ``study init`` (``init``, ``note``, ``example``, ``commented``).
    """
    if default is MISSING and default_factory is MISSING:  # a required key (read by its schema)
        return dataclasses.field(metadata={"setting": _declared(key, doc, kind, low, high, more)})
    value = default_factory() if default is MISSING else default
    if not kind:
        kind = {bool: "flag", int: "whole", float: "number", str: "text"}[type(value)]
    if kind in ("whole", "number") and (low is None or high is None):
        raise ValueError(f"the setting {key or doc!r} is a {kind} and needs low and high bounds")
    declared = _declared(key, doc, kind, low, high, more)
    if default is MISSING:
        return dataclasses.field(default_factory=default_factory, metadata={"setting": declared})
    return dataclasses.field(default=default, metadata={"setting": declared})


def _declared(key: str, doc: str, kind: str, low: Any, high: Any, more: dict) -> dict:
    if not doc:
        raise ValueError(f"the setting {key!r} needs its one line of documentation")
    return {"key": key, "doc": doc, "kind": kind, "low": low, "high": high, **more}


def settings_of(cls: type) -> tuple[tuple[str, Setting], ...]:
    """Each setting field of a settings dataclass, in declaration order: (field name, setting)."""
    found = []
    for each in dataclasses.fields(cls):
        declared = each.metadata.get("setting")
        if declared is None:
            continue
        if each.default is not MISSING:
            default = each.default
        elif each.default_factory is not MISSING:
            default = each.default_factory()
        else:
            default = None  # required: its schema reads it
        found.append(
            (
                each.name,
                Setting(**{**declared, "key": declared["key"] or each.name}, default=default),
            )
        )
    return tuple(found)


def keys(cls: type) -> tuple[str, ...]:
    """The study file's keys of a settings dataclass's table, in declaration order."""
    return tuple(each.key for _, each in settings_of(cls))


def _plain(number: float | None) -> str:
    """A bound as the docs write it: 100, 0.5, 1000000 (never 1e+06)."""
    if number is None:
        return ""
    return str(int(number)) if float(number).is_integer() else f"{number:g}"


def toml_value(value: Any) -> str:
    """A value as TOML text: true/false, 2, 1.0, "text", ["en", "ja"]."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


class Table:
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

    def address(self, key: str) -> str:
        """Empty, or an http(s) address."""
        url = self.text(key)
        if url and not url.startswith(("https://", "http://")):
            raise self.fail(key, "an http(s) address")
        return url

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


def read_setting(table: Table, each: Setting) -> Any:
    """One setting's value from its table: the default where the key is absent, else checked."""
    if each.key not in table.values:
        return each.default
    if each.kind == "whole":
        return table.whole(each.key, each.default, int(each.low), int(each.high))  # type: ignore[arg-type]
    if each.kind == "number":
        return table.number(each.key, each.default, each.low, each.high)  # type: ignore[arg-type]
    if each.kind == "flag":
        return table.flag(each.key, each.default)
    if each.kind == "address":
        return table.address(each.key)
    if each.kind == "path":
        return table.path(each.key)
    if each.kind == "text":
        return table.text(each.key, each.default)
    raise ValueError(f"the setting {each.key} is read by its schema's own code ({each.kind})")


def read_settings(
    cls: type, table: Table, own: Mapping[str, Callable[[Table], Any]] | None = None
) -> dict[str, Any]:
    """Every setting of ``cls`` from ``table``, by field name, after refusing unknown keys.

    ``own``: a reader for each setting the schema reads itself (by field name; every ``custom``
    setting needs one).
    """
    own = dict(own or {})
    table.refuse_unknown(keys(cls))
    values = {}
    for name, each in settings_of(cls):
        reader = own.pop(name, None)
        values[name] = reader(table) if reader else read_setting(table, each)
    if own:
        raise ValueError(f"readers for settings {cls.__name__} does not have: {sorted(own)}")
    return values


def markdown_table(cls: type) -> str:
    """The docs' table of a settings dataclass: key, type, default, allowed values, meaning."""
    lines = ["| Key | Type | Default | Allowed | Meaning |", "|---|---|---|---|---|"]
    for _, each in settings_of(cls):
        cells = (f"`{each.key}`", each.type_name, each.default_shown, each.allowed, each.doc)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _commented(line: str, each: Setting) -> str:
    return f"# {line}" if each.commented else line


def _with_comment(assignment: str, comment: str) -> str:
    return f"{assignment:<{COMMENT_COLUMN - 1}} # {comment}"


def template_lines(cls: type, values: Mapping[str, Any] | None = None) -> list[str]:
    """``study init``'s lines for a settings dataclass: each key with its value and comment (a
    value of ``values``, by field name, replacing the written one), then the commented
    examples of its sub-tables."""
    values = values or {}
    unknown = sorted(set(values) - {name for name, _ in settings_of(cls)})
    if unknown:
        raise ValueError(f"{cls.__name__} has no setting(s) {', '.join(unknown)}")
    only_examples = sorted(
        name for name, each in settings_of(cls) if each.example and name in values
    )
    if only_examples:  # a sub-table: written as a commented example, never from a value
        raise ValueError(f"{cls.__name__}: {', '.join(only_examples)} cannot be given a value here")
    plain, examples = [], []
    for name, each in settings_of(cls):
        if each.example:
            first, *rest = each.example.split("\n")
            lines = [_commented(first, each), *(_commented(line, each) for line in rest)]
        elif name in values:  # a value given is written as a setting, never commented out
            lines = [f"{each.key} = {toml_value(values[name])}"]
        else:
            written = each.init or toml_value(each.default)
            lines = [_commented(f"{each.key} = {written}", each)]
        first_note, *more_notes = each.note.split("\n")
        lines[0] = _with_comment(lines[0], first_note) if first_note else lines[0]
        lines[1:1] = [_with_comment("#", note) for note in more_notes]
        (examples if each.example else plain).extend(lines)
    return plain + examples
