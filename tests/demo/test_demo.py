"""`m2p-eval demo --quick` end to end, checked as a user would look at it: the clips play,
results.csv has a row per simulated rater and clip, the analysis agrees with results.csv."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from m2p_eval.analysis.signed_rank import signed_rank
from m2p_eval.cli import main
from m2p_eval.demo.raters import EnergyCache, MotionRater, motion_energy
from m2p_eval.demo.run import QUICK, run_demo
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.stimuli.encode import probe
from m2p_eval.study import read_manifest, read_study

pytestmark = pytest.mark.slow  # the whole module: make test-quick leaves it out

PARTICIPANTS = 6


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "demo"
    assert main(["demo", "--out", str(out), "--quick", "--participants", str(PARTICIPANTS)]) == 0
    return out


def test_the_clips_exist_and_play(demo):
    every = read_manifest(demo / "stimuli" / "manifest.csv")
    rows = [r for r in every if r.kind == "stimulus"]
    assert len(rows) == 8 and {r.condition for r in rows} == {"human", "generated"}
    assert [r.kind for r in every if r.kind != "stimulus"] == [
        "practice"
    ]  # no checks: the raters cannot read
    for row in every:
        info = probe(demo / "stimuli" / row.file)
        assert (info["video_codec"], info["audio_codec"]) == ("h264", "aac")
        assert info["n_frames"] == 180 and row.duration_s == pytest.approx(6.0)  # --quick: 6 s
    assert (demo / "stimuli" / "index.html").exists()


def test_results_have_a_row_per_simulated_rater_and_clip(demo):
    results = pd.read_csv(demo / "results.csv", comment="#")
    rows = [r for r in read_manifest(demo / "stimuli" / "manifest.csv") if r.kind == "stimulus"]
    assert len(results) == PARTICIPANTS * len(rows)
    assert results.groupby("participant_id").stimulus_id.nunique().eq(len(rows)).all()
    assert set(results.prolific_pid) == {
        f"simulated-rater-{k + 1:02d}" for k in range(PARTICIPANTS)
    }
    head = (demo / "results.csv").read_text().splitlines()[:5]
    assert any("simulated raters" in line for line in head)
    assert (results.completed == "yes").all()


def test_the_analysis_agrees_with_the_results(demo):
    results = pd.read_csv(demo / "results.csv", comment="#")
    table = pd.read_csv(demo / "analysis" / "per_piece.csv", comment="#")
    wide = results.pivot_table(
        index=["piece", "participant_id"], columns="condition", values="rating"
    )
    assert sorted(table.piece) == sorted(results.piece.unique())
    for row in table.itertuples():
        pairs = wide.loc[row.piece]
        assert row.n_pairs == PARTICIPANTS
        assert row.mean_human == pytest.approx(pairs.human.mean())
        assert row.mean_generated == pytest.approx(pairs.generated.mean())
        assert row.p_value == pytest.approx(
            signed_rank((pairs.human - pairs.generated).to_numpy()).p_value
        )
    assert (demo / "analysis" / "figure.png").read_bytes()[:4] == b"\x89PNG"
    report = (demo / "analysis" / "report.md").read_text()
    assert "simulated raters" in report and "no significant difference for" in report.lower()
    assert "simulated raters" in (demo / "README.md").read_text()


def test_the_mixed_model_runs_on_the_demos_results(demo):
    """The demo's raters answer from the motion energy, and the model moves less than the
    recording: the demo's mixed model finds the generated clips rated lower, with an interval."""
    table = pd.read_csv(demo / "analysis" / "mixed_model.csv", comment="#").set_index("parameter")
    assert table.loc["generated vs human", "ci_high"] < 0
    report = (demo / "analysis" / "report.md").read_text()
    assert "ordinal mixed model" in report and "--mixed-model --mixed-draws 200" in report


def test_the_measures_rank_with_the_demos_ratings(demo):
    """The demo's raters answer from the picture's motion: the clips' motion energy ranks with
    their mean ratings. A recorded clip's energy is that of its excerpt of the pose file."""
    from m2p_eval.evaluation.field_measures import energy_per_joint
    from m2p_eval.pose.pose_file import read_pose_csv
    from m2p_eval.study import read_study

    table = pd.read_csv(demo / "analysis" / "measure_correlations.csv", comment="#")
    energy = table[(table.level == "clip") & (table.measure == "motion_energy")].iloc[0]
    assert energy["tau"] > 0.3 and energy["ci_low"] > 0 and energy["n"] == 8
    clips = pd.read_csv(demo / "analysis" / "measures.csv", comment="#")
    rows = {r.stimulus_id: r for r in read_manifest(demo / "stimuli" / "manifest.csv")}
    study = read_study(demo / "study.toml")
    pieces = {p.piece_id: p for p in study.pieces}
    human = clips[clips.condition == "human"].iloc[0]
    row = rows[human.stimulus_id]
    start = round(row.start_s * study.fps)
    poses = read_pose_csv(pieces[row.piece].pose, study.fps).xy
    excerpt = poses[start : start + round(row.duration_s * study.fps)]
    assert human.motion_energy == pytest.approx(energy_per_joint(excerpt, study.fps).mean())
    assert "Objective measures against the ratings" in (demo / "analysis" / "report.md").read_text()


def test_a_simulated_rater_answers_from_the_clip_not_its_condition(demo):
    rows = read_manifest(demo / "stimuli" / "manifest.csv")
    clips = {r.stimulus_id: (demo / "stimuli" / r.file).read_bytes() for r in rows}
    energies = {clip: motion_energy(data) for clip, data in clips.items()}
    reference = float(np.exp(np.mean(np.log(list(energies.values())))))
    rater = MotionRater(0, reference, EnergyCache(), noise_sd=0.0, bias_sd=0.0)
    still = min(energies, key=energies.get)
    moving = max(energies, key=energies.get)
    assert rater(still, clips[still]) < rater(moving, clips[moving])
    # the same clip under another id (as a practice trial) gets the same answer without noise
    assert rater(still, clips[still]) == rater("ffffffffffff", clips[still])


def test_the_demo_is_reproducible_from_its_own_files(demo, tmp_path, capsys):
    """The demo's one run, checked step by step: training again with its seed gives the same
    weights, rendering its study again keeps every clip, analysing its ratings again gives the
    same table (each stage's own determinism tests cover the rest)."""
    import torch

    argv = ["train", str(demo / "data"), "-o", str(tmp_path / "model.pt"), "--epochs", "2"]
    assert main(argv) == 0
    first, again = (
        torch.load(p, weights_only=True) for p in (demo / "model.pt", tmp_path / "model.pt")
    )
    assert all(
        torch.equal(first["state_dict"][k], again["state_dict"][k]) for k in first["state_dict"]
    )
    assert first["history"] == again["history"] and first["config"] == again["config"]
    capsys.readouterr()
    assert main(["render", str(demo / "study.toml")]) == 0
    assert "0 clips rendered, 9 unchanged and kept" in capsys.readouterr().out
    analysis = tmp_path / "analysis"
    assert (
        main(
            [
                "analyze",
                str(demo / "results.csv"),
                "-o",
                str(analysis),
                "--equivalence-margin",
                "0.5",
            ]
        )
        == 0
    )
    table = [
        pd.read_csv(folder / "per_piece.csv", comment="#")
        for folder in (demo / "analysis", analysis)
    ]
    pd.testing.assert_frame_equal(*table)


def test_the_appropriateness_demo_recovers_what_its_raters_hear(tmp_path):
    """``demo --design appropriateness`` (three conditions): side-by-side clips, raters who
    prefer the half whose motion follows the onsets they hear, and the analysis finds the
    recorded motion (made for this music) preferred to the same motion made for other music.
    Its models are trained with the lively objective (``--objective``); its study is one
    performer's two pieces in 2 s clips (the library's ``size``: rendering --quick's 6 s clips
    of both performers took most of its time), rated by 6 raters."""
    out = tmp_path / "appropriateness"
    size = dataclasses.replace(QUICK, clip_s=2.0, performers=1)
    kept = {"participants": 6, "objective": "lively", "design": "appropriateness"}
    assert run_demo(out, quick=True, size=size, **kept) == 0
    for name in ("model.pt", "model_no_beats.pt"):
        trained = Checkpoint.load(out / name).history["train_config"]
        assert trained["objective"] == "lively" and trained["speed_weight"] > 0
    assert "objective lively" in (out / "README.md").read_text()
    rows = [r for r in read_manifest(out / "stimuli" / "manifest.csv") if r.kind == "stimulus"]
    assert len(rows) == 2 * 3 * 2  # pieces x conditions x both arrangements
    assert {r.condition for r in rows} == {"human", "beats", "no-beats"}
    assert all(r.right_condition == r.condition and r.matched_side for r in rows)
    info = probe(out / "stimuli" / rows[0].file)
    assert info["width"] == 2 * 720 + 8
    # the survey sizes the video's box by the study's clip size: the rendered clip's
    study = read_study(out / "study.toml")
    assert study.clip_size_px == (info["width"], info["height"])
    results = pd.read_csv(out / "results.csv", comment="#", keep_default_na=False)
    assert len(results) == 6 * 6 and set(results["matched_side"]) == {"left", "right"}
    table = pd.read_csv(out / "analysis" / "appropriateness.csv", comment="#")
    human = table.set_index("condition").loc["human"]
    # the recorded motion follows its music (6 raters: the bootstrap interval is wide)
    assert human["mas"] > 0.4 and human["matched_wins"] > 2 * human["mismatched_wins"]
    assert "simulated raters" in (out / "analysis" / "report.md").read_text()
    assert "whose motion follows the note onsets" in (out / "README.md").read_text()
