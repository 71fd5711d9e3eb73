"""Every setting of the network, of generation and of training, as plain data (no PyTorch).

The command line reads its defaults from these classes, so a default is written once.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field, replace
from typing import Any


@dataclass(frozen=True)
class ConvLayer:
    """One convolution + batch norm + leaky ReLU + max-pool stage (kernel and pool as (rows, frames))."""

    channels: int
    kernel: tuple[int, int] = (5, 5)
    pool: tuple[int, int] = (2, 2)


def _layers(items: Any) -> tuple[ConvLayer, ...]:
    out = []
    for item in items:
        if isinstance(item, ConvLayer):
            out.append(item)
        elif isinstance(item, dict):
            out.append(ConvLayer(int(item["channels"]), tuple(item["kernel"]), tuple(item["pool"])))
        else:
            channels, kernel, pool = item
            out.append(ConvLayer(int(channels), tuple(kernel), tuple(pool)))
    return tuple(out)


@dataclass(frozen=True)
class ModelConfig:
    """Every size of the network; the defaults are the paper's and the authors' tutorial network."""

    fps: float = 30.0
    window_half: int = 30  # tau, frames; the window is [f - tau, f + tau)
    n_pitches: int = 128
    performance_layers: tuple[ConvLayer, ...] = (
        ConvLayer(10, (5, 5), (3, 2)),
        ConvLayer(20, (5, 5), (2, 2)),
    )
    performance_features: int = 50
    use_beats: bool = True
    metric_layers: tuple[ConvLayer, ...] = (ConvLayer(8, (3, 5), (1, 2)),)
    metric_features: int = 10
    lstm_sizes: tuple[int, ...] = (128, 50)
    n_joints: int = 8
    leaky_slope: float = 0.2  # Chainer's default
    batch_norm_eps: float = 2e-5  # Chainer's default

    def __post_init__(self) -> None:
        object.__setattr__(self, "performance_layers", _layers(self.performance_layers))
        object.__setattr__(self, "metric_layers", _layers(self.metric_layers))
        object.__setattr__(self, "lstm_sizes", tuple(int(s) for s in self.lstm_sizes))

    def fitted(self) -> ModelConfig:
        """This configuration with time kernels that fit its window (see :func:`fit_to_window`)."""
        return replace(
            self,
            performance_layers=fit_to_window(self.performance_layers, self.window_frames),
            metric_layers=fit_to_window(self.metric_layers, self.window_frames),
        )

    @property
    def window_frames(self) -> int:
        """Frames in one input window (2 tau)."""
        return 2 * self.window_half

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        return cls(**data)


def fit_to_window(layers: tuple[ConvLayer, ...], window_frames: int) -> tuple[ConvLayer, ...]:
    """The layers with time kernels changed as little as possible so that they fit the window.

    Every stage's convolution must leave at least one column and its pooling must tile the
    columns exactly (what the sliding and streaming forms need). The paper's layers fit a
    60-frame window (tau = 30); shorter windows (the latency experiment) need narrower kernels.
    """
    layers = _layers(layers)
    best, best_cost = None, None
    candidates = [range(max(1, layer.kernel[1]), 0, -1) for layer in layers]
    for widths in itertools.product(*candidates):
        frames, fits = window_frames, True
        for layer, width in zip(layers, widths, strict=True):
            frames -= width - 1
            if frames < 1 or frames % layer.pool[1]:
                fits = False
                break
            frames //= layer.pool[1]
        cost = sum(layer.kernel[1] - width for layer, width in zip(layers, widths, strict=True))
        if fits and (best_cost is None or cost < best_cost):
            best, best_cost = widths, cost
    if best is None:
        raise ValueError(f"no time kernels fit a window of {window_frames} frames")
    return tuple(
        ConvLayer(layer.channels, (layer.kernel[0], width), layer.pool)
        for layer, width in zip(layers, best, strict=True)
    )


@dataclass
class GenerationSettings:
    """How raw network output becomes motion: smoothing, edges, pixel rounding."""

    smoothing_frames: int = 7  # centred moving average; 1 = none
    edge: str = "silence"  # "silence": pad the roll with silence; "authors": mean pose at the ends
    truncate_pixels: bool = False  # the authors' code casts pixels to int
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.edge not in ("silence", "authors"):
            raise ValueError(f"edge must be 'silence' or 'authors', not {self.edge!r}")
        if self.smoothing_frames < 1 or self.smoothing_frames % 2 == 0:
            raise ValueError("smoothing_frames must be a positive odd number")


@dataclass(frozen=True)
class TrainConfig:
    """How to train; the defaults follow the paper where it says, and keep CPU training short."""

    epochs: int = 15
    learning_rate: float = 1e-3
    lr_decay: float = 0.85  # learning rate times this after each epoch (steadier late epochs)
    beta: float = 1e-6  # weight of the squared-weights penalty, beta * sum(theta^2)
    chunk_frames: int = 150  # truncated back-propagation length, frames (5 s at 30 fps)
    batch_takes: int = 8
    seed: int = 0
    device: str = "cpu"
    objective: str = "paper"  # the name of the loss (see OBJECTIVES); "custom" for other weights
    # Terms against the regression to the mean pose (0 = off: the paper's loss). Each compares
    # the 7-frame moving average of the output with that of the target, as generation smooths.
    velocity_weight: float = 0.0  # times mean |v_out - v_target|, normalised units/s
    acceleration_weight: float = 0.0  # times mean |a_out - a_target|, normalised units/s^2
    speed_weight: float = 0.0  # times mean |log mean speed out - log target's| a take and joint


#: The training objectives by name: the weights of :class:`TrainConfig`'s motion terms. "paper" is
#: the paper's loss (L1 on positions and beta |theta|^2) and the default; the others add terms
#: against its regression to the mean pose (measured in the README's objective table).
OBJECTIVES: dict[str, dict[str, float]] = {
    "paper": {},
    "velocity": {"velocity_weight": 0.5, "acceleration_weight": 0.02},
    "lively": {"velocity_weight": 0.5, "acceleration_weight": 0.02, "speed_weight": 0.5},
}
MOTION_TERMS = ("velocity_weight", "acceleration_weight", "speed_weight")


def with_objective(config: TrainConfig, name: str, **weights: float | None) -> TrainConfig:
    """``config`` trained with the objective ``name``; weights given (not None) replace its own,
    and the objective is then called "custom" unless they are the named one's."""
    if name not in OBJECTIVES:
        raise ValueError(f"unknown objective {name!r}; expected one of {', '.join(OBJECTIVES)}")
    chosen = {term: OBJECTIVES[name].get(term, 0.0) for term in MOTION_TERMS}
    given = {term: float(value) for term, value in weights.items() if value is not None}
    unknown = set(given) - set(MOTION_TERMS)
    if unknown:
        raise ValueError(f"unknown weights {sorted(unknown)}; expected {', '.join(MOTION_TERMS)}")
    label = name if all(chosen[term] == value for term, value in given.items()) else "custom"
    return replace(config, objective=label, **{**chosen, **given})
