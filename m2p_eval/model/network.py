"""The MIDI2Pose network (Li and Maezawa, ISMIR 2018) in PyTorch.

For output frame ``f`` the network reads a window of the piano roll, frames ``[f - tau, f + tau)``
(``tau`` = 30 frames = 1 s at 30 fps), and optionally the same window of the per-frame metric
vector (downbeat / last beat of the bar / other beat). Each window goes through a small CNN
(the *performance branch*, 50 features; the *metric branch*, 10 features); the concatenated
features drive two stacked LSTMs carried from frame to frame, and a linear layer gives 8 joints x
(x, y) in normalised coordinates, in OpenPose's joint order.

Chainer 7 defaults are kept on purpose so that the authors' pretrained weights reproduce their
outputs: leaky-ReLU slope 0.2, batch-norm epsilon 2e-5, max-pooling with stride equal to the
kernel and partial windows kept (Chainer's ``cover_all``, PyTorch's ``ceil_mode``), and LSTM layers
whose sizes may differ (50 -> 128 -> 50).

Two ways of running the CNNs give the same numbers: :meth:`ConvBranch.forward` on a batch of
windows (simple; used online, one window a frame) and :meth:`ConvBranch.slide` over a whole
sequence, which computes each convolution once per input column instead of once per window
(about 14x less arithmetic for the authors' sizes; used offline and in training).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from m2p_eval.model.config import ConvLayer, GenerationSettings, ModelConfig, fit_to_window

# The network's settings are plain data in m2p_eval.model.config; they are importable here too.
__all__ = [
    "ConvBranch",
    "ConvLayer",
    "GenerationSettings",
    "LSTMState",
    "MIDI2Pose",
    "ModelConfig",
    "fit_to_window",
]

LSTMState = list[tuple[torch.Tensor, torch.Tensor]]


def _pooled_size(size: int, pool: int) -> int:
    """Output length of Chainer's max-pooling with stride = kernel and cover_all=True."""
    return -(-size // pool)


class ConvBranch(nn.Module):
    """A CNN over one window (rows x frames) followed by a fully connected layer and leaky ReLU."""

    def __init__(
        self,
        n_rows: int,
        window_frames: int,
        layers: tuple[ConvLayer, ...],
        out_features: int,
        leaky_slope: float,
        batch_norm_eps: float,
    ) -> None:
        super().__init__()
        self.leaky_slope = leaky_slope
        self.window_frames = window_frames
        self.pools = [layer.pool for layer in layers]
        self.convs = nn.ModuleList()
        self.norms = nn.ModuleList()
        channels, rows, frames = 1, n_rows, window_frames
        self.widths = []  # conv output width (frames) of each stage, inside one window
        for layer in layers:
            self.convs.append(nn.Conv2d(channels, layer.channels, layer.kernel))
            self.norms.append(nn.BatchNorm2d(layer.channels, eps=batch_norm_eps))
            rows, frames = rows - layer.kernel[0] + 1, frames - layer.kernel[1] + 1
            if rows < 1 or frames < 1:
                raise ValueError("the convolution kernels are larger than the input window")
            self.widths.append(frames)
            rows, frames = _pooled_size(rows, layer.pool[0]), _pooled_size(frames, layer.pool[1])
            channels = layer.channels
        self.out_shape = (channels, rows, frames)
        self.linear = nn.Linear(channels * rows * frames, out_features)
        # The sliding form is exact only when every pooling tiles its window's frames exactly.
        self.can_slide = all(w % p[1] == 0 for w, p in zip(self.widths, self.pools, strict=True))

    def _stage(self, x: torch.Tensor, i: int) -> torch.Tensor:
        x = F.leaky_relu(self.norms[i](self.convs[i](x)), self.leaky_slope)
        return F.max_pool2d(x, self.pools[i], self.pools[i], ceil_mode=True)

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """Features of a batch of windows (N, rows, frames) -> (N, out_features)."""
        x = windows.unsqueeze(1)
        for i in range(len(self.convs)):
            x = self._stage(x, i)
        return F.leaky_relu(self.linear(x.flatten(1)), self.leaky_slope)

    def slide(self, sequence: torch.Tensor, chunk_frames: int = 4096) -> torch.Tensor:
        """Features of every window of a sequence (rows, L) -> (L - window + 1, out_features).

        Row ``s`` of the result equals ``forward(sequence[:, s:s + window])``. Each convolution runs
        once over the whole sequence for each pooling phase instead of once per window. A batch of
        sequences (B, rows, L) gives (B, L - window + 1, out_features).
        """
        if sequence.dim() == 2:
            return self.slide(sequence.unsqueeze(0), chunk_frames)[0]
        batch, n_out = sequence.shape[0], sequence.shape[-1] - self.window_frames + 1
        if n_out <= 0:
            return sequence.new_zeros((batch, 0, self.linear.out_features))
        if not self.can_slide:
            windows = sequence.unfold(2, self.window_frames, 1).permute(0, 2, 1, 3)
            flat = windows.reshape(-1, *windows.shape[2:])
            features = torch.cat([self.forward(w) for w in flat.split(chunk_frames)])
            return features.view(batch, n_out, -1)
        step = 1
        for pool in self.pools:
            step *= pool[1]
        chunk_frames = max(step, chunk_frames - chunk_frames % step)
        parts = []
        for start in range(0, n_out, chunk_frames):
            stop = min(n_out, start + chunk_frames)
            piece = sequence[..., start : stop + self.window_frames - 1]
            parts.append(self._slide_chunk(piece, stop - start))
        return torch.cat(parts, dim=1)

    def _slide_chunk(self, sequence: torch.Tensor, n_out: int) -> torch.Tensor:
        # Window s's pooled columns are every pool-th column from its first, so the windows split
        # into `pool` phases by s mod pool; within a phase, consecutive windows are one pooled
        # column apart, and the next stage slides over that phase's pooled sequence.
        streams = [(sequence.unsqueeze(1), 0, 1)]  # (tensor (B, 1, rows, L), first window, spacing)
        for i in range(len(self.convs)):
            x_all = [
                F.leaky_relu(self.norms[i](self.convs[i](x)), self.leaky_slope)
                for x, _, _ in streams
            ]
            pool = self.pools[i]
            next_streams = []
            for x, (_, offset, spacing) in zip(x_all, streams, strict=True):
                for phase in range(pool[1]):
                    if phase >= x.shape[-1]:
                        continue
                    pooled = F.max_pool2d(x[..., phase:], pool, pool, ceil_mode=True)
                    next_streams.append((pooled, offset + phase * spacing, spacing * pool[1]))
            streams = next_streams
        channels, rows, frames = self.out_shape
        kernel = self.linear.weight.view(-1, channels, rows, frames)
        parts = []
        for x, offset, spacing in streams:
            if x.shape[-1] < frames or offset >= n_out:
                continue
            y = F.conv2d(x, kernel, self.linear.bias)[:, :, 0, :]  # (B, features, phase windows)
            count = len(range(offset, n_out, spacing))
            parts.append((offset, spacing, y[:, :, :count]))
        # interleave the phases back into window order
        out = sequence.new_empty((sequence.shape[0], self.linear.out_features, n_out))
        for offset, spacing, y in parts:
            out[:, :, offset::spacing] = y
        return F.leaky_relu(out.transpose(1, 2), self.leaky_slope)


class MIDI2Pose(nn.Module):
    """The network: performance (and metric) CNN branches, stacked LSTMs, linear output."""

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.config = config = config or ModelConfig()
        common = dict(leaky_slope=config.leaky_slope, batch_norm_eps=config.batch_norm_eps)
        self.performance = ConvBranch(
            config.n_pitches,
            config.window_frames,
            config.performance_layers,
            config.performance_features,
            **common,
        )
        features = config.performance_features
        self.metric: ConvBranch | None = None
        if config.use_beats:
            self.metric = ConvBranch(
                3, config.window_frames, config.metric_layers, config.metric_features, **common
            )
            features += config.metric_features
        self.lstms = nn.ModuleList()
        for size in config.lstm_sizes:
            self.lstms.append(nn.LSTM(features, size, batch_first=True))
            features = size
        self.output = nn.Linear(features, 2 * config.n_joints)

    def encode_windows(
        self, roll_windows: torch.Tensor, metric_windows: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Per-frame features from windows: (N, 128, 2 tau) [+ (N, 3, 2 tau)] -> (N, features)."""
        features = self.performance(roll_windows)
        if self.metric is not None:
            if metric_windows is None:
                raise ValueError("this model uses beat features: pass the metric windows")
            features = torch.cat([features, self.metric(metric_windows)], dim=1)
        return features

    def encode_sequence(
        self, padded_roll: torch.Tensor, padded_metric: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Per-frame features for every window of a sequence.

        ``padded_roll`` is (128, n + 2 tau - 1) with frame f's window at columns [f, f + 2 tau);
        returns (n, features). Batches (B, 128, n + 2 tau - 1) give (B, n, features).
        """
        features = self.performance.slide(padded_roll)
        if self.metric is not None:
            if padded_metric is None:
                raise ValueError("this model uses beat features: pass the metric features")
            features = torch.cat([features, self.metric.slide(padded_metric)], dim=-1)
        return features

    def decode(
        self, features: torch.Tensor, state: LSTMState | None = None
    ) -> tuple[torch.Tensor, LSTMState]:
        """LSTMs and output layer: (batch, frames, features) -> (batch, frames, 16), new state."""
        x = features
        new_state: LSTMState = []
        for i, lstm in enumerate(self.lstms):
            x, hc = lstm(x, None if state is None else state[i])
            new_state.append(hc)
        return self.output(x), new_state

    def forward(
        self,
        roll_windows: torch.Tensor,
        metric_windows: torch.Tensor | None = None,
        state: LSTMState | None = None,
    ) -> tuple[torch.Tensor, LSTMState]:
        """Poses for a batch of window sequences: (B, T, 128, 2 tau) -> (B, T, 16), state."""
        b, t = roll_windows.shape[:2]
        metric = None if metric_windows is None else metric_windows.flatten(0, 1)
        features = self.encode_windows(roll_windows.flatten(0, 1), metric)
        return self.decode(features.view(b, t, -1), state)
