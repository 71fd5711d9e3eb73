"""``m2p-eval evaluate`` (objective metrics of a checkpoint) and ``m2p-eval experiment`` (the
paper's experiments)."""

from __future__ import annotations

import argparse
from pathlib import Path

from m2p_eval.command import add_command
from m2p_eval.errors import InputError
from m2p_eval.model.commands import add_training_options, model_config_from, train_config_from

EXPERIMENTS = ("beat", "performer", "latency", "objective")


def add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "evaluate",
        "objective metrics of a checkpoint on a data set: MAE and PCK per joint, agility, head motion",
        "m2p-eval evaluate model.pt data/ --out eval/\nm2p-eval evaluate model.pt data/ --pieces P01,P02",
        evaluate_command,
        description=(
            "Generate every take (or those chosen) and compare with the recorded motion in "
            "normalised coordinates: MAE per joint, PCK at 0.1 and 0.2 of the skeleton size, "
            "speed / acceleration / jerk of generated relative to recorded motion, and the head's "
            "vertical displacement around downbeats and phrase boundaries against elsewhere."
        ),
    )
    p.add_argument("checkpoint", help="an m2p-eval checkpoint (.pt)")
    p.add_argument("data", help="data set folder (with takes.csv)")
    p.add_argument("--pieces", help="only these pieces, comma-separated")
    p.add_argument("--performer", help="only this performer's takes")
    p.add_argument(
        "--bars-per-phrase",
        type=int,
        default=4,
        help="phrase length in bars for the boundary metric (default %(default)s)",
    )
    p.add_argument(
        "--fgd",
        metavar="ENCODER.pt",
        help="also the Fréchet distance of motion features, with an encoder made by "
        "'m2p-eval fgd-encoder'",
    )
    p.add_argument("--out", help="write DIR/metrics.csv, DIR/per_take.csv and DIR/motion.png")


def add_fgd_encoder(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "fgd-encoder",
        "train the motion autoencoder whose features the FGD compares, on a data set's recordings",
        "m2p-eval fgd-encoder data/ -o fgd.pt\nm2p-eval evaluate model.pt data/ --fgd fgd.pt",
        fgd_encoder_command,
        description=(
            "Train a small autoencoder on 1.5 s windows of the recorded motion of every take "
            "(normalised coordinates) and save it with its provenance; 'evaluate --fgd' then "
            "reports the Fréchet distance between the features of recorded and generated windows "
            "(as the GENEA challenges' FGD). The same data and seed give the same file."
        ),
    )
    p.add_argument("data", help="data set folder (with takes.csv)")
    p.add_argument("-o", "--out", required=True, help="the encoder file to write (.pt)")
    p.add_argument("--epochs", type=int, default=30, help="training epochs (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed (default %(default)s)")


def fgd_encoder_command(args: argparse.Namespace) -> int:
    from m2p_eval.data.takes import fingerprint, load_takes, read_takes
    from m2p_eval.evaluation.fgd import train_encoder

    if args.epochs < 1:
        raise InputError(f"--epochs {args.epochs}: expected a whole number >= 1.")
    takes = read_takes(args.data)
    data = load_takes(takes)
    encoder, losses = train_encoder(
        [item.target for item in data],
        takes[0].fps,
        seed=args.seed,
        epochs=args.epochs,
        provenance={"data": str(args.data), "data_fingerprint": fingerprint(takes)},
    )
    encoder.save(args.out)
    print(
        f"wrote {args.out}: an FGD encoder of {encoder.config.window_frames}-frame windows "
        f"({len(data)} takes, {encoder.provenance['windows']} windows; reconstruction MSE "
        f"{losses[0]:.4f} -> {losses[-1]:.4f} after {args.epochs} epochs, seed {args.seed})"
    )
    return 0


def evaluate_command(args: argparse.Namespace) -> int:
    from m2p_eval.evaluation.evaluate import EvaluationRun, evaluate_checkpoint

    fields = ("pieces", "performer", "bars_per_phrase", "fgd", "out")
    run = EvaluationRun(args.checkpoint, args.data, **{f: getattr(args, f) for f in fields})
    return evaluate_checkpoint(run)


def add_experiment(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "experiment",
        "run the paper's experiments: beat (Exp. 1), performer (Exp. 2), latency; objective",
        "m2p-eval experiment beat data/ --out results/beat\n"
        "m2p-eval experiment performer data/ --out results/performer\n"
        "m2p-eval experiment latency data/ --tau-list 5,10,15,30 --out results/latency\n"
        "m2p-eval experiment objective data/ --out results/objective\n"
        "m2p-eval experiment beat data/ --quick      # two held-out pieces, 4 epochs",
        experiment_command,
        description=(
            "beat: leave one piece out, train with and without the metric branch, MAE on the "
            "held-out piece (the paper: 0.180 without, 0.173 with). performer: train on one "
            "performer's pieces but one, MAE on that performer's held-out piece and on the other "
            "performer's rendition of it (the paper: 0.170 same, 0.269 other). latency: MAE "
            "against the online delay, one training per tau. objective: the training "
            "objectives (paper, velocity, lively) trained alike and measured on two held-out "
            "pieces (MAE, speed and energy ratios, FGD, beat alignment, diversity, online "
            "against offline), each checked against the goal. MAE is in normalised coordinates."
        ),
    )
    p.add_argument("name", choices=EXPERIMENTS, help="which experiment")
    p.add_argument("data", help="data set folder (with takes.csv)")
    p.add_argument("--out", help="write DIR/results.csv and DIR/results.md")
    p.add_argument(
        "--quick", action="store_true", help="a reduced run: two held-out pieces, at most 4 epochs"
    )
    p.add_argument("--pieces", help="held-out pieces, comma-separated (default: every piece)")
    p.add_argument(
        "--objectives",
        help="objective: which to compare, comma-separated (default: all; paper always)",
    )
    p.add_argument(
        "--tau-list",
        dest="taus",
        default="5,10,15,30",
        help="latency: window half-lengths in frames (default %(default)s)",
    )
    add_training_options(p)


def experiment_command(args: argparse.Namespace) -> int:
    from m2p_eval.data.takes import read_takes
    from m2p_eval.evaluation.runner import (
        ExperimentOptions,
        per_piece_table,
        run_experiment,
        summary,
    )

    takes = read_takes(args.data)
    options = ExperimentOptions(
        train=train_config_from(args),
        model=model_config_from(args, takes[0].fps),
        pieces=tuple(args.pieces.split(",")) if args.pieces else None,
        quick=args.quick,
    )
    taus = ()
    if args.name == "latency":
        try:
            taus = tuple(int(t) for t in args.taus.split(","))
        except ValueError:
            raise InputError(
                f"--tau-list must be whole numbers of frames separated by commas, not {args.taus!r}."
            ) from None
    if args.name == "objective":
        return _objective_command(args, options)
    results, markdown = run_experiment(args.name, args.data, options, args.out, taus)
    print(per_piece_table(results).to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    print()
    print(summary(results).to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    if args.out:
        print(f"\nwrote {Path(args.out) / 'results.csv'} and {Path(args.out) / 'results.md'}")
    return 0


def _objective_command(args: argparse.Namespace, options) -> int:
    from m2p_eval.evaluation.runner import run_objective_experiment
    from m2p_eval.model.config import OBJECTIVES

    names = None
    if args.objectives:
        names = [n.strip() for n in args.objectives.split(",") if n.strip()]
        unknown = [n for n in names if n not in OBJECTIVES]
        if unknown or not names:
            raise InputError(
                f"--objectives {args.objectives!r}: expected names among {', '.join(OBJECTIVES)}."
            )
    table, markdown = run_objective_experiment(args.data, options, names, args.out)
    print(markdown.split("\n## ", 1)[1].split("\n", 1)[1].strip())
    if args.out:
        print(f"\nwrote {Path(args.out) / 'objective.csv'} and {Path(args.out) / 'objective.md'}")
    return 0


COMMANDS = {"evaluate": add_evaluate, "fgd-encoder": add_fgd_encoder, "experiment": add_experiment}
