"""``m2p_eval.analysis`` as a library: the function and the command write the same files, a
DataFrame analyses as its CSV does, and the docstrings' examples run (and can fail)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pandas as pd
import pytest

import m2p_eval.analysis
from m2p_eval.analysis import AnalysisSettings, Reading, analyze, example_ratings, write
from m2p_eval.cli import main
from m2p_eval.errors import InputError
from tests.analysis.test_analyze import paper_sized


def _files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.slow  # two analyses written with their figures
def test_the_command_and_the_function_write_the_same_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    frame = paper_sized(tmp_path / "results.csv", pieces=6)
    frame.loc[frame.participant_id == "P03", "rating"] = 3  # one participant flagged
    frame.to_csv(tmp_path / "results.csv", index=False)
    options = ["--equivalence-margin", "0.5", "--correction", "holm", "--note", "a note"]
    assert main(["analyze", "results.csv", "-o", "by_command", *options]) == 0
    printed = capsys.readouterr().out
    settings = AnalysisSettings(equivalence_margin=0.5, correction="holm", note="a note")
    result = analyze("results.csv", settings)
    write(result, "by_function")
    command, function = _files(tmp_path / "by_command"), _files(tmp_path / "by_function")
    assert sorted(command) == sorted(function) and len(command) >= 10
    for report in ("report.md", "report.html"):  # they name the command, its folder included
        assert b"-o by_command" in command[report] and b"-o by_function" in function[report]
        command[report] = command[report].replace(b"-o by_command", b"-o by_function")
    assert command == function  # every table, figure, report and results.json, byte for byte
    assert result.summary in printed and "1 participant(s) flagged" in printed


def test_a_dataframe_is_analysed_as_its_csv_is(tmp_path):
    frame = paper_sized(tmp_path / "results.csv")
    from_frame = analyze(frame, AnalysisSettings(power=True, simulations=200))
    from_file = analyze(tmp_path / "results.csv", AnalysisSettings(power=True, simulations=200))
    for name in ("per_piece.csv", "power.csv", "flags.csv"):
        pd.testing.assert_frame_equal(from_frame.tables[name], from_file.tables[name])
    assert from_frame.figures["figure"]["png"][:8] == b"\x89PNG\r\n\x1a\n"
    assert from_frame.provenance["input"].startswith("<DataFrame> (sha256 ")


def test_reading_options_reach_the_reader(tmp_path):
    frame = example_ratings().rename(columns={"participant_id": "subject"})
    frame["condition"] = frame["condition"].map({"human": "real", "generated": "model"})
    key = tmp_path / "pseudonyms.key"  # another tool's ratings: their raters get pseudonyms
    reading = Reading(
        columns={"participant_id": "subject"},
        condition_map={"real": "human", "model": "generated"},
        pseudonym_key=key,
    )
    assert analyze(frame, reading=reading).summary == analyze(example_ratings()).summary
    heard = []  # without the map: two systems, compared with each other, and the way to map
    only_columns = Reading(columns={"participant_id": "subject"}, pseudonym_key=key)
    unmapped = analyze(frame, reading=only_columns, progress=heard.append)
    assert unmapped.design == "conditions"
    assert any("--condition-map model=human" in line for line in heard)


def test_settings_are_checked_before_anything_is_read():
    with pytest.raises(InputError, match="--alpha 1.5"):
        analyze(example_ratings(), AnalysisSettings(alpha=1.5))
    with pytest.raises(InputError, match="--bars 'box'"):
        analyze(example_ratings(), AnalysisSettings(bars="box"))


def _analysis_modules():
    for info in pkgutil.iter_modules(m2p_eval.analysis.__path__):
        yield importlib.import_module(f"m2p_eval.analysis.{info.name}")


@pytest.mark.slow  # the Bradley-Terry example bootstraps 2,000 fits
def test_the_docstring_examples_run():
    """Every example in the analysis' docstrings, run as doctest runs them."""
    finder, runner = doctest.DocTestFinder(), doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    screening = importlib.import_module("m2p_eval.study.screening")  # the flags' rule
    modules = [m2p_eval.analysis, *_analysis_modules(), screening]
    tests = [t for module in modules for t in finder.find(module) if t.examples]
    assert len(tests) >= 15, [t.name for t in tests]
    for test in tests:
        runner.run(test)
    assert runner.summarize(verbose=False).failed == 0


def test_a_wrong_example_fails():
    """The doctest runner above can fail: a docstring whose example is wrong."""
    wrong = doctest.DocTestParser().get_doctest(
        ">>> analyze(example_ratings()).design\n'conditions'\n",
        {"analyze": analyze, "example_ratings": example_ratings},
        "wrong",
        None,
        0,
    )
    runner = doctest.DocTestRunner()
    runner.run(wrong, out=lambda _: None)
    assert runner.summarize(verbose=False).failed == 1


@pytest.mark.parametrize("page", ["README.md", "docs/analysis.md"])
def test_the_readmes_example_runs(page, tmp_path, monkeypatch):
    """The README's and the analysis page's example of m2p_eval.analysis.analyze, run as
    doctest runs it."""
    from pathlib import Path

    readme = (Path(__file__).parents[2] / page).read_text(encoding="utf-8")
    start = readme.index("**From Python**")
    example = readme[readme.index("```python\n", start) + 10 : readme.index("```\n", start + 10)]
    monkeypatch.chdir(tmp_path)
    test = doctest.DocTestParser().get_doctest(example, {}, "README", "README.md", 0)
    assert len(test.examples) >= 5
    runner = doctest.DocTestRunner()
    runner.run(test)
    assert runner.summarize(verbose=False).failed == 0
    assert (tmp_path / "my_analysis" / "per_piece.csv").is_file()
