"""``m2p-eval bench stimuli``: what one 15 s clip costs, beside the ffmpeg-only floor.

Renders one clip (720 x 480, 450 frames at 30 fps) from a seeded swaying skeleton and a seeded
note list, timing each part: synthesis (FluidSynth), drawing (OpenCV), encoding (ffmpeg, fed by
a pipe), and the floor: the same ffmpeg command encoding the same 450 frames from a raw file on
disk, with no Python in the loop. Optionally a batch of clips with several worker processes.
"""

from __future__ import annotations

import multiprocessing
import subprocess
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from m2p_eval.music.synthesis import render_excerpt
from m2p_eval.stimuli.clip import render_clip
from m2p_eval.stimuli.drawing import EXAMPLE_POSE_PX, SkeletonStyle, default_background, draw_frames
from m2p_eval.stimuli.encode import encode_mp4, ffmpeg_command, raw_video_args, video_codec_args

# Fresh worker processes: a forked copy of a process that already ran FluidSynth or OpenMP
# threads can hang.
_SPAWN = multiprocessing.get_context("spawn")

FPS, WIDTH, HEIGHT, SECONDS = 30.0, 720, 480, 15.0


def _inputs(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = int(SECONDS * FPS)
    base = EXAMPLE_POSE_PX.copy()
    t = np.arange(n) / FPS
    poses = (
        base[None] + 20 * np.sin(2 * np.pi * 0.5 * t)[:, None, None] + rng.normal(0, 1, (n, 8, 2))
    )
    onsets = np.sort(rng.uniform(0, SECONDS, 120))
    notes = np.column_stack(
        [onsets, onsets + rng.uniform(0.1, 0.6, 120), rng.integers(40, 90, 120), np.full(120, 70)]
    )
    return poses, notes


def _one_clip(args: tuple[int, str]) -> float:
    seed, path = args
    started = time.perf_counter()
    poses, notes = _inputs(seed)
    audio = render_excerpt(notes, np.zeros((0, 3)), 0.0, SECONDS)
    render_clip(path, default_background(WIDTH, HEIGHT), poses, audio, FPS)
    return time.perf_counter() - started


def run_stimuli_benchmark(clips: int = 0, jobs: int = 2, seed: int = 0) -> dict[str, float]:
    poses, notes = _inputs(seed)
    background = default_background(WIDTH, HEIGHT)
    with tempfile.TemporaryDirectory(prefix="m2p-bench-") as tmp:
        tmp = Path(tmp)
        start = time.perf_counter()
        audio = render_excerpt(notes, np.zeros((0, 3)), 0.0, SECONDS)
        synth_s = time.perf_counter() - start
        start = time.perf_counter()
        frames = list(draw_frames(background, poses, SkeletonStyle()))
        draw_s = time.perf_counter() - start
        start = time.perf_counter()
        encode_mp4(tmp / "clip.mp4", frames, FPS, audio)
        encode_s = time.perf_counter() - start
        raw = tmp / "frames.raw"
        raw.write_bytes(np.stack(frames).tobytes())
        command = ffmpeg_command(
            "-y",
            *raw_video_args(WIDTH, HEIGHT, FPS),
            "-i",
            str(raw),
            *video_codec_args(),  # the clips' own settings, so the floor is comparable
            "-f",
            "mp4",
            str(tmp / "floor.mp4"),
        )
        start = time.perf_counter()
        subprocess.run(command, check=True)
        floor_s = time.perf_counter() - start
        total = synth_s + draw_s + encode_s
        print(
            f"m2p-eval bench stimuli: one {SECONDS:g} s clip, {WIDTH}x{HEIGHT}, {int(SECONDS * FPS)} frames"
        )
        for name, value in (
            ("synthesis (FluidSynth)", synth_s),
            ("drawing (OpenCV)", draw_s),
            ("encoding (ffmpeg, piped, with audio)", encode_s),
        ):
            print(f"  {name:40} {value:6.2f} s  {100 * value / total:5.1f} %")
        print(f"  {'total':40} {total:6.2f} s")
        print(f"  {'floor: ffmpeg alone, same 450 frames':40} {floor_s:6.2f} s")
        print(f"  total / floor: {total / floor_s:.2f}x")
        figures = {
            "synth_s": synth_s,
            "draw_s": draw_s,
            "encode_s": encode_s,
            "total_s": total,
            "floor_s": floor_s,
            "ratio": total / floor_s,
        }
        if clips:
            start = time.perf_counter()
            with ProcessPoolExecutor(max_workers=jobs, mp_context=_SPAWN) as pool:
                list(
                    pool.map(_one_clip, [(seed + i, str(tmp / f"c{i}.mp4")) for i in range(clips)])
                )
            batch_s = time.perf_counter() - start
            print(f"  {clips} clips with {jobs} workers: {batch_s:.1f} s")
            figures["batch_s"] = batch_s
    return figures
