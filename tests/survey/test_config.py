"""The survey's settings in study.toml and the manifest it reads: defaults, overrides, errors."""

from __future__ import annotations

import pytest

from m2p_eval.cli import main
from m2p_eval.errors import InputError
from m2p_eval.survey.config import default_texts, read_survey_config
from tests.helpers import tiny_survey_study

PAPER_SCALE_JA = (
    "明らかに生成データ",
    "おそらく生成データ",
    "分からない",
    "おそらく実演奏データ",
    "明らかに実演奏データ",
)
PAPER_SCALE_EN = (
    "Clearly generated",
    "Probably generated",
    "Can't tell",
    "Probably human",
    "Clearly human",
)


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """A rendered-clip folder shared by the tests, each of which writes its own study file."""
    root = tmp_path_factory.mktemp("config")
    tiny_survey_study(root, pieces=2)
    return root


def _study(clips, survey: str):
    (clips / "study.toml").write_text(f'[study]\nname = "tiny"\nseed = 7\n\n[survey]\n{survey}\n')
    return clips / "study.toml"


def test_texts_exist_in_both_languages_with_the_papers_scale():
    texts = default_texts()
    assert set(texts["en"]) == set(texts["ja"])
    # the Japanese labels carry break hints (U+200B) between their words, nothing else
    shown = tuple(texts["ja"][f"rating_{k}"].replace("\u200b", "") for k in range(1, 6))
    assert shown == PAPER_SCALE_JA
    assert tuple(texts["en"][f"rating_{k}"] for k in range(1, 6)) == PAPER_SCALE_EN


def test_defaults_and_overrides(clips):
    config = read_survey_config(_study(clips, ""))
    assert (
        config.survey.replays,
        config.survey.separate_pieces,
        config.survey.practice_trials,
    ) == (0, True, 1)
    assert [q.question_id for q in config.survey.questions] == [
        "age_group",
        "instrument_experience",
        "piano_experience",
    ]
    assert config.n_trials == 5 and len(config.of_kind("trial")) == 4
    config = read_survey_config(
        _study(
            clips,
            (
                'replays = 1\npractice_trials = 0\n[survey.text.en]\nconsent_heading = "Welcome"\n'
                '[[survey.questions]]\nid = "headphones"\nlabel = { en = "Headphones?", ja = "ヘッドホン？" }\n'
                'options = [{ value = "yes", en = "Yes" }, { value = "no", en = "No" }]\n'
            ),
        )
    )
    assert (
        config.survey.texts["en"]["consent_heading"] == "Welcome"
        and config.survey.texts["ja"]["consent_heading"] != "Welcome"
    )
    assert [q.question_id for q in config.survey.questions] == [
        "headphones"
    ] and config.n_trials == 4


@pytest.mark.parametrize(
    ("survey", "message"),
    [
        ("replays = -1", "replays = -1; expected a whole number from 0 to 100"),
        ('separate_pieces = "yes"', "separate_pieces = 'yes'; expected true or false"),
        ('languages = ["en", "fr"]', "expected some of ['en', 'ja']"),
        ('[survey.text.en]\nconsent_titel = "x"', "unknown key(s) consent_titel"),
        (
            '[[survey.attention_checks]]\nfile = "stimuli/nothing.mp4"\nanswers = [1]',
            "is not a file",
        ),
        ('completion_url = "prolific.com"', "expected an http(s) address"),
        (
            '[[survey.questions]]\nid = "q"\noptions = ["only"]',
            "a choice needs at least two options",
        ),
        ('[[survey.questions]]\nid = "two words"\noptions = ["a", "b"]', "must be a unique name"),
    ],
)
def test_bad_settings_name_the_field(clips, survey, message):
    with pytest.raises(InputError, match=None) as error:
        read_survey_config(_study(clips, survey))
    assert message in str(error.value) and "study.toml" in str(error.value)


def test_attention_check_answers_must_be_ratings(clips):
    (clips / "check.mp4").write_bytes(b"x")
    with pytest.raises(InputError) as error:
        read_survey_config(
            _study(clips, '[[survey.attention_checks]]\nfile = "check.mp4"\nanswers = [0, 6]')
        )
    assert "expected a list of ratings 1 to 5" in str(error.value)


def test_one_piece_cannot_be_kept_apart(tmp_path):
    study = tiny_survey_study(tmp_path, pieces=1)
    with pytest.raises(InputError) as error:
        read_survey_config(study)
    assert "set it to false" in str(error.value)
    study.write_text(study.read_text() + "separate_pieces = false\n")
    assert len(read_survey_config(study).of_kind("trial")) == 2


def test_manifest_problems_are_named(tmp_path, capsys):
    study = tiny_survey_study(tmp_path, pieces=2)
    manifest = tmp_path / "stimuli" / "manifest.csv"
    text = manifest.read_text()
    first_clip = next(line for line in text.splitlines() if line and line[0] not in "#s").split(
        ","
    )[7]
    (tmp_path / "stimuli" / first_clip).write_bytes(b"changed")
    assert main(["serve", str(study), "--port", "1"]) == 2
    assert "does not match its sha256; render the study again" in capsys.readouterr().err
    (tmp_path / "stimuli" / first_clip).unlink()
    assert main(["serve", str(study), "--port", "1"]) == 2
    assert f"clip {first_clip} does not exist beside the manifest" in capsys.readouterr().err
    manifest.write_text(text.replace("condition", "kondition"))
    assert main(["serve", str(study), "--port", "1"]) == 2
    assert "lacks the column(s) condition" in capsys.readouterr().err
    manifest.unlink()
    assert main(["serve", str(study), "--port", "1"]) == 2
    err = capsys.readouterr().err
    assert "manifest.csv does not exist; render the study first" in err and "Traceback" not in err
    assert main(["serve", str(tmp_path / "none.toml")]) == 2
    assert "none.toml does not exist" in capsys.readouterr().err


def test_clips_hold_their_manifest_rows_and_the_study_holds_its_settings(clips):
    from m2p_eval.study import Workspace, read_manifest, read_study

    study_path = _study(clips, "replays = 2\nbreak_every = 3")
    config = read_survey_config(study_path)
    assert config.study == read_study(study_path) and config.survey.replays == 2
    assert config.break_every == 3 and config.study.name == "tiny"
    rows = {r.stimulus_id: r for r in read_manifest(Workspace.of(study_path).manifest())}
    trials = config.of_kind("trial")
    assert trials and all(clip.row == rows[clip.clip_id] for clip in trials)
    for clip in trials:  # what the survey reads of a clip is its row's, column by column
        row = rows[clip.clip_id]
        assert (clip.piece, clip.condition, clip.take, clip.sha256, clip.duration_s) == (
            row.piece,
            row.condition,
            row.take,
            row.sha256,
            row.duration_s,
        )
