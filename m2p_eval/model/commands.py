"""``m2p-eval import-weights``, ``train`` and ``generate``, and ``m2p-eval bench model``.

The training options' defaults are :class:`~m2p_eval.model.config.TrainConfig`'s and
:class:`~m2p_eval.model.config.ModelConfig`'s, so the library and the command line agree.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from m2p_eval.command import add_command, add_seed
from m2p_eval.errors import InputError
from m2p_eval.model.config import MOTION_TERMS, OBJECTIVES, ModelConfig, TrainConfig, with_objective

TRAINING = TrainConfig()
NETWORK = ModelConfig()


def add_import_weights(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "import-weights",
        "turn the authors' pretrained Chainer network into an m2p-eval checkpoint",
        "m2p-eval import-weights skeleton-pianist/weights.npz \\\n"
        "    --scale skeleton-pianist/scale_factor.txt -o authors.pt",
        import_weights_command,
        description=(
            "Turn the authors' pretrained tutorial network (Chainer .npz) and their "
            "de-normalisation file into a checkpoint. Generation with it reproduces their code: "
            "7-frame smoothing, the mean pose for the first and last second, pixels truncated "
            "to integers."
        ),
    )
    p.add_argument("weights", help="the authors' weights.npz")
    p.add_argument(
        "--scale", required=True, help="their scale_factor.txt (mean x, mean y, std in pixels)"
    )
    p.add_argument("-o", "--output", required=True, help="checkpoint to write (.pt)")


def import_weights_command(args: argparse.Namespace) -> int:
    from m2p_eval.model.authors_weights import import_authors_weights

    checkpoint = import_authors_weights(args.weights, args.scale)
    checkpoint.save(args.output)
    print(
        f"wrote {args.output}: the authors' network (no beat branch), "
        f"mean pose ({checkpoint.normalization.mean_x:.2f}, {checkpoint.normalization.mean_y:.2f}) px, "
        f"std {checkpoint.normalization.std:.2f} px"
    )
    return 0


def add_training_options(p: argparse.ArgumentParser) -> None:
    """The options of every command that trains (``train``, ``experiment``)."""
    p.add_argument(
        "--epochs",
        type=int,
        default=TRAINING.epochs,
        help="training epochs (default %(default)s, as the paper)",
    )
    add_seed(p)
    p.add_argument("--device", default=TRAINING.device, help="cpu or cuda (default %(default)s)")
    p.add_argument(
        "--tau",
        type=int,
        default=NETWORK.window_half,
        help="window half-length in frames: the delay (default %(default)s = 1 s at 30 fps)",
    )
    p.add_argument(
        "--lr",
        type=float,
        default=TRAINING.learning_rate,
        help="Adam's learning rate (default %(default)s)",
    )
    p.add_argument(
        "--lr-decay",
        type=float,
        default=TRAINING.lr_decay,
        help="learning rate factor an epoch (default %(default)s)",
    )
    p.add_argument(
        "--beta",
        type=float,
        default=TRAINING.beta,
        help="weight of the beta*|theta|^2 penalty (default %(default)s)",
    )
    p.add_argument(
        "--chunk-frames",
        type=int,
        default=TRAINING.chunk_frames,
        help="truncated back-propagation length in frames (default %(default)s)",
    )
    p.add_argument(
        "--batch-takes",
        type=int,
        default=TRAINING.batch_takes,
        help="takes trained side by side (default %(default)s)",
    )
    p.add_argument(
        "--objective",
        choices=list(OBJECTIVES),
        default=TRAINING.objective,
        help="the loss (default %(default)s): paper (L1 on positions, the paper's), velocity (and L1 on the smoothed "
        "velocities and accelerations) or lively (and each joint's mean speed); see "
        "m2p-eval experiment objective",
    )
    for term in MOTION_TERMS:
        p.add_argument(
            f"--{term.replace('_', '-')}",
            type=float,
            metavar="W",
            help=f"weight of the {term.split('_')[0]} term (default: the objective's)",
        )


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
    for term in MOTION_TERMS:
        value = getattr(args, term, None)
        if value is not None and not value >= 0:
            raise InputError(f"--{term.replace('_', '-')} must be 0 or more, not {value:g}.")
    config = TrainConfig(
        epochs=args.epochs,
        learning_rate=args.lr,
        lr_decay=args.lr_decay,
        beta=args.beta,
        chunk_frames=args.chunk_frames,
        batch_takes=args.batch_takes,
        seed=args.seed,
        device=_device(args.device),
    )
    weights = {term: getattr(args, term, None) for term in MOTION_TERMS}
    return with_objective(config, getattr(args, "objective", "paper"), **weights)


def model_config_from(args: argparse.Namespace, fps: float) -> ModelConfig:
    return network_config(fps, args.tau, use_beats=not getattr(args, "no_beat", False))


def network_config(
    fps: float, window_half: int = NETWORK.window_half, use_beats: bool = True
) -> ModelConfig:
    """The network for takes at ``fps`` frames a second, a window of ``window_half`` frames."""
    if window_half < 3:
        raise InputError(f"--tau must be at least 3 frames, not {window_half}.")
    config = ModelConfig(fps=fps, window_half=window_half, use_beats=use_beats)
    return config.fitted()  # the paper's layers, with narrower time kernels for a short window


def add_train(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "train",
        "train MIDI2Pose on a data set (L1 loss + beta|theta|^2, Adam, best validation epoch)",
        "m2p-eval train data/ -o model.pt\n"
        "m2p-eval train data/ -o a_only.pt --performer A --hold-out-piece P03 --no-beat --epochs 5",
        train_command,
        description=(
            "Train on the takes of a data set (takes.csv); one take of each performer and piece is "
            "held out for validation, and the epoch with the lowest validation MAE is kept. Writes "
            "the checkpoint and, beside it, NAME_log.csv with each epoch's loss and MAE."
        ),
    )
    p.add_argument("data", help="data set folder (with takes.csv)")
    p.add_argument("-o", "--output", required=True, help="checkpoint to write (.pt)")
    p.add_argument(
        "--no-beat",
        action="store_true",
        help="drop the metric (beat) branch (the paper's ablation)",
    )
    p.add_argument("--performer", help="train on this performer's takes only")
    p.add_argument(
        "--hold-out-piece", action="append", metavar="ID", help="leave this piece out (repeatable)"
    )
    add_training_options(p)


def train_command(args: argparse.Namespace) -> int:
    train_and_save(
        args.data,
        args.output,
        train_config_from(args),
        use_beats=not args.no_beat,
        window_half=args.tau,
        performer=args.performer,
        hold_out_pieces=args.hold_out_piece or (),
    )
    return 0


def train_and_save(
    data: str | Path,
    output: str | Path,
    training: TrainConfig,
    *,
    use_beats: bool = True,
    window_half: int = NETWORK.window_half,
    performer: str | None = None,
    hold_out_pieces: Sequence[str] = (),
) -> None:
    """``train``'s work without its options (the demo's step): train on the takes of ``data``
    (a ``performer``'s only, without ``hold_out_pieces``) and write the checkpoint ``output``
    and its log beside it."""
    from m2p_eval.data.takes import fingerprint, load_takes, read_takes, select_takes
    from m2p_eval.model.train import split_validation, train_model
    from m2p_eval.provenance import made_by

    takes = read_takes(data)
    chosen = select_takes(takes, performer=performer, exclude_pieces=hold_out_pieces)
    if performer and not any(t.performer == performer for t in takes):
        performers = sorted({t.performer for t in takes})
        raise InputError(
            f"no takes of performer {performer!r}; the data set has {', '.join(performers)}."
        )
    for piece in hold_out_pieces:
        if not any(t.piece == piece for t in takes):
            raise InputError(f"--hold-out-piece {piece}: no takes of that piece in {data}.")
    if not chosen:
        raise InputError("no takes are left to train on after --performer / --hold-out-piece.")
    network = network_config(chosen[0].fps, window_half, use_beats)
    loaded = load_takes(chosen, network.fps)
    train, validation = split_validation(loaded, training.seed)
    output = Path(output)
    log_path = output.with_name(output.stem + "_log.csv")
    print(
        f"training on {len(train)} takes ({sum(d.n_frames for d in train)} frames), validating on "
        f"{len(validation)}; {'with' if network.use_beats else 'without'} beat features, "
        f"tau {network.window_half} frames, {training.epochs} epochs, "
        f"objective {training.objective}, seed {training.seed}",
        file=sys.stderr,
    )
    checkpoint = train_model(train, validation, network, training, log_path=log_path)
    checkpoint.training_data = {
        "data": str(data),
        "fingerprint_sha256": fingerprint(chosen),
        "train_takes": ",".join(d.take.take_id for d in train),
        "validation_takes": ",".join(d.take.take_id for d in validation),
        "performer": performer or "all",
        "held_out_pieces": ",".join(hold_out_pieces) or "none",
        "seed": str(training.seed),
        "command": " ".join(sys.argv),
        "made_by": made_by("train"),
    }
    checkpoint.save(output)
    best = checkpoint.history["best_epoch"]
    score = checkpoint.history["best_validation_mae"]
    print(f"wrote {output} (best epoch {best}, validation MAE {score:.4f}) and the log {log_path}")


def add_generate(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "generate",
        "generate pianist motion for a MIDI performance, offline or online",
        "m2p-eval generate authors.pt performance.mid -o pose.csv\n"
        "m2p-eval generate model.pt performance.mid --beats performance_annotations.txt -o pose.csv\n"
        "m2p-eval generate authors.pt performance.mid --online -o -     # rows as they are made",
        generate_command,
        description=(
            "Generate a pose CSV (frame, then x/y of head, neck, shoulders, elbows, wrists; "
            "frame i at i/fps seconds) in pixels of the training camera frame. Online mode "
            "feeds the notes in time order to a streaming generator that carries the LSTM "
            "state and emits each pose a fixed delay after its frame: window_half + "
            "smoothing/2 frames, 33 frames = 1.1 s for the paper's model at 30 fps (34 frames "
            "with the authors' edge handling, which must know where the piece ends). "
            "Online output equals offline output."
        ),
    )
    p.add_argument("checkpoint", help="an m2p-eval checkpoint (.pt)")
    p.add_argument("midi", nargs="?", help="the performance (.mid); omit with --port")
    p.add_argument(
        "-o",
        "--output",
        help="pose CSV to write, or - for standard output (required but with --port list)",
    )
    p.add_argument(
        "--beats", help="beat annotations (ASAP format); default: the MIDI's tempo and metre map"
    )
    p.add_argument(
        "--normalized",
        action="store_true",
        help="write the network's normalised coordinates, not pixels",
    )
    p.add_argument("--duration-s", type=float, help="use only the first SECONDS of the performance")
    p.add_argument(
        "--like",
        metavar="POSE.csv",
        help="draw at the position and size of this recorded pose file",
    )
    p.add_argument(
        "--edge", choices=["silence", "authors"], help="edge handling (default: the checkpoint's)"
    )
    p.add_argument("--online", action="store_true", help="stream: feed note events in time order")
    p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="with --online: playback speed of the file (1 = real time, 0 = as fast as possible; "
        "default %(default)s)",
    )
    p.add_argument(
        "--port",
        help="with --online: read a live MIDI input port instead of a file ('list' lists them)",
    )


def generate_command(args: argparse.Namespace) -> int:
    from m2p_eval.model.generate_command import generate_command as generate

    return generate(args)


def add_bench(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "model",
        "the model's speed: offline, online (per frame), and a frame-by-frame reference loop",
        "m2p-eval bench model\nm2p-eval bench model --checkpoint authors.pt --seconds 60",
        bench_command,
    )
    p.add_argument(
        "--seconds",
        type=float,
        default=300.0,
        help="length of the test performance in seconds (default %(default)s)",
    )
    p.add_argument(
        "--checkpoint",
        help="checkpoint to time (default: the authors' architecture, seeded weights)",
    )
    add_seed(p, "seed of the test performance and weights")


def bench_command(args: argparse.Namespace) -> int:
    from m2p_eval.model.bench import run_benchmark

    if not args.seconds > 0:
        raise InputError(f"--seconds must be a positive number, not {args.seconds}.")
    run_benchmark(seconds=args.seconds, checkpoint_path=args.checkpoint, seed=args.seed)
    return 0


COMMANDS = {"import-weights": add_import_weights, "train": add_train, "generate": add_generate}
