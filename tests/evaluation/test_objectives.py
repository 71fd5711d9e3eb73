"""``m2p-eval experiment objective``: the objectives compared, the goal checked, the files."""

from __future__ import annotations

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.evaluation.objectives import goal_failures
from m2p_eval.provenance import read_header
from tests.helpers import small_virtual_pianist

PAPER = pd.Series({"mae": 0.10, "fgd": 1.5, "alignment_gap": 0.10})


def row(**changes) -> pd.Series:
    values = {
        "mae": 0.105,
        "speed_head": 1.0,
        "speed_r_wrist": 0.9,
        "speed_l_wrist": 1.1,
        "energy_ratio": 0.95,
        "fgd": 1.2,
        "alignment_gap": 0.05,
    }
    return pd.Series({**values, **changes})


@pytest.mark.parametrize(
    ("changes", "missed"),
    [
        ({}, None),
        ({"speed_head": 0.79}, "head speed ratio 0.79"),
        ({"speed_l_wrist": 1.26}, "l_wrist speed ratio 1.26"),
        ({"energy_ratio": 1.21}, "energy ratio 1.21"),
        ({"fgd": 1.5}, "FGD 1.500 (paper 1.500)"),
        ({"alignment_gap": 0.11}, "alignment gap 0.110 (paper 0.100)"),
        ({"mae": 0.111}, "MAE 1.11 x the paper's"),
    ],
)
def test_each_point_of_the_goal_is_checked(changes, missed):
    failures = goal_failures(row(**changes), PAPER)
    assert failures == ([] if missed is None else [missed])


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    return small_virtual_pianist(tmp_path_factory.mktemp("vp"), pieces=2, bars=6)


@pytest.mark.slow  # trains two models and runs them online
def test_the_command_compares_the_objectives_and_writes_them(small_data, tmp_path, capsys):
    out = tmp_path / "objective"
    argv = ["experiment", "objective", str(small_data), "--quick", "--epochs", "2"]
    assert main([*argv, "--tau", "10", "--objectives", "lively", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| recorded |" in printed and "| lively |" in printed and "lively: m" in printed
    table = pd.read_csv(out / "objective.csv", comment="#")
    assert list(table["objective"]) == ["recorded", "paper", "lively"]
    paper, lively = table.iloc[1], table.iloc[2]
    assert paper["mae_vs_paper"] == 1.0 and paper["velocity_weight"] == 0.0
    assert lively["velocity_weight"] > 0 and lively["speed_weight"] > 0
    assert lively["mae_vs_paper"] == pytest.approx(lively["mae"] / paper["mae"], rel=1e-5)
    # both trained models generate the same motion online, note by note, as offline
    assert (table["online_max_difference"].iloc[1:] < 1e-4).all()
    assert lively["meets_goal"] == (goal_failures(lively, paper) == [])
    header = read_header(out / "objective.csv")
    assert header["held_out_pieces"] == "P02" and "0.8-1.25" in header["goal"]
    assert "synthetic" in header["data_note"]
    assert (out / "objective.md").read_text().startswith("# Experiment: objective")


def test_bad_choices_are_one_sentence(small_data, capsys):
    argv = ["experiment", "objective", str(small_data), "--quick"]
    assert main([*argv, "--objectives", "paper,wild"]) == 2
    assert "expected names among paper, velocity, lively" in capsys.readouterr().err
    assert main([*argv, "--pieces", "P01,P02"]) == 2
    assert "holds out every piece" in capsys.readouterr().err
    assert main([*argv, "--velocity-weight", "-1"]) == 2
    assert "--velocity-weight must be 0 or more" in capsys.readouterr().err
