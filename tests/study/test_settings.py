"""Each study setting declared once: the reader, ``study init``'s text and the tables of
``docs/formats.md`` agree with the settings dataclasses' fields, and fail when one lacks a key."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from m2p_eval.errors import InputError
from m2p_eval.study import read_study, study_text
from m2p_eval.study.schema import (
    PIECE_KEYS,
    RENDER_SETTINGS,
    STUDY_KEYS,
    SURVEY_KEYS,
    Study,
    StudyPiece,
    SurveySettings,
)
from m2p_eval.study.settings import (
    Table,
    keys,
    markdown_table,
    read_settings,
    setting,
    settings_of,
)
from m2p_eval.study.writer import screened_code

DOCS = Path(__file__).parents[2] / "docs" / "formats.md"
TABLES = {"[study]": Study, "[[pieces]]": StudyPiece, "[survey]": SurveySettings}
PIECE = {"id": "P1", "performer": "A", "take": "t1", "midi": "a.mid", "pose": "", "beats": ""}


def _docs_section(heading: str) -> str:
    text = DOCS.read_text(encoding="utf-8")
    start = text.index(f"### `{heading}`")
    end = text.find("\n### ", start + 1)
    return text[start : end if end > 0 else None]


@pytest.mark.parametrize("heading", TABLES)
def test_the_docs_table_is_the_declared_one(heading):
    declared = markdown_table(TABLES[heading])
    assert declared in _docs_section(heading), (
        f"docs/formats.md's {heading} table differs from the declarations; paste "
        f"m2p_eval.study.settings.markdown_table({TABLES[heading].__name__}) there:\n{declared}"
    )


@pytest.mark.parametrize("heading", TABLES)
def test_the_docs_table_lists_every_key_once(heading):
    """Independently of markdown_table: the first column of the section's first table."""
    table = _docs_section(heading).split("| Key |", 1)[1].split("\n\n", 1)[0]
    rows = re.findall(r"(?m)^\| `([a-z_]+)` \|", table)
    assert rows == list(keys(TABLES[heading]))


def test_the_key_lists_are_the_fields_in_order():
    assert (*RENDER_SETTINGS, "models", "design") == STUDY_KEYS
    # render hashes these in this order: a change here changes every clip's inputs_sha256
    assert RENDER_SETTINGS == (
        "name", "seed", "model", "background", "clip_s", "fps", "width", "height", "velocity",
        "soundfont", "loudness_lufs", "conditions", "hand_marks", "max_silence_s",
    )  # fmt: skip
    assert PIECE_KEYS == ("id", "performer", "take", "midi", "pose", "beats")
    assert SURVEY_KEYS[-3:] == ("languages", "text", "questions")
    assert len(SURVEY_KEYS) == len(dataclasses.fields(SurveySettings)) == 25


def _written_keys(text: str, table: str) -> set[str]:
    """Keys ``study init`` writes in a table (``study``, ``survey``, ``pieces``), set or as a
    commented example, with its sub-tables (``[study.models]``, ``# [survey.text.en]``)."""
    found, current = set(), None
    for line in text.split("\n"):
        bare = line.removeprefix("# ")
        header = re.match(r"\[\[?([a-z]+)(?:\.([a-z_]+))?[.\]]", bare)
        if header:
            current = header.groups()
            if current[0] == table and current[1]:
                found.add(current[1])
        elif (key := re.match(r"([a-z_]+) = ", bare)) and current == (table, None):
            found.add(key[1])
    return found


def test_study_init_writes_every_key(tmp_path):
    text = study_text("s", 0, "", [PIECE], conditions=("human", "beats"), models={"beats": "m.pt"})
    assert _written_keys(text, "study") == set(STUDY_KEYS)
    assert _written_keys(text, "survey") == set(SURVEY_KEYS)
    assert _written_keys(text, "pieces") == set(PIECE_KEYS)


def test_study_init_lacking_a_key_is_caught():
    """The check above fails on a template without ids_from_prolific (the old one)."""
    text = study_text("s", 0, "m.pt", [PIECE])
    without = "\n".join(line for line in text.split("\n") if "ids_from_prolific" not in line)
    assert set(SURVEY_KEYS) - _written_keys(without, "survey") == {"ids_from_prolific"}


def test_study_init_writes_the_defaults_but_three(tmp_path):
    (tmp_path / "a.mid").write_bytes(b"")
    path = tmp_path / "study.toml"
    path.write_text(study_text("s", 0, "m.pt", [PIECE]), encoding="utf-8")
    written = read_study(path).survey
    # the three values study init chooses for a new study (docs/formats.md says so): the
    # screened-out code is the study's own, from its name and seed
    expected = dataclasses.replace(
        read_study(_write(tmp_path / "empty.toml", "")).survey,
        generated_checks=2,
        sound_check=True,
        screened_code=screened_code("s", 0),
    )
    assert re.fullmatch(r"SCREENED-[0-9A-F]{8}", written.screened_code)
    assert screened_code("s", 1) != written.screened_code
    assert written == expected


def test_study_init_writes_the_values_it_is_given(tmp_path):
    # break_every is written commented out unless given: given, it is a setting
    values = {
        "min_watch_fraction": 0.0,
        "ids_from_prolific": True,
        "max_participants": 7,
        "break_every": 5,
    }
    texts = {"en": {"title": 'A "demo"'}, "ja": {"title": "デモ"}}
    path = _write(
        tmp_path / "s.toml", study_text("s", 0, "m.pt", [PIECE], survey=values, texts=texts)
    )
    survey = read_study(path).survey
    assert (
        survey.min_watch_fraction,
        survey.ids_from_prolific,
        survey.max_participants,
        survey.break_every,
    ) == (0.0, True, 7, 5)
    assert (survey.texts["en"]["title"], survey.texts["ja"]["title"]) == ('A "demo"', "デモ")


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


BOUNDED = [
    (table, each)
    for table, cls in (("study", Study), ("survey", SurveySettings))
    for _, each in settings_of(cls)
    if each.kind in ("whole", "number")
]


@pytest.mark.parametrize(("table", "each"), BOUNDED, ids=lambda v: getattr(v, "key", v))
def test_every_bound_is_read_and_refused_beyond(tmp_path, table, each):
    low, high = each.low, each.high
    for value in (low, high):
        text = f"[{table}]\n{each.key} = {int(value) if each.kind == 'whole' else float(value)}\n"
        study = read_study(_write(tmp_path / "study.toml", text))
        assert getattr(study if table == "study" else study.survey, _field(each.key)) == value
    path = _write(tmp_path / "study.toml", f"[{table}]\n{each.key} = {int(high) + 1}\n")
    with pytest.raises(InputError) as error:
        read_study(path)
    assert str(error.value).startswith(f"{path} [{table}] {each.key} = {int(high) + 1}; expected")
    assert str(error.value).count(".") >= 1 and "\n" not in str(error.value)


def _field(key: str) -> str:
    return {"text": "texts"}.get(key, key)


def test_a_value_out_of_range_is_one_sentence_naming_file_table_key(tmp_path):
    path = _write(tmp_path / "study.toml", "[survey]\nreplays = 101\n")
    with pytest.raises(InputError) as error:
        read_study(path)
    assert (
        str(error.value) == f"{path} [survey] replays = 101; expected a whole number from 0 to 100."
    )


def test_read_settings_refuses_unknown_keys_and_misdeclared_settings(tmp_path):
    @dataclasses.dataclass(frozen=True)
    class Example:
        count: int = setting(3, "how many", low=1, high=5)
        label: str = setting("x", "what it says")

    assert read_settings(Example, Table({"count": 5}, "f.toml [example]", tmp_path)) == {
        "count": 5,
        "label": "x",
    }
    with pytest.raises(InputError, match=r"f.toml \[example\] has the unknown key\(s\) size"):
        read_settings(Example, Table({"size": 5}, "f.toml [example]", tmp_path))
    with pytest.raises(ValueError, match="needs low and high"):
        setting(3, "how many")
    with pytest.raises(ValueError, match="documentation"):
        setting(3, low=0, high=1)


def test_study_init_refuses_values_of_no_setting():
    with pytest.raises(ValueError, match="SurveySettings has no setting"):
        study_text("s", 0, "m.pt", [PIECE], survey={"min_watch": 0.0})


def test_study_init_refuses_a_value_for_a_sub_table_it_writes_as_an_example():
    with pytest.raises(ValueError, match="questions cannot be given a value"):
        study_text("s", 0, "m.pt", [PIECE], survey={"questions": ()})
