"""``m2p-eval bench model``: generation speed, measured against a frame-by-frame reference loop.

All figures come from one run on the same input, a seeded synthetic performance (a melody over
broken chords, about 8 notes a second), so the speed-ups are ratios measured on this machine:

- offline: :func:`m2p_eval.model.offline.generate_normalized` (each convolution once per input
  column, one LSTM pass over the whole sequence);
- online: :class:`m2p_eval.model.online.OnlineGenerator`, the clock advanced one frame at a
  time, latency of each frame's call;
- reference: the straightforward loop the authors' code runs — cut each window, run the whole
  network on it, carry the LSTM state — one frame at a time.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from tqdm import tqdm

from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.network import GenerationSettings, MIDI2Pose, ModelConfig
from m2p_eval.model.offline import generate_normalized, pad_for_windows, raw_poses
from m2p_eval.model.online import OnlineGenerator
from m2p_eval.music.piano_roll import frame_index, piano_roll
from m2p_eval.pose.normalization import Normalization


def synthetic_performance(seconds: float, seed: int = 0) -> np.ndarray:
    """Notes (onset_s, offset_s, pitch, velocity): a melody over broken chords, seeded."""
    rng = np.random.default_rng(seed)
    notes = []
    t = 0.0
    while t < seconds:
        root = 48 + int(rng.integers(0, 12))
        for k, step in enumerate((0, 7, 12, 16)):
            onset = t + 0.125 * k
            notes.append((onset, onset + 0.45, root + step, 60))
        for k in range(2):
            onset = t + 0.25 * k
            notes.append((onset, onset + 0.24, 67 + int(rng.integers(0, 17)), 80))
        t += 0.5
    out = np.array(notes, dtype=np.float64)
    return out[out[:, 1] <= seconds]


@torch.no_grad()
def reference_loop(
    model: MIDI2Pose, roll: np.ndarray, metric: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Frame by frame, as the authors run it: window, whole network, carried LSTM state.

    Returns the raw outputs (n, 16) and each frame's time in seconds.
    """
    tau = model.config.window_half
    padded = torch.from_numpy(pad_for_windows(roll, tau, "silence"))
    padded_metric = (
        None if metric is None else torch.from_numpy(pad_for_windows(metric, tau, "silence"))
    )
    state = None
    outputs, seconds = [], []
    for f in tqdm(range(roll.shape[1]), desc="reference loop", unit="frame", leave=False):
        start = time.perf_counter()
        window = padded[:, f : f + 2 * tau][None, None]
        metric_window = (
            None if padded_metric is None else padded_metric[:, f : f + 2 * tau][None, None]
        )
        out, state = model(window, metric_window, state)
        outputs.append(out[0, 0].numpy())
        seconds.append(time.perf_counter() - start)
    return np.stack(outputs), np.array(seconds)


def _online_latencies(
    checkpoint: Checkpoint, notes: np.ndarray, n_frames: int, metric: np.ndarray | None
) -> np.ndarray:
    """Seconds spent in each frame's ``advance`` call, the clock moved one frame at a time."""
    generator = OnlineGenerator(checkpoint, metric)
    hop_s = 1 / checkpoint.config.fps
    events = sorted(
        [(float(on), 1, int(p)) for on, off, p, *_ in notes]
        + [(float(off), 0, int(p)) for on, off, p, *_ in notes]
    )
    latencies = []
    i = 0
    for frame in tqdm(range(1, n_frames + 1), desc="online", unit="frame", leave=False):
        now = (frame + 0.01) * hop_s  # just past the end of frame - 1
        while i < len(events) and frame_index(events[i][0], checkpoint.config.fps) < frame:
            time_s, kind, pitch = events[i]
            (generator.note_on if kind else generator.note_off)(pitch, time_s)
            i += 1
        start = time.perf_counter()
        emitted = generator.advance(now)
        elapsed = time.perf_counter() - start
        if emitted:
            latencies.append(elapsed)
    return np.array(latencies)


def bench_checkpoint(
    checkpoint_path: str | None, seed: int, normalization: Normalization
) -> tuple[Checkpoint, str]:
    """The checkpoint a benchmark times and its label: the file at ``checkpoint_path``, or the
    authors' architecture (no beat branch) with weights seeded by ``seed`` and ``normalization``."""
    if checkpoint_path:
        return Checkpoint.load(checkpoint_path), checkpoint_path
    torch.manual_seed(seed)
    model = MIDI2Pose(ModelConfig(use_beats=False)).eval()
    checkpoint = Checkpoint(model, normalization, GenerationSettings())
    return checkpoint, "the authors' architecture, seeded random weights"


def run_benchmark(
    seconds: float = 300.0, checkpoint_path: str | None = None, seed: int = 0
) -> dict[str, float]:
    """Measure and print; returns the figures."""
    torch.manual_seed(seed)
    checkpoint, label = bench_checkpoint(checkpoint_path, seed, Normalization(0.0, 0.0, 1.0))
    model, settings = checkpoint.model, _with_silence_edges(checkpoint.settings)
    fps = checkpoint.config.fps
    notes = synthetic_performance(seconds, seed)
    n_frames = int(seconds * fps)
    roll = piano_roll(notes, fps, n_frames)
    metric = None
    if checkpoint.config.use_beats:
        from m2p_eval.music.beats import Beats, metric_features

        beat_times = np.arange(0, seconds, 0.5)
        beats = Beats(beat_times, np.arange(len(beat_times)) % 4 == 0, "bench: 4/4 at 120 BPM")
        metric = metric_features(beats, n_frames, fps)

    print(
        f"m2p-eval bench model: {seconds:g} s performance ({n_frames} frames at {fps:g} fps, "
        f"{len(notes)} notes), {label}, torch {torch.__version__}, {torch.get_num_threads()} threads"
    )
    generate_normalized(
        model, settings, roll[:, :300], None if metric is None else metric[:, :300]
    )  # warm-up

    start = time.perf_counter()
    generate_normalized(model, settings, roll, metric)
    offline_s = time.perf_counter() - start

    reference_raw, reference_frame_s = reference_loop(model, roll, metric)
    reference_s = float(reference_frame_s.sum())
    offline_raw = raw_poses(model, roll, metric, "silence")
    agreement = float(np.abs(offline_raw - reference_raw).max())

    online_s = _online_latencies(checkpoint, notes, n_frames, metric)

    duration = n_frames / fps
    figures = {
        "offline_frames_per_s": n_frames / offline_s,
        "offline_x_real_time": duration / offline_s,
        "reference_frames_per_s": n_frames / reference_s,
        "reference_x_real_time": duration / reference_s,
        "reference_median_ms": 1e3 * float(np.median(reference_frame_s)),
        "reference_p99_ms": 1e3 * float(np.percentile(reference_frame_s, 99)),
        "online_median_ms": 1e3 * float(np.median(online_s)),
        "online_p99_ms": 1e3 * float(np.percentile(online_s, 99)),
        "offline_vs_reference_max_abs_diff": agreement,
    }
    _print_figures(figures)
    return figures


def _print_figures(figures: dict[str, float]) -> None:
    """The benchmark's table and its ratios, on the console."""
    rows = [
        (
            "offline (m2p-eval)",
            f"{figures['offline_frames_per_s']:,.0f}",
            f"{figures['offline_x_real_time']:,.0f}x",
            "-",
            "-",
        ),
        (
            "online (m2p-eval)",
            "-",
            "-",
            f"{figures['online_median_ms']:.3f}",
            f"{figures['online_p99_ms']:.3f}",
        ),
        (
            "reference loop",
            f"{figures['reference_frames_per_s']:,.0f}",
            f"{figures['reference_x_real_time']:,.1f}x",
            f"{figures['reference_median_ms']:.3f}",
            f"{figures['reference_p99_ms']:.3f}",
        ),
    ]
    print(f"{'':22}{'frames/s':>12}{'x real time':>14}{'median ms/frame':>18}{'p99 ms/frame':>15}")
    for name, *cells in rows:
        print(f"{name:22}{cells[0]:>12}{cells[1]:>14}{cells[2]:>18}{cells[3]:>15}")
    print(
        f"offline speed-up over the reference loop: {figures['offline_frames_per_s'] / figures['reference_frames_per_s']:.1f}x"
    )
    print(
        f"online p99 latency vs the reference loop's p99: "
        f"{figures['online_p99_ms'] / figures['reference_p99_ms']:.2f}x"
    )
    agreement = figures["offline_vs_reference_max_abs_diff"]
    print(f"offline and reference outputs agree to {agreement:.1e} (normalised units)")


def _with_silence_edges(settings: GenerationSettings) -> GenerationSettings:
    """The benchmark times the full-coverage path (silence edges) whatever the checkpoint says."""
    return GenerationSettings(settings.smoothing_frames, "silence", settings.truncate_pixels)
