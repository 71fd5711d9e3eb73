"""The network one frame at a time, computing only what each new input frame adds (NumPy).

Online generation hears one new input frame per output frame. Recomputing the whole window's
CNN for every frame (what the authors' loop does) repeats about 14x more arithmetic than needed:
each convolution column depends on a few input columns only, so when a column arrives this
module computes the one new convolution column of the first stage, the pooled column it
completes, the new column of the next stage, and so on, and then the fully connected layer over
the window. This is the incremental form of :meth:`ConvBranch.slide`: the windows split into
pooling phases, each phase a stream of its own. The LSTM step and the output layer follow.

Small NumPy matrix products cost microseconds where a PyTorch call costs tens of them, which is
what keeps the per-frame latency low. Results equal PyTorch's up to float rounding (about 1e-6).
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.special import expit

from m2p_eval.model.network import ConvBranch, MIDI2Pose


def _leaky(x: np.ndarray, slope: float) -> np.ndarray:
    return np.where(x > 0, x, x * np.float32(slope))


class _Stage:
    """One convolution + batch norm + leaky ReLU + pitch-and-time max-pool, as NumPy arrays."""

    def __init__(self, conv, norm, pool: tuple[int, int], slope: float) -> None:
        weight = conv.weight.detach().numpy().astype(np.float32)
        self.out_channels, self.in_channels, self.kernel_rows, self.kernel_frames = weight.shape
        # (in, rows, frames) -> one row of the im2col matrix, matching the patches' layout below
        self.weight = np.ascontiguousarray(weight.reshape(self.out_channels, -1).T)
        gamma, beta = norm.weight.detach().numpy(), norm.bias.detach().numpy()
        mean, var = norm.running_mean.detach().numpy(), norm.running_var.detach().numpy()
        scale = gamma / np.sqrt(var + norm.eps)
        self.scale = scale.astype(np.float32)
        self.shift = ((conv.bias.detach().numpy() - mean) * scale + beta).astype(np.float32)
        self.pool_rows, self.pool_frames = pool
        self.slope = slope

    def column(self, frames: np.ndarray) -> np.ndarray:
        """Conv output column from the last ``kernel_frames`` input columns (in, rows, frames)."""
        patches = sliding_window_view(
            frames, self.kernel_rows, axis=1
        )  # (in, out_rows, frames, kr)
        patches = patches.transpose(1, 0, 3, 2).reshape(patches.shape[1], -1)
        out = (patches @ self.weight) * self.scale + self.shift  # (out_rows, out_channels)
        return _leaky(out.T, self.slope)  # (out_channels, out_rows)

    def pool(self, columns: np.ndarray) -> np.ndarray:
        """Max over ``pool_frames`` conv columns (frames, channels, rows), then over pitch rows."""
        x = columns.max(axis=0)
        rows = x.shape[1]
        padded_rows = -(-rows // self.pool_rows) * self.pool_rows  # Chainer's cover_all
        if padded_rows != rows:
            x = np.concatenate(
                [x, np.full((x.shape[0], padded_rows - rows), -np.inf, np.float32)], axis=1
            )
        return x.reshape(x.shape[0], -1, self.pool_rows).max(axis=2)


class _Stream:
    """Columns of one pooling phase at one stage; children are the next stage's phases."""

    def __init__(self, level: int) -> None:
        self.level = level
        self.inputs: list[np.ndarray] = []  # this stage's input columns (channels, rows)
        self.conv: list[np.ndarray] = []  # this stage's latest conv output columns
        self.n_conv = 0  # conv output columns made so far
        self.children: dict[int, _Stream] = {}


class StreamingBranch:
    """A :class:`ConvBranch` fed one input column at a time; emits one window's features a push."""

    def __init__(self, branch: ConvBranch) -> None:
        if not branch.can_slide:
            raise ValueError("streaming needs poolings that tile each window exactly")
        self.stages = [
            _Stage(conv, norm, pool, branch.leaky_slope)
            for conv, norm, pool in zip(branch.convs, branch.norms, branch.pools, strict=True)
        ]
        channels, rows, frames = branch.out_shape
        self.final_frames = frames
        linear = branch.linear.weight.detach().numpy().astype(np.float32)
        self.linear = np.ascontiguousarray(linear.T)  # (channels * rows * frames, out)
        self.bias = branch.linear.bias.detach().numpy().astype(np.float32)
        self.slope = branch.leaky_slope
        self.window_frames = branch.window_frames
        self.root = _Stream(0)
        self.pushed = 0

    def push(self, column: np.ndarray) -> np.ndarray | None:
        """Add input column (rows,); return the features of the window ending here, if complete."""
        self.pushed += 1
        return self._feed(self.root, np.asarray(column, np.float32)[None, :])

    def _feed(self, stream: _Stream, column: np.ndarray) -> np.ndarray | None:
        if stream.level == len(self.stages):
            stream.inputs.append(column)
            if len(stream.inputs) > self.final_frames:
                stream.inputs.pop(0)
            if len(stream.inputs) < self.final_frames or self.pushed < self.window_frames:
                return None
            flat = np.stack(stream.inputs, axis=-1).reshape(-1)  # (channels, rows, frames) order
            return _leaky(flat @ self.linear + self.bias, self.slope)
        stage = self.stages[stream.level]
        stream.inputs.append(column)
        if len(stream.inputs) > stage.kernel_frames:
            stream.inputs.pop(0)
        if len(stream.inputs) < stage.kernel_frames:
            return None
        stream.conv.append(stage.column(np.stack(stream.inputs, axis=-1)))
        stream.n_conv += 1
        if len(stream.conv) > stage.pool_frames:
            stream.conv.pop(0)
        n = stream.n_conv
        # conv column n - 1 completes the pooled column of phase (n - pool) mod pool
        if n < stage.pool_frames:
            return None
        phase = (n - stage.pool_frames) % stage.pool_frames
        pooled = stage.pool(np.stack(stream.conv))
        child = stream.children.setdefault(phase, _Stream(stream.level + 1))
        return self._feed(child, pooled)


class StreamingNetwork:
    """The whole network fed one input frame at a time: CNN branches, LSTM step, output layer."""

    def __init__(self, model: MIDI2Pose) -> None:
        self.performance = StreamingBranch(model.performance)
        self.metric = None if model.metric is None else StreamingBranch(model.metric)
        self.lstms = []
        for lstm in model.lstms:
            w_ih = lstm.weight_ih_l0.detach().numpy().astype(np.float32)
            w_hh = lstm.weight_hh_l0.detach().numpy().astype(np.float32)
            bias = (lstm.bias_ih_l0 + lstm.bias_hh_l0).detach().numpy().astype(np.float32)
            self.lstms.append((np.ascontiguousarray(w_ih.T), np.ascontiguousarray(w_hh.T), bias))
        self.state = [
            (np.zeros(w_hh.shape[0], np.float32), np.zeros(w_hh.shape[0], np.float32))
            for _, w_hh, _ in self.lstms
        ]
        self.output_weight = np.ascontiguousarray(model.output.weight.detach().numpy().T)
        self.output_bias = model.output.bias.detach().numpy().astype(np.float32)

    def push(
        self, roll_column: np.ndarray, metric_column: np.ndarray | None = None
    ) -> np.ndarray | None:
        """Add one input frame; return the raw pose (16,) of the window it completes, if any."""
        features = self.performance.push(roll_column)
        if self.metric is not None:
            if metric_column is None:
                raise ValueError("this model uses beat features: pass the metric column")
            metric_features = self.metric.push(metric_column)
            if features is not None:
                features = np.concatenate([features, metric_features])
        if features is None:
            return None
        x = features
        for i, (w_ih, w_hh, bias) in enumerate(self.lstms):
            h, c = self.state[i]
            gates = x @ w_ih + h @ w_hh + bias
            size = h.shape[0]
            input_gate = expit(gates[:size])
            forget_gate = expit(gates[size : 2 * size])
            cell_input = np.tanh(gates[2 * size : 3 * size])
            output_gate = expit(gates[3 * size :])
            c = forget_gate * c + input_gate * cell_input
            h = output_gate * np.tanh(c)
            self.state[i] = (h, c)
            x = h
        return x @ self.output_weight + self.output_bias
