"""Training MIDI2Pose as the paper does: L1 joint-position loss plus beta * |theta|^2, Adam, 15
epochs, keeping the epoch with the lowest validation MAE.

Each take is one sequence. The LSTM state is carried from the first frame of a take to its last,
as generation carries it, and the sequence is cut into chunks of ``chunk_frames`` for truncated
back-propagation: the state passes from chunk to chunk, its gradient does not. A batch holds
several takes side by side; frames past a take's end are masked out of the loss. The CNN runs in
its sliding form, with silence before and after each take (the ``"silence"`` edge of generation).

Beyond the paper: :func:`motion_terms` adds, with weights from the training objective
(:data:`~m2p_eval.model.config.OBJECTIVES`; "paper" adds none), terms against the regression to
the mean pose that an L1 loss on positions rewards: velocity and acceleration errors and each
joint's mean speed, all on the smoothed motion.

Adam's learning rate decays by ``lr_decay`` each epoch (not in the paper, which names Adam only:
it steadies the late epochs, so the best-epoch choice is less a matter of luck).

Validation MAE is the mean absolute error, in each take's normalised coordinates, of what
``m2p-eval generate`` would write for the validation takes (the smoothed output), over all their
frames and coordinates. Deterministic for a seed on the CPU.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from m2p_eval.data.takes import TakeData, mean_normalization
from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.config import TrainConfig
from m2p_eval.model.network import GenerationSettings, MIDI2Pose, ModelConfig
from m2p_eval.model.offline import generate_normalized, pad_for_windows
from m2p_eval.provenance import header_text, made_by

__all__ = [
    "DEFAULT_TRAINING",
    "TrainConfig",
    "mean_absolute_error",
    "split_validation",
    "train_model",
]
DEFAULT_TRAINING = TrainConfig()


def split_validation(data: Sequence[TakeData], seed: int) -> tuple[list[TakeData], list[TakeData]]:
    """Hold one take of every (performer, piece) with two or more takes out for validation."""
    rng = np.random.default_rng(seed)
    groups: dict[tuple[str, str], list[TakeData]] = {}
    for item in data:
        groups.setdefault((item.take.performer, item.take.piece), []).append(item)
    train, validation = [], []
    for key in sorted(groups):
        items = sorted(groups[key], key=lambda d: d.take.take_id)
        held = int(rng.integers(len(items))) if len(items) >= 2 else -1
        for i, item in enumerate(items):
            (validation if i == held else train).append(item)
    return train, validation


def mean_absolute_error(
    model: MIDI2Pose, settings: GenerationSettings, data: Sequence[TakeData]
) -> float:
    """MAE of generated against recorded motion, normalised coordinates, over all frames."""
    total, count = 0.0, 0
    for item in data:
        generated = generate_normalized(model, settings, item.piano_roll, item.metric)
        total += float(np.abs(generated - item.target).sum())
        count += item.target.size
    return total / max(count, 1)


#: The moving average of the checkpoint's generation (below), applied before the motion terms.
SMOOTHING_FRAMES = GenerationSettings().smoothing_frames
SPEED_FLOOR = 1e-4  # normalised units/s added to mean speeds before their logarithm


def _smoothed(values: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The centred SMOOTHING_FRAMES-frame (7) moving average over time of (B, T, C) values, where
    the window is whole and inside the take: (B, T - 6, C) and its mask (B, T - 6, 1)."""
    frames = SMOOTHING_FRAMES
    channels = values.shape[-1]
    kernel = torch.full((channels, 1, frames), 1.0 / frames, dtype=values.dtype)
    smooth = F.conv1d(values.transpose(1, 2), kernel.to(values.device), groups=channels)
    whole = F.avg_pool1d(mask.transpose(1, 2), frames, stride=1) > 1.0 - 1e-6
    return smooth.transpose(1, 2), whole.transpose(1, 2).to(values.dtype)


def motion_terms(
    out: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    fps: float,
    config: TrainConfig,
) -> torch.Tensor | float:
    """The velocity, acceleration and speed terms of the loss for one chunk (0 when all their
    weights are 0, the paper's loss). ``out`` and ``target`` are (B, T, 16) normalised poses,
    ``mask`` (B, T, 1) marks the frames inside a take; both are smoothed as generation smooths
    (a 7-frame moving average, where the window is whole), velocities are in normalised units/s
    and accelerations in units/s^2. The speed term is the mean over takes and joints of
    |log mean speed of the output - log mean speed of the target|: each joint's amount of
    motion, the head's as much as the wrists', whatever its timing."""
    weights = (config.velocity_weight, config.acceleration_weight, config.speed_weight)
    if not any(weights) or out.shape[1] < SMOOTHING_FRAMES + 2:
        return 0.0
    smooth_out, valid = _smoothed(out, mask)
    smooth_target, _ = _smoothed(target, mask)
    velocity_out = torch.diff(smooth_out, dim=1) * fps
    velocity_target = torch.diff(smooth_target, dim=1) * fps
    valid_velocity = valid[:, 1:] * valid[:, :-1]
    total = out.new_zeros(())
    if config.velocity_weight:
        error = (velocity_out - velocity_target).abs() * valid_velocity
        total = total + config.velocity_weight * error.sum() / (
            valid_velocity.sum() * out.shape[-1]
        ).clamp(min=1.0)
    if config.acceleration_weight:
        valid_acceleration = valid_velocity[:, 1:] * valid_velocity[:, :-1]
        error = (torch.diff(velocity_out, dim=1) - torch.diff(velocity_target, dim=1)).abs() * fps
        error = error * valid_acceleration
        total = total + config.acceleration_weight * error.sum() / (
            valid_acceleration.sum() * out.shape[-1]
        ).clamp(min=1.0)
    if config.speed_weight:
        batch, frames = velocity_out.shape[:2]
        counts = valid_velocity.sum(dim=1)  # (B, 1)
        has = (counts > 0).to(out.dtype)

        def mean_speed(velocity: torch.Tensor) -> torch.Tensor:  # (B, joints), units/s
            speed = ((velocity.reshape(batch, frames, -1, 2) ** 2).sum(-1) + 1e-8).sqrt()
            return (speed * valid_velocity).sum(dim=1) / counts.clamp(min=1.0)

        gap = (
            (mean_speed(velocity_out) + SPEED_FLOOR).log()
            - (mean_speed(velocity_target) + SPEED_FLOOR).log()
        ).abs()
        error = (gap * has).sum() / (has.sum() * gap.shape[-1]).clamp(min=1.0)
        total = total + config.speed_weight * error
    return total


def _batch_tensors(items: Sequence[TakeData], tau: int, device: torch.device):
    """Padded inputs (B, rows, n + 2 tau - 1), targets (B, n, 16), mask (B, n, 1) for a batch."""
    longest = max(item.n_frames for item in items)
    rolls, metrics, targets, masks = [], [], [], []
    for item in items:
        extra = longest - item.n_frames
        roll = np.pad(item.piano_roll, ((0, 0), (0, extra)))
        metric = np.pad(item.metric, ((0, 0), (0, extra)))
        rolls.append(pad_for_windows(roll, tau, "silence"))
        metrics.append(pad_for_windows(metric, tau, "silence"))
        targets.append(np.pad(item.target, ((0, extra), (0, 0))))
        mask = np.zeros((longest, 1), np.float32)
        mask[: item.n_frames] = 1
        masks.append(mask)
    as_tensor = lambda a: torch.from_numpy(np.stack(a)).to(device)  # noqa: E731
    return as_tensor(rolls), as_tensor(metrics), as_tensor(targets), as_tensor(masks), longest


def train_model(
    train_data: Sequence[TakeData],
    validation_data: Sequence[TakeData],
    model_config: ModelConfig,
    config: TrainConfig = DEFAULT_TRAINING,
    log_path: str | Path | None = None,
    progress: bool = True,
    description: str = "training",
) -> Checkpoint:
    """Train a fresh network; returns the checkpoint of the best validation epoch."""
    if not train_data:
        raise ValueError("no takes to train on")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    device = torch.device(config.device)
    model = MIDI2Pose(model_config).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=config.lr_decay)
    settings = GenerationSettings(
        smoothing_frames=SMOOTHING_FRAMES, edge="silence", truncate_pixels=False
    )
    history: list[dict[str, float]] = []
    best_state, best_score, best_epoch = None, float("inf"), 0
    orders = [rng.permutation(len(train_data)) for _ in range(config.epochs)]
    epochs = [_batches(train_data, order, config.batch_takes) for order in orders]
    total_chunks = sum(
        -(-max(item.n_frames for item in batch) // config.chunk_frames)
        for batches in epochs
        for batch in batches
    )
    bar = tqdm(
        total=total_chunks, desc=description, unit="chunk", disable=not progress, leave=False
    )
    for epoch, batches in enumerate(epochs, start=1):
        started = time.perf_counter()
        train_l1 = _train_epoch(model, optimizer, batches, config, bar, epoch)
        scheduler.step()
        model.eval()
        validation_mae = (
            mean_absolute_error(model, settings, validation_data)
            if validation_data
            else float("nan")
        )
        score = validation_mae if validation_data else train_l1
        improved = score < best_score
        if improved:
            best_score, best_epoch = score, epoch
            best_state = copy.deepcopy(model.state_dict())
        history.append(
            {
                "epoch": epoch,
                "train_l1": round(train_l1, 6),
                "validation_mae": round(validation_mae, 6),
                "best": int(improved),
                "seconds": round(time.perf_counter() - started, 2),
            }
        )
        if log_path is not None:
            _write_log(log_path, history, _log_provenance(config, model_config))
    bar.close()
    if best_state is None:
        raise InputError(
            "training diverged: every epoch's loss was NaN; expected smaller weights of the "
            "motion terms or a lower --lr."
        )
    model.load_state_dict(best_state)
    model.to("cpu").eval()
    return Checkpoint(
        model=model,
        normalization=mean_normalization(train_data),
        settings=settings,
        history={
            "best_epoch": best_epoch,
            "best_validation_mae": best_score,
            # without the seconds (they are in the log): the same inputs give the same bytes
            "epochs": [{k: v for k, v in h.items() if k != "seconds"} for h in history],
            "train_config": asdict(config),
        },
    )


def _batches(data: Sequence[TakeData], order: np.ndarray, batch_takes: int) -> list[list[TakeData]]:
    """The takes of one epoch in ``order``, ``batch_takes`` a batch (the last may be smaller)."""
    return [
        [data[i] for i in order[first : first + batch_takes]]
        for first in range(0, len(order), batch_takes)
    ]


def _train_epoch(
    model: MIDI2Pose,
    optimizer: torch.optim.Optimizer,
    batches: list[list[TakeData]],
    config: TrainConfig,
    bar: tqdm,
    epoch: int,
) -> float:
    """One epoch of truncated back-propagation; returns its mean L1 a frame and coordinate.

    The LSTM state runs through each batch's takes chunk by chunk; its gradient stops at the
    chunk's start.
    """
    model.train()
    device = next(model.parameters()).device
    tau = model.config.window_half
    loss_sum, frame_sum = 0.0, 0.0
    for batch in batches:
        rolls, metrics, targets, masks, longest = _batch_tensors(batch, tau, device)
        state = None
        for start in range(0, longest, config.chunk_frames):
            stop = min(longest, start + config.chunk_frames)
            window = slice(start, stop + 2 * tau - 1)
            features = model.encode_sequence(
                rolls[..., window], metrics[..., window] if model.config.use_beats else None
            )
            out, state = model.decode(features, state)
            state = [(h.detach(), c.detach()) for h, c in state]
            mask = masks[:, start:stop]
            frames = float(mask.sum())
            if frames == 0:
                continue
            l1 = _step(model, optimizer, out, targets[:, start:stop], mask, frames, config)
            loss_sum += l1 * frames
            frame_sum += frames
            bar.update(1)
            bar.set_postfix(epoch=epoch, l1=f"{loss_sum / frame_sum:.4f}")
    return loss_sum / max(frame_sum, 1.0)


def _step(
    model: MIDI2Pose,
    optimizer: torch.optim.Optimizer,
    out: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    frames: float,
    config: TrainConfig,
) -> float:
    """One optimiser step on a chunk's loss (L1 + beta |theta|^2 + the motion terms); returns
    the chunk's L1 a frame and coordinate."""
    l1 = (F.l1_loss(out, target, reduction="none") * mask).sum()
    l1 = l1 / (frames * out.shape[-1])
    penalty = sum((p**2).sum() for p in model.parameters())
    loss = l1 + config.beta * penalty + motion_terms(out, target, mask, model.config.fps, config)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(l1.detach())


def _log_provenance(config: TrainConfig, model_config: ModelConfig) -> dict[str, object]:
    return {
        "made_by": made_by("train"),
        "train_config": json.dumps(asdict(config)),
        "model_config": json.dumps(model_config.to_dict()),
    }


def _write_log(
    path: str | Path, history: list[dict[str, float]], provenance: dict[str, object]
) -> None:
    """The training log: one row an epoch (losses, MAE, seconds), after its provenance."""
    stream = io.StringIO()
    stream.write(header_text(provenance))
    writer = csv.DictWriter(stream, fieldnames=list(history[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(history)
    write_atomically(path, stream.getvalue())
