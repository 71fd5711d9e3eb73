"""The demo: a whole perception study on the built-in virtual pianist, rated by simulated raters.

Each step is the real command a user would type (``synth-data``, ``train``, ``study init``,
``render``, ``export``, ``analyze``), and the survey runs under its production server on
localhost, taken over HTTP by :class:`~m2p_eval.survey.simulate.SimulatedParticipant` with
:class:`~m2p_eval.demo.raters.MotionRater` answers. Every output says that the data are synthetic
and the raters simulated.
"""

from __future__ import annotations

import re
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from tqdm import tqdm

from m2p_eval import __version__
from m2p_eval.command import run_command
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


def _step(number: int, total: int, text: str) -> None:
    print(f"\n[{number}/{total}] {text}", flush=True)


def _run(commands: ModuleType, argv: list[str]) -> None:
    """Run a step as the command ``m2p-eval ARGV`` of the stage whose ``commands`` module it is."""
    try:
        status = run_command(commands, argv)
    except InputError as error:
        raise InputError(f"the demo's step 'm2p-eval {' '.join(argv)}' failed: {error}") from None
    finally:
        sys.stdout.flush()  # keep the steps' lines in order when the output goes to a file
    if status != 0:
        raise InputError(f"the demo's step 'm2p-eval {' '.join(argv)}' failed (status {status}).")


def run_demo(
    out: Path,
    participants: int = 18,
    quick: bool = False,
    seed: int = 0,
    jobs: int = 2,
    design: str = "rating",
    conditions: int | None = None,
    objective: str = "paper",
) -> int:
    """The whole study; ``design`` rating (the paper's), preference or appropriateness;
    ``conditions`` 2 (recorded, the model) or 3 (and the model trained without the beat branch;
    the side-by-side designs' default); ``objective`` the models' training objective."""
    from m2p_eval.analysis import commands as analysis_commands
    from m2p_eval.analysis.mixed import has_mixed_model
    from m2p_eval.data import commands as data_commands
    from m2p_eval.demo.raters import (
        EnergyCache,
        FitRater,
        MotionRater,
        PreferenceRater,
        alignment_of_halves,
        energy_of_halves,
        reference_energy,
    )
    from m2p_eval.model import commands as model_commands
    from m2p_eval.stimuli import commands as stimuli_commands
    from m2p_eval.study import Workspace, clip_path, read_manifest
    from m2p_eval.study import commands as study_commands
    from m2p_eval.survey.export import export_results
    from m2p_eval.survey.server import production_server
    from m2p_eval.survey.simulate import SimulatedParticipant
    from m2p_eval.survey.storage import Store, make_engine

    if participants < 2:
        raise InputError(f"--participants {participants}: a paired analysis needs at least 2.")
    conditions = conditions or (2 if design == "rating" else 3)
    if conditions not in (2, 3):
        raise InputError(f"--conditions {conditions}: expected 2 or 3.")
    side_by_side = design != "rating"
    size = QUICK if quick else FULL
    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    data, model, study = out / "data", out / "model.pt", out / "study.toml"
    no_beats = out / "model_no_beats.pt"
    total = 7

    _step(1, total, "the virtual pianist: a synthetic data set of MIDI, beats and poses")
    _run(
        data_commands,
        [
            "synth-data",
            str(data),
            "--performers",
            str(size.performers),
            "--pieces",
            str(size.pieces),
            "--takes",
            size.takes,
            "--seed",
            str(seed),
        ],
    )

    models = "MIDI2Pose" if conditions == 2 else "MIDI2Pose with and without its beat branch"
    _step(
        2, total, f"training {models} ({size.epochs} epochs on 2 CPU cores, objective {objective})"
    )
    train = ["train", str(data), "--epochs", str(size.epochs), "--seed", str(seed)]
    train += ["--objective", objective]
    _run(model_commands, [*train, "-o", str(model)])
    if conditions == 3:
        _run(model_commands, [*train, "-o", str(no_beats), "--no-beat"])

    _step(
        3, total, "the study file: one take a performer and piece that the model never trained on"
    )
    _run(
        study_commands,
        [
            "study",
            "init",
            str(data),
            *(
                ["--model", str(model)]
                if conditions == 2
                else ["--model", f"beats={model}", "--model", f"no-beats={no_beats}"]
            ),
            "--design",
            design,
            "--clip-s",
            f"{size.clip_s:g}",
            "--unseen",
            "-o",
            str(study),
            "--name",
            "virtual-pianist demo",
            "--seed",
            str(seed),
        ],
    )
    # simulated raters answer as soon as they have the clip, and cannot read
    text = study.read_text(encoding="utf-8")
    for key, value in (
        ("min_watch_fraction", "0.0       # simulated raters do not watch in real time"),
        ("generated_checks", "0           # simulated raters cannot read a check's text"),
        (
            "sound_check",
            "false            # nor hear the sound check\n"
            "ids_from_prolific = true     # the same simulated raters, the same orders, every run",
        ),
    ):
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
    study.write_text(text, encoding="utf-8")
    with study.open("a", encoding="utf-8") as stream:
        stream.write(
            "\n# The demo's survey says what it is.\n[survey.text.en]\n"
            'title = "Piano motion study (demo: synthetic data)"\n'
            "[survey.text.ja]\n"
            'title = "ピアノ演奏動作の調査（デモ：合成データ）"\n'
        )

    shown = (
        "two motions side by side" if side_by_side else "one excerpt a piece for every condition"
    )
    _step(4, total, f"rendering the clips ({size.clip_s:g} s, H.264/AAC, {shown})")
    _run(stimuli_commands, ["render", str(study), "--jobs", str(jobs)])
    workspace = Workspace.of(study)
    rows = [r for r in read_manifest(workspace.manifest()) if r.kind == "stimulus"]

    _step(5, total, f"the survey on localhost, taken by {participants} simulated raters over HTTP")
    if design == "rating":
        cache = EnergyCache()
        reference = reference_energy([clip_path(workspace.manifest(), r) for r in rows], cache)

        def rater(k: int):
            return MotionRater(k, reference, cache, seed=seed)
    else:
        measured = energy_of_halves() if design == "preference" else alignment_of_halves()
        kind = PreferenceRater if design == "preference" else FitRater

        def rater(k: int):
            return kind(k, measured, seed=seed)

    database = workspace.database.with_name("simulated.sqlite")
    for stale in database.parent.glob("simulated.sqlite*"):
        stale.unlink()
    url = f"sqlite:///{database.resolve()}"
    with production_server(study.resolve(), url, workers=2) as (base, _server):
        people = [
            SimulatedParticipant(
                base,
                rater(k),
                prolific_pid=f"simulated-rater-{k + 1:02d}",
                fetch_clips=True,
                seed=seed * 1000 + k,
            )
            for k in range(participants)
        ]
        with (
            ThreadPoolExecutor(max_workers=min(6, participants)) as pool,
            tqdm(total=participants, desc="simulated raters", unit="rater", file=sys.stderr) as bar,
        ):
            for _ in pool.map(lambda person: person.run(), people):
                bar.update()

    _step(6, total, "exporting the ratings")
    store = Store(make_engine(url))
    try:
        counts = export_results(store, out / "results.csv", note=NOTE)
    finally:
        store.engine.dispose()
    print(
        f"wrote {out / 'results.csv'}: {counts['rows']} ratings from {counts['participants']} simulated raters"
    )

    _step(7, total, f"the analysis: {DESIGN_STEPS[design]}")
    margin = ["--equivalence-margin", "0.5"] if design == "rating" and conditions == 2 else []
    if design == "rating" and has_mixed_model():  # the ordinal mixed model of every piece
        margin += ["--mixed-model", "--mixed-draws", "200" if quick else "2000"]
    if design == "rating":  # every clip's motion measured and ranked against its ratings
        margin += ["--study", str(study)]
    analyze = ["analyze", str(out / "results.csv"), "-o", str(out / "analysis"), *margin]
    _run(analysis_commands, [*analyze, "--note", NOTE])

    _write_readme(out, participants, size, seed, design, conditions, objective)
    minutes = (time.perf_counter() - started) / 60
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
    return 0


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
