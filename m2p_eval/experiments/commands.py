"""What ``m2p-eval train``, ``evaluate`` and ``experiment`` do, behind the argument parsing."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from m2p_eval import __version__
from m2p_eval.data.takes import fingerprint, load_takes, read_takes, select_takes
from m2p_eval.errors import InputError
from m2p_eval.experiments.runner import ExperimentOptions, per_piece_table, run_experiment, summary
from m2p_eval.model.network import ModelConfig
from m2p_eval.model.train import TrainConfig, split_validation, train_model


def _device(name: str) -> str:
    import torch

    if name == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda was asked for, but PyTorch sees no CUDA device here.")
    if name not in ("cpu", "cuda") and not name.startswith("cuda:"):
        raise InputError(f"--device must be cpu or cuda, not {name!r}.")
    return name


def train_config_from(args: argparse.Namespace) -> TrainConfig:
    if args.epochs < 1:
        raise InputError(f"--epochs must be at least 1, not {args.epochs}.")
    return TrainConfig(
        epochs=args.epochs,
        learning_rate=args.lr,
        lr_decay=args.lr_decay,
        beta=args.beta,
        chunk_frames=args.chunk_frames,
        batch_takes=args.batch_takes,
        seed=args.seed,
        device=_device(args.device),
    )


def model_config_from(args: argparse.Namespace, fps: float) -> ModelConfig:
    if args.tau < 3:
        raise InputError(f"--tau must be at least 3 frames, not {args.tau}.")
    config = ModelConfig(
        fps=fps, window_half=args.tau, use_beats=not getattr(args, "no_beat", False)
    )
    return config.fitted()  # the paper's layers, with narrower time kernels for a short window


def train_command(args: argparse.Namespace) -> int:
    takes = read_takes(args.data)
    chosen = select_takes(takes, performer=args.performer, exclude_pieces=args.hold_out_piece or ())
    if args.performer and not any(t.performer == args.performer for t in takes):
        performers = sorted({t.performer for t in takes})
        raise InputError(
            f"no takes of performer {args.performer!r}; the data set has {', '.join(performers)}."
        )
    for piece in args.hold_out_piece or ():
        if not any(t.piece == piece for t in takes):
            raise InputError(f"--hold-out-piece {piece}: no takes of that piece in {args.data}.")
    if not chosen:
        raise InputError("no takes are left to train on after --performer / --hold-out-piece.")
    train_config = train_config_from(args)
    model_config = model_config_from(args, chosen[0].fps)
    data = load_takes(chosen, model_config.fps)
    train, validation = split_validation(data, train_config.seed)
    output = Path(args.output)
    log_path = output.with_name(output.stem + "_log.csv")
    print(
        f"training on {len(train)} takes ({sum(d.n_frames for d in train)} frames), validating on "
        f"{len(validation)}; {'with' if model_config.use_beats else 'without'} beat features, "
        f"tau {model_config.window_half} frames, {train_config.epochs} epochs, seed {train_config.seed}",
        file=sys.stderr,
    )
    checkpoint = train_model(train, validation, model_config, train_config, log_path=log_path)
    checkpoint.training_data = {
        "data": str(args.data),
        "fingerprint_sha256": fingerprint(chosen),
        "train_takes": ",".join(d.take.take_id for d in train),
        "validation_takes": ",".join(d.take.take_id for d in validation),
        "performer": args.performer or "all",
        "held_out_pieces": ",".join(args.hold_out_piece or []) or "none",
        "seed": str(train_config.seed),
        "command": " ".join(sys.argv),
        "made_by": f"m2p-eval {__version__} train",
    }
    checkpoint.save(output)
    best = checkpoint.history["best_epoch"]
    score = checkpoint.history["best_validation_mae"]
    print(f"wrote {output} (best epoch {best}, validation MAE {score:.4f}) and the log {log_path}")
    return 0


def experiment_command(args: argparse.Namespace) -> int:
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
    results, markdown = run_experiment(args.name, args.data, options, args.out, taus)
    print(per_piece_table(results).to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    print()
    print(summary(results).to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    if args.out:
        print(f"\nwrote {Path(args.out) / 'results.csv'} and {Path(args.out) / 'results.md'}")
    return 0


def evaluate_command(args: argparse.Namespace) -> int:
    from m2p_eval.experiments.evaluate import evaluate_checkpoint_command

    return evaluate_checkpoint_command(args)
