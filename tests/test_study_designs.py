"""The rating and preference designs from end to end: ``study init`` (three conditions: the
recorded motion, a model with beats, a model without), ``render``, ``serve``, a Chromium
participant who completes the survey (each clip played to its end), simulated raters over HTTP,
``export`` and ``analyze`` with that design's tables, figure and report. Balanced subsets too:
each participant sees two of the cells, each piece once. The appropriateness design's run from
end to end is the demo's (``tests/demo/test_demo.py``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from m2p_eval.cli import main
from m2p_eval.study import read_manifest
from m2p_eval.survey.simulate import SimulatedParticipant
from tests.conftest import small_study_copy
from tests.survey.browsers import DOCS, check_fits, open_page, serve, update_docs

pytestmark = pytest.mark.slow

CLIP_S = 1.5
#: What the simulated raters were built to prefer: higher is more human-like / fits better.
RANK = {"human": 2, "beats": 1, "nobeats": 0}


@pytest.fixture(scope="module")
def data(tmp_path_factory, small_study_template):
    """The small data set, its trained model (with beats) and a model without the beat branch."""
    import torch

    from m2p_eval.model.checkpoint import Checkpoint
    from m2p_eval.model.network import MIDI2Pose

    root = small_study_copy(small_study_template, tmp_path_factory.mktemp("designs")).parents[1]
    trained = Checkpoint.load(root / "model.pt")
    torch.manual_seed(5)
    without = MIDI2Pose(dataclasses.replace(trained.config, use_beats=False)).eval()
    Checkpoint(without, trained.normalization).save(root / "nobeats.pt")
    return root


def _study(data, design: str, tmp_path):
    study = tmp_path / design / "study.toml"
    models = ["--model", f"beats={data / 'model.pt'}", "--model", f"nobeats={data / 'nobeats.pt'}"]
    argv = ["study", "init", str(data), "-o", str(study), "--clip-s", str(CLIP_S)]
    assert main([*argv, *models, "--design", design, "--name", f"designs-{design}"]) == 0
    text = study.read_text()
    for old, new in (
        ("sound_check = true", "sound_check = false"),
        ("generated_checks = 2", "generated_checks = 0"),
        ("min_watch_fraction = 1.0", "min_watch_fraction = 0.0"),  # for the simulated raters
        ("clips_per_participant = 0", "clips_per_participant = 2"),
        ("enrolments_per_minute = 5", "enrolments_per_minute = 0"),  # all from one address
    ):
        assert old in text
        text = text.replace(old, new)
    study.write_text(text)
    assert main(["render", str(study)]) == 0
    return study


def _rater(rows: dict, design: str, seed: int):
    """A simulated rater who prefers what RANK says, with some noise."""
    rng = np.random.default_rng(seed)

    def rate(clip: str, _video) -> int:
        row = rows.get(clip)
        if row is None or row.kind != "stimulus":
            return 3
        noise = rng.normal(0, 0.6)
        if design == "rating":
            return int(np.clip(round(2 + RANK[row.condition] + noise), 1, 5))
        lead = RANK[row.condition] - RANK[row.right_condition] + noise  # preference
        return 1 if lead > 1 else 2 if lead > 0.3 else 3 if lead > -0.3 else 4 if lead > -1 else 5

    return rate


def _chromium_participant(base: str, design: str, tmp_path) -> dict:
    """Consent to completion code in Chromium, every clip played to its end; the trial page
    shot at laptop and phone size (docs/screenshots/designs/ with make screenshots)."""
    answered = {}
    with open_page("chromium", "laptop") as page:
        page.goto(f"{base}/?lang=en&PROLIFIC_PID=chromium-{design}")
        page.click("#agree")
        page.submit("#consent-continue", "/about")
        for index, question in enumerate(
            ("age_group", "instrument_experience", "piano_experience")
        ):
            page.select(f"#q-{question}", index + 1)
        page.submit("#about-continue", "/instructions")
        page.submit("#start", "/trial")
        page.wait("return document.getElementById('clip').readyState >= 2")
        names = []
        for size in ("laptop", "phone"):
            from tests.survey.browsers import SIZES

            page.resize(*SIZES[size])
            page.wait("return document.getElementById('frame').getBoundingClientRect().width > 0")
            check_fits(page, size) if design == "rating" else None
            names.append(f"{design}-{size}.png")
            page.screenshot(tmp_path / names[-1])
        update_docs(tmp_path, names, DOCS / "designs")
        page.resize(*SIZES["laptop"])
        expected = {
            "rating": "Was this motion recorded from a pianist, or generated?",
            "preference": "Which of the two motions looks more like a real pianist's?",
        }[design]
        assert page.text("#rating legend") == expected
        while page.js("return location.pathname") == "/trial":
            trial = page.trial()
            assert page.disabled(".answer[data-rating='1']")  # until the clip has ended
            page.click("#play")
            page.wait("return !document.querySelector(\".answer[data-rating='1']\").disabled", 20)
            assert page.js("return document.getElementById('clip').ended")
            page.click(".answer[data-rating='2']")
            page.wait_next(trial["position"])
            answered[trial["clip"]] = 2
        assert page.js("return location.pathname") == "/done"
        assert page.text("#completion-code").startswith("M2P-")
    return answered


# appropriateness is demo --design appropriateness's (tests/demo/test_demo.py: study made, rendered,
# taken over HTTP, exported, analysed), its page's question test_designs.py's
@pytest.mark.parametrize("design", ["rating", "preference"])
def test_a_design_from_study_init_to_its_report(data, design, tmp_path):
    study = _study(data, design, tmp_path)
    manifest = read_manifest(study.parent / "stimuli" / "manifest.csv")
    stimuli = {r.stimulus_id: r for r in manifest if r.kind == "stimulus"}
    pairs = 1 if design == "rating" else 2  # side by side: each pair in both arrangements
    assert len(stimuli) == 2 * 3 * pairs  # 2 pieces x 3 conditions (or pairs of them)
    assert {r.condition for r in stimuli.values()} == set(RANK)
    with serve(study) as base:
        answered = _chromium_participant(base, design, tmp_path)
        for k in range(11):
            SimulatedParticipant(base, _rater(stimuli, design, k), prolific_pid=f"sim-{k}").run()
    results = tmp_path / "results.csv"
    assert main(["export", str(study), "-o", str(results)]) == 0
    table = pd.read_csv(results, comment="#", keep_default_na=False)
    mine = table[table["prolific_pid"] == f"chromium-{design}"]
    assert dict(zip(mine["stimulus_id"], mine["rating"], strict=True)) == {
        clip: rating for clip, rating in answered.items() if clip in stimuli
    }
    assert len(mine) == 2 and mine["piece"].nunique() == 2  # a balanced subset: each piece once
    out = tmp_path / "analysis"
    assert main(["analyze", str(results), "-o", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert (out / "figure.png").stat().st_size > 10_000 and (out / "results.json").exists()
    votes = pd.read_csv(out / "votes.csv", comment="#")
    assert votes.drop(columns="piece").to_numpy().sum() == 12 * 2
    if design == "rating":  # each piece once a participant: unpaired, between participants
        assert "Kruskal-Wallis" in report and "rank-sum" in report
        omnibus = pd.read_csv(out / "kruskal.csv", comment="#")
        assert len(omnibus) == 2 and omnibus["n_ratings"].sum() == 24
    else:
        strengths = pd.read_csv(out / "strengths.csv", comment="#")
        best = strengths.sort_values("strength", ascending=False)["condition"].tolist()
        assert best == ["human", "beats", "nobeats"]  # what the raters were built to prefer
        assert "Bradley-Terry" in report
