"""The demo: a whole perception study on the built-in virtual pianist, rated by simulated raters.

Each step calls the library function behind the command a user would type (``synth-data``,
``train``, ``study init`` with the demo's ``[survey]`` values, ``render``, ``export``, ``analyze``),
and the survey runs under its production server on
localhost, taken over HTTP by :class:`~m2p_eval.survey.simulate.SimulatedParticipant` with
:class:`~m2p_eval.demo.raters.MotionRater` answers. Every output says that the data are synthetic
and the raters simulated.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from m2p_eval import __version__
from m2p_eval.errors import InputError

NOTE = "synthetic data (the virtual pianist) and simulated raters (m2p-eval demo), not people"


@dataclass(frozen=True)
class DemoSize:
    performers: int
    pieces: int
    takes: str
    epochs: int
    clip_s: float = 15.0  # seconds


FULL = DemoSize(performers=2, pieces=8, takes="3-5", epochs=15)
#: ``--quick`` (and the tests): a small data set, a model of 2 epochs, 6 s clips.
QUICK = DemoSize(performers=2, pieces=2, takes="2", epochs=2, clip_s=6.0)
DESIGN_STEPS = {
    "rating": "per-piece tests, the paper's figure, an ordinal mixed model, a report",
    "preference": "preference shares, sign tests, Bradley-Terry strengths, a significance matrix",
    "appropriateness": "mean appropriateness scores with bootstrap intervals, sign tests",
}


#: The demo's study: simulated raters answer as soon as they have the clip (they do not watch in
#: real time), cannot read a check's text nor hear the sound check, and get the same orders
#: every run (ids from their Prolific ids), and all come from this machine's one address.
SURVEY = {
    "min_watch_fraction": 0.0,
    "enrolments_per_minute": 0,
    "generated_checks": 0,
    "sound_check": False,
    "ids_from_prolific": True,
}
#: The demo's survey says what it is.
TEXTS = {
    "en": {"title": "Piano motion study (demo: synthetic data)"},
    "ja": {"title": "ピアノ演奏動作の調査（デモ：合成データ）"},
}
STEPS = 7


@dataclass(frozen=True)
class DemoPlan:
    """One run of the demo: where it writes and what it makes."""

    out: Path
    participants: int
    size: DemoSize
    seed: int
    jobs: int
    design: str
    conditions: int
    objective: str

    @property
    def data(self) -> Path:
        return self.out / "data"

    @property
    def model(self) -> Path:
        return self.out / "model.pt"

    @property
    def no_beats(self) -> Path:
        return self.out / "model_no_beats.pt"

    @property
    def study(self) -> Path:
        return self.out / "study.toml"


def _step(number: int, text: str) -> None:
    print(f"\n[{number}/{STEPS}] {text}", flush=True)


def run_demo(
    out: Path,
    participants: int = 18,
    quick: bool = False,
    seed: int = 0,
    jobs: int = 2,
    design: str = "rating",
    conditions: int | None = None,
    objective: str = "paper",
    size: DemoSize | None = None,
) -> int:
    """The whole study; ``design`` rating (the paper's), preference or appropriateness;
    ``conditions`` 2 (recorded, the model) or 3 (and the model trained without the beat branch;
    the side-by-side designs' default); ``objective`` the models' training objective; ``size``
    the data set, training and clip length (default :data:`QUICK` or :data:`FULL`, as
    ``quick``)."""
    if participants < 2:
        raise InputError(f"--participants {participants}: a paired analysis needs at least 2.")
    conditions = conditions or (2 if design == "rating" else 3)
    if conditions not in (2, 3):
        raise InputError(f"--conditions {conditions}: expected 2 or 3.")
    size = size or (QUICK if quick else FULL)
    plan = DemoPlan(out, participants, size, seed, jobs, design, conditions, objective)
    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    _make_data(plan)
    _train_models(plan)
    _write_study(plan)
    workspace = _render_clips(plan)
    database_url = _take_survey(plan, workspace)
    _export_ratings(plan, database_url)
    _step(7, f"the analysis: {DESIGN_STEPS[design]}")
    _analyse(plan, quick)
    _write_readme(out, participants, size, seed, design, conditions, objective)
    _say_where(plan, workspace, (time.perf_counter() - started) / 60)
    return 0


def _make_data(plan: DemoPlan) -> None:
    from m2p_eval.data.virtual_pianist import SynthConfig, synthesize_dataset

    _step(1, "the virtual pianist: a synthetic data set of MIDI, beats and poses")
    low, _, high = plan.size.takes.partition("-")
    config = SynthConfig(
        performers=plan.size.performers,
        pieces=plan.size.pieces,
        takes_min=int(low),
        takes_max=int(high or low),
        seed=plan.seed,
    )
    path = synthesize_dataset(plan.data, config)
    print(
        f"wrote {path}: a synthetic virtual-pianist data set (not real pianists), seed {plan.seed}"
    )


def _train_models(plan: DemoPlan) -> None:
    from m2p_eval.model.commands import train_and_save
    from m2p_eval.model.config import TrainConfig, with_objective

    models = "MIDI2Pose" if plan.conditions == 2 else "MIDI2Pose with and without its beat branch"
    _step(
        2,
        f"training {models} ({plan.size.epochs} epochs on 2 CPU cores, objective {plan.objective})",
    )
    training = with_objective(TrainConfig(epochs=plan.size.epochs, seed=plan.seed), plan.objective)
    train_and_save(plan.data, plan.model, training)
    if plan.conditions == 3:
        train_and_save(plan.data, plan.no_beats, training, use_beats=False)


def _write_study(plan: DemoPlan) -> None:
    from m2p_eval.study.initialize import PieceChoice, init_study

    _step(3, "the study file: one take a performer and piece that the model never trained on")
    if plan.conditions == 2:
        models = {"generated": str(plan.model)}
    else:
        models = {"beats": str(plan.model), "no-beats": str(plan.no_beats)}
    made = init_study(
        plan.data,
        plan.study,
        models,
        name="virtual-pianist demo",
        seed=plan.seed,
        clip_s=plan.size.clip_s,
        design=plan.design,
        choice=PieceChoice(unseen=True),
        survey=SURVEY,
        texts=TEXTS,
    )
    conditions = made.study.conditions
    print(
        f"wrote {plan.study}: {len(made.study.pieces)} pieces x {len(conditions)} conditions "
        f"({', '.join(conditions)}), {made.width}x{made.height} px at {made.fps:g} fps"
    )


def _render_clips(plan: DemoPlan):
    """Step 4: the study's clips and manifest; returns the study's workspace."""
    from m2p_eval.stimuli.render import render_study
    from m2p_eval.study import Workspace, read_study

    side_by_side = plan.design != "rating"
    shown = (
        "two motions side by side" if side_by_side else "one excerpt a piece for every condition"
    )
    _step(4, f"rendering the clips ({plan.size.clip_s:g} s, H.264/AAC, {shown})")
    manifest, rendered, kept = render_study(read_study(plan.study), jobs=plan.jobs)
    print(f"wrote {manifest}: {rendered} clips rendered, {kept} unchanged and kept")
    sys.stdout.flush()  # keep the steps' lines in order when the output goes to a file
    return Workspace.of(plan.study)


def _raters(plan: DemoPlan, workspace) -> Callable[[int], object]:
    """The simulated rater number ``k`` of the demo's design."""
    from m2p_eval.demo.raters import (
        EnergyCache,
        FitRater,
        MotionRater,
        PreferenceRater,
        alignment_of_halves,
        energy_of_halves,
        reference_energy,
    )
    from m2p_eval.study import clip_path, read_manifest

    if plan.design == "rating":
        rows = [r for r in read_manifest(workspace.manifest()) if r.kind == "stimulus"]
        cache = EnergyCache()
        reference = reference_energy([clip_path(workspace.manifest(), r) for r in rows], cache)
        return lambda k: MotionRater(k, reference, cache, seed=plan.seed)
    measured = energy_of_halves() if plan.design == "preference" else alignment_of_halves()
    kind = PreferenceRater if plan.design == "preference" else FitRater
    return lambda k: kind(k, measured, seed=plan.seed)


def _take_survey(plan: DemoPlan, workspace) -> str:
    """Step 5: the survey under its production server, taken by the simulated raters over
    HTTP; returns the database's URL."""
    from m2p_eval.survey.server import production_server
    from m2p_eval.survey.simulate import SimulatedParticipant

    _step(5, f"the survey on localhost, taken by {plan.participants} simulated raters over HTTP")
    rater = _raters(plan, workspace)
    database = workspace.database.with_name("simulated.sqlite")
    for stale in database.parent.glob("simulated.sqlite*"):
        stale.unlink()
    url = f"sqlite:///{database.resolve()}"
    with production_server(plan.study.resolve(), url, workers=2) as (base, _server):
        people = [
            SimulatedParticipant(
                base,
                rater(k),
                prolific_pid=f"simulated-rater-{k + 1:02d}",
                fetch_clips=True,
                seed=plan.seed * 1000 + k,
            )
            for k in range(plan.participants)
        ]
        with (
            ThreadPoolExecutor(max_workers=min(6, plan.participants)) as pool,
            tqdm(
                total=plan.participants, desc="simulated raters", unit="rater", file=sys.stderr
            ) as bar,
        ):
            for _ in pool.map(lambda person: person.run(), people):
                bar.update()
    return url


def _export_ratings(plan: DemoPlan, database_url: str) -> None:
    from m2p_eval.survey.export import export_results
    from m2p_eval.survey.storage import Store, make_engine

    _step(6, "exporting the ratings")
    store = Store(make_engine(database_url))
    try:
        counts = export_results(store, plan.out / "results.csv", note=NOTE)
    finally:
        store.engine.dispose()
    print(
        f"wrote {plan.out / 'results.csv'}: {counts['rows']} ratings from "
        f"{counts['participants']} simulated raters"
    )


def _analyse(plan: DemoPlan, quick: bool) -> None:
    """Step 7, the analysis, by the library the ``analyze`` command is a layer over: the
    per-piece tests, for the rating design the mixed model and every clip's measures."""
    from m2p_eval.analysis import AnalysisSettings, analyze
    from m2p_eval.analysis.commands import write_and_print
    from m2p_eval.analysis.mixed import has_mixed_model
    from m2p_eval.analysis.settings import FORMATS

    rating, two = plan.design == "rating", plan.conditions == 2
    mixed = rating and has_mixed_model()  # the ordinal mixed model of every piece
    settings = AnalysisSettings(
        equivalence_margin=0.5 if rating and two else None,
        mixed_model=mixed,
        mixed_draws=(200 if quick else 2000) if mixed else AnalysisSettings.mixed_draws,
        study=str(plan.study) if rating else None,  # every clip's motion against its ratings
        note=NOTE,
    )
    results, folder = plan.out / "results.csv", plan.out / "analysis"
    try:
        analysis = analyze(results, settings, progress=lambda line: print(line, flush=True))
        write_and_print(analysis, settings, folder, set(FORMATS))
    except InputError as error:
        raise InputError(f"the demo's analysis of {results} failed: {error}") from None
    finally:
        sys.stdout.flush()  # keep the steps' lines in order when the output goes to a file


def _say_where(plan: DemoPlan, workspace, minutes: float) -> None:
    """The closing lines: where everything is, and how to rate the clips yourself."""
    out, study = plan.out, plan.study
    print(
        f"\ndemo finished in {minutes:.1f} min; all of it is {NOTE}.\n"
        f"  report:   {out / 'analysis' / 'report.html'}  (and report.md)\n"
        f"  figure:   {out / 'analysis' / 'figure.png'}  (and figure.pdf)\n"
        f"  clips:    {workspace.stimuli_dir()}/  (gallery, experimenter only: {workspace.stimuli_dir() / 'index.html'})\n"
        f"  ratings:  {out / 'results.csv'}\n"
        f"rate the clips yourself in a browser (your answers go to {workspace.database}):\n"
        f"  m2p-eval serve {study}      # then open http://127.0.0.1:5000/ (laptop or phone)\n"
        f"  m2p-eval export {study} -o my_results.csv && m2p-eval analyze my_results.csv -o my_analysis/"
    )


def _write_readme(
    out: Path,
    participants: int,
    size: DemoSize,
    seed: int,
    design: str,
    conditions: int,
    objective: str = "paper",
) -> None:
    from m2p_eval.files import write_atomically

    judged = {
        "rating": "answered from the clip's motion energy",
        "preference": "preferred the livelier of the two halves (their motion energy)",
        "appropriateness": "preferred the half whose motion follows the note onsets heard in "
        "the clip's audio",
    }[design]
    models = (
        "`model.pt`: MIDI2Pose trained"
        if conditions == 2
        else "`model.pt` and `model_no_beats.pt`: MIDI2Pose with and without its beat branch, trained"
    )

    write_atomically(
        out / "README.md",
        f"""# m2p-eval demo

Made by m2p-eval {__version__} (`m2p-eval demo`, seed {seed}). Everything here is **{NOTE}**.

- `data/`: the virtual pianist, {size.performers} performers x {size.pieces} pieces, takes {size.takes}
  (synthetic MIDI, beats and poses; its README says how they are made).
- {models} {size.epochs} epochs on it, objective {objective}{" (the paper's loss)" if objective == "paper" else ""}.
- `study.toml`: the study (design {design}; one take a performer and piece, not trained on),
  `stimuli/`: its clips and
  `manifest.csv` (the key to the conditions; `index.html` is the experimenter's gallery).
- `results.csv`: the survey's export, {participants} simulated raters (`simulated-rater-NN`), each of
  whom watched every clip through the real survey and {judged}
  (`m2p_eval/demo/raters.py`).
- `analysis/`: `m2p-eval analyze results.csv` — {DESIGN_STEPS[design]}.

Serve the same study to rate it yourself: `m2p-eval serve study.toml`.
""",
    )
