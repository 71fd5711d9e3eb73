"""The paper's experiments on a small virtual-pianist set: the orderings, the tables, the files."""

from __future__ import annotations

import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.data.takes import load_takes, read_takes
from m2p_eval.evaluation.runner import (
    ExperimentOptions,
    beat_experiment,
    latency_experiment,
    per_piece_table,
    performer_experiment,
    summary,
    to_markdown,
)
from m2p_eval.model.train import TrainConfig
from tests.helpers import small_virtual_pianist

OPTIONS = ExperimentOptions(
    train=TrainConfig(epochs=6, chunk_frames=90, batch_takes=4), quick=False, progress=False
)


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("vp")
    small_virtual_pianist(root, pieces=3, takes=(2, 3), bars=8)
    return root


@pytest.fixture(scope="module")
def loaded(small_data):
    return load_takes(read_takes(small_data), 30.0, progress=False)


@pytest.mark.slow
def test_beat_features_lower_the_error_as_in_the_paper(loaded):
    results = beat_experiment(
        loaded, ExperimentOptions(**{**OPTIONS.__dict__, "pieces": ("P01", "P02")})
    )
    assert list(results.columns[:4]) == ["experiment", "setting", "piece", "mae"]
    assert len(results) == 4 and set(results["setting"]) == {"with_beat", "without_beat"}
    table = summary(results).set_index("setting")
    assert table.loc["with_beat", "mae"] < table.loc["without_beat", "mae"]
    assert table.loc["with_beat", "paper_mae"] == 0.173


@pytest.mark.slow
def test_a_model_fits_its_own_performer_better_as_in_the_paper(loaded):
    results = performer_experiment(
        loaded, ExperimentOptions(**{**OPTIONS.__dict__, "pieces": ("P01",)})
    )
    assert len(results) == 4  # A and B each trained once, each tested on both
    table = summary(results).set_index("setting")
    assert table.loc["same_performer", "mae"] < table.loc["other_performer", "mae"]
    per_piece = per_piece_table(results)
    assert list(per_piece.columns) == ["piece", "trained_on", "same_performer", "other_performer"]
    assert (per_piece["same_performer"] < per_piece["other_performer"]).all()


def test_markdown_report_has_the_paper_beside_ours():
    results = pd.DataFrame(
        {
            "experiment": ["beat"] * 4,
            "setting": ["without_beat", "with_beat"] * 2,
            "piece": ["P01", "P01", "P02", "P02"],
            "mae": [0.2, 0.1, 0.4, 0.3],
        }
    )
    text = to_markdown(results, "Experiment: beat", {"seed": "0"})
    assert "| without_beat | 0.300 | 2 | 0.180 |" in text
    assert "| with_beat | 0.200 | 2 | 0.173 |" in text
    assert "| P02 | 0.400 | 0.300 |" in text


def test_experiment_command_writes_results(small_data, tmp_path, capsys):
    out = tmp_path / "beat"
    assert (
        main(
            [
                "experiment",
                "beat",
                str(small_data),
                "--quick",
                "--pieces",
                "P03",
                "--epochs",
                "1",
                "--tau",
                "10",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert (out / "results.csv").read_text().startswith("# made_by: m2p-eval")
    results = pd.read_csv(out / "results.csv", comment="#")
    assert (
        list(results["setting"]) == ["without_beat", "with_beat"]
        and list(results["piece"]) == ["P03"] * 2
    )
    report = (out / "results.md").read_text()
    assert "synthetic data" in report and "0.180" in report
    assert "with_beat" in capsys.readouterr().out
    assert main(["experiment", "beat", str(small_data), "--pieces", "P99"]) == 2


def test_latency_experiment_reports_mae_against_the_delay(loaded):
    options = ExperimentOptions(
        train=TrainConfig(epochs=1, chunk_frames=90), quick=True, progress=False
    )
    results = latency_experiment(loaded, options, taus=(5, 10))
    assert list(results["setting"]) == ["tau_5", "tau_10"]
    assert list(results["piece"]) == [
        "P02",
        "P02",
    ]  # quick: the last of the first two pieces held out
    assert list(results["delay_s"]) == [
        round(8 / 30, 3),
        round(13 / 30, 3),
    ]  # tau + 3 smoothing frames
    assert (results["mae"] > 0).all()
