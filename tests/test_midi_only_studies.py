"""Studies made from MIDI alone, end to end on the ASAP sample (real performances, no recorded
motion): ``study init --pieces N`` on the folder with the authors' network, ``render``, the
survey taken by simulated raters over HTTP, ``export``, ``analyze`` ending in a report. First the
generated clips alone (each piece against the midpoint), then two systems from the same MIDI
(the authors' network and a model trained on the virtual pianist), compared with each other."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study import read_manifest
from m2p_eval.survey.simulate import SimulatedParticipant
from tests.survey.browsers import serve

pytestmark = pytest.mark.slow

RATERS = 8


@pytest.fixture(scope="module")
def authors(tmp_path_factory, reference_dir):
    path = tmp_path_factory.mktemp("authors") / "authors.pt"
    argv = ["import-weights", str(reference_dir / "weights.npz"), "--scale"]
    assert main([*argv, str(reference_dir / "scale_factor.txt"), "-o", str(path)]) == 0
    return path


def _study(asap_dir, tmp_path, models: list[str], pieces: int, background):
    study = tmp_path / "study.toml"
    argv = ["study", "init", str(asap_dir), "-o", str(study), "--pieces", str(pieces)]
    argv += ["--clip-s", "1.5", "--background", str(background)]
    for model in models:
        argv += ["--model", model]
    assert main(argv) == 0
    text = study.read_text()
    for old, new in (
        ("sound_check = true", "sound_check = false"),
        ("generated_checks = 2", "generated_checks = 0"),
        ("practice_trials = 1", "practice_trials = 0"),
        ("min_watch_fraction = 1.0", "min_watch_fraction = 0.0"),  # for the simulated raters
        ("enrolments_per_minute = 5", "enrolments_per_minute = 0"),  # all from one address
    ):
        assert old in text
        text = text.replace(old, new)
    study.write_text(text)
    assert main(["render", str(study)]) == 0
    return study


def _take_and_analyse(study, rate_of, tmp_path) -> tuple[pd.DataFrame, str]:
    """The survey taken by RATERS simulated raters (``rate_of(row, rng)`` their answer to a
    stimulus), exported and analysed: (results, the report)."""
    rows = {r.stimulus_id: r for r in read_manifest(study.parent / "stimuli" / "manifest.csv")}
    with serve(study) as base:
        for k in range(RATERS):
            rng = np.random.default_rng(k)

            def rate(clip, _video, rng=rng):
                row = rows.get(clip)
                return 3 if row is None or row.kind != "stimulus" else rate_of(row, rng)

            SimulatedParticipant(base, rate, prolific_pid=f"sim-{k}").run()
    results = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(results)]) == 0
    assert main(["analyze", str(results), "-o", str(tmp_path / "analysis")]) == 0
    return pd.read_csv(results, comment="#"), (tmp_path / "analysis" / "report.md").read_text()


def test_generated_clips_alone_are_each_tested_against_the_midpoint(
    authors, asap_dir, reference_dir, tmp_path
):
    study = _study(asap_dir, tmp_path, [str(authors)], 4, reference_dir / "canvas.png")
    chosen = sorted(
        {
            r.piece
            for r in read_manifest(study.parent / "stimuli" / "manifest.csv")
            if r.kind == "stimulus"
        }
    )
    assert len(chosen) == 4
    human_like = chosen[0]  # the raters think this piece's clip was recorded, the others not

    def rate(row, rng):
        return int(
            np.clip(round((4.6 if row.piece == human_like else 1.6) + rng.normal(0, 0.4)), 1, 5)
        )

    results, report = _take_and_analyse(study, rate, tmp_path)
    assert len(results) == RATERS * 4 and set(results["condition"]) == {"generated"}
    table = pd.read_csv(tmp_path / "analysis" / "per_piece.csv", comment="#").set_index("piece")
    assert sorted(table.index) == chosen and (table["votes"] == RATERS).all()
    assert table.loc[human_like, "looked"] == "human" and table.loc[human_like, "significant"]
    others = table.drop(index=human_like)
    assert (others["looked"] == "generated").all() and others["significant"].all()
    assert "the ratings differ from the midpoint (3, can't tell) for 4 of 4 pieces" in report
    clips = pd.read_csv(tmp_path / "analysis" / "per_clip.csv", comment="#")
    assert len(clips) == 4 and set(clips["stimulus_id"]) == set(results["stimulus_id"])


def test_two_systems_from_the_same_midi_are_compared(
    authors, asap_dir, reference_dir, small_study_template, tmp_path
):
    retrained = small_study_template.parents[1] / "model.pt"  # the virtual pianist's, 30 fps
    models = [f"authors={authors}", f"retrained={retrained}"]
    study = _study(asap_dir, tmp_path, models, 3, reference_dir / "canvas.png")
    stimuli = [
        r for r in read_manifest(study.parent / "stimuli" / "manifest.csv") if r.kind == "stimulus"
    ]
    assert len(stimuli) == 3 * 2 and {r.condition for r in stimuli} == {"authors", "retrained"}

    def rate(row, rng):  # the raters find the retrained model's motion more human
        centre = 3.9 if row.condition == "retrained" else 2.1
        return int(np.clip(round(centre + rng.normal(0, 0.5)), 1, 5))

    results, report = _take_and_analyse(study, rate, tmp_path)
    assert len(results) == RATERS * 6
    pairs = pd.read_csv(tmp_path / "analysis" / "pairwise.csv", comment="#")
    assert set(zip(pairs["first"], pairs["second"], strict=True)) == {("authors", "retrained")}
    assert (pairs["n_pairs"] == RATERS).all() and (pairs["mean_difference"] < 0).all()
    assert pairs["significant"].all()
    assert "two-sided Wilcoxon signed-rank test compared the conditions" in report
