"""A video of a pianist as the project's poses: MediaPipe Pose on every frame, and its sound.

The frames are decoded by ffmpeg (imageio-ffmpeg) in a thread of their own while MediaPipe Pose
(the "full" landmark model, which the ``mediapipe==0.10.14`` wheel ships: nothing is downloaded)
finds the body's 33 landmarks in each; :func:`m2p_eval.pose.importers.from_mediapipe33` maps
them to our eight joints in pixels, each with its visibility as the confidence (a frame without
a person: every joint missing, then interpolated). Landmark smoothing is off, so a joint is where
that frame shows it, with no lag.
"""

from __future__ import annotations

import contextlib
import os
import queue
import subprocess
import threading
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from m2p_eval.errors import InputError
from m2p_eval.pose.importers import from_mediapipe33
from m2p_eval.pose.pose_file import PoseSequence

#: MediaPipe's landmarks: 33 points of (x, y as fractions of the frame, z, visibility).
LANDMARKS = 33
#: The version whose wheel ships the pose models (later ones download them at run time).
MEDIAPIPE_VERSION = "0.10.14"
#: Frames wider than this (pixels) are scaled down to it before MediaPipe sees them.
ANALYSED_WIDTH = 640


@dataclass(frozen=True)
class VideoInfo:
    """A video's frame rate (frames a second), size (pixels), frames and length (seconds)."""

    fps: float
    width: int
    height: int
    n_frames: int
    has_audio: bool

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    @property
    def analysed_size(self) -> tuple[int, int]:
        """The size MediaPipe is given (pixels): at most :data:`ANALYSED_WIDTH` wide, the same
        shape (its models see a 256 px crop: more pixels only cost decoding)."""
        if self.width <= ANALYSED_WIDTH:
            return self.width, self.height
        return ANALYSED_WIDTH, 2 * round(self.height * ANALYSED_WIDTH / self.width / 2)


@contextlib.contextmanager
def _spawning():
    """Starting processes (ffmpeg, MediaPipe's workers) with fork-exec: JAX, if this process
    has run it (the mixed model), warns that a fork may deadlock; the child execs at once, so
    the warning does not apply and is not shown."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
        yield


def _ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def video_info(path: Path) -> VideoInfo:
    """What ffmpeg says of ``path``; InputError where it is not a video it can read."""
    import imageio_ffmpeg

    if not Path(path).is_file():
        raise InputError(f"{path} does not exist; expected a video (MP4, MOV, MKV).", path)
    try:
        with _spawning():
            reader = imageio_ffmpeg.read_frames(str(path))
            meta = next(reader)
            reader.close()
            n_frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    except (OSError, RuntimeError, StopIteration) as error:
        raise InputError(f"{path} is not a video ffmpeg can read ({error}).", path) from None
    width, height = meta["size"]
    with _spawning():
        audio = subprocess.run(
            [_ffmpeg(), "-hide_banner", "-i", str(path)], capture_output=True, text=True
        ).stderr
    return VideoInfo(float(meta["fps"]), int(width), int(height), int(n_frames), "Audio:" in audio)


def read_audio(path: Path, rate: int) -> np.ndarray:
    """The video's sound, mono float32 at ``rate`` Hz."""
    command = [_ffmpeg(), "-v", "error", "-i", str(path), "-map", "0:a:0", "-ac", "1", "-ar",
               str(rate), "-f", "f32le", "pipe:1"]  # fmt: skip
    with _spawning():
        done = subprocess.run(command, capture_output=True)
    if done.returncode != 0:
        raise InputError(f"{path}: ffmpeg could not read its sound ({done.stderr[-200:]!r}).", path)
    return np.frombuffer(done.stdout, dtype="<f4").copy()


def _frames(path: Path, info: VideoInfo, first: int, count: int) -> Iterator[np.ndarray]:
    """The video's RGB frames ``first`` to ``first + count - 1`` (scaled to
    :attr:`VideoInfo.analysed_size`), decoded by ffmpeg in a thread ahead of the caller."""
    ready: queue.Queue = queue.Queue(maxsize=8)
    width, height = info.analysed_size
    size = width * height * 3
    chosen = f"select=between(n\\,{first}\\,{first + count - 1}),scale={width}:{height}:flags=area"
    command = [_ffmpeg(), "-v", "error", "-i", str(path), "-map", "0:v:0", "-vf", chosen,
               "-fps_mode", "passthrough", "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"]  # fmt: skip

    with _spawning():
        ffmpeg = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)

    def decode() -> None:
        with ffmpeg:
            try:
                while len(raw := ffmpeg.stdout.read(size)) == size:
                    ready.put(np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3))
            finally:
                ffmpeg.stdout.close()
                ffmpeg.kill()
                ready.put(None)

    threading.Thread(target=decode, daemon=True).start()
    try:
        while (frame := ready.get()) is not None:
            yield frame
    finally:  # the caller stopped early (an error): stop ffmpeg, let the thread finish
        ffmpeg.kill()
        while not ready.empty() or ffmpeg.poll() is None:
            with contextlib.suppress(queue.Empty):
                if ready.get(timeout=0.1) is None:
                    break


def _mediapipe():
    """The mediapipe module (its log quieted), or an InputError saying how to install it."""
    os.environ.setdefault("GLOG_minloglevel", "2")  # MediaPipe's own log: errors only
    try:
        import mediapipe
    except ImportError:
        raise InputError(
            f"import-video needs MediaPipe {MEDIAPIPE_VERSION}, whose wheel ships its pose "
            f"models: pip install --no-deps mediapipe=={MEDIAPIPE_VERSION} absl-py flatbuffers "
            "'protobuf>=4.25.3,<5' (make setup installs it)."
        ) from None
    return mediapipe


def segment_landmarks(path: Path, info: VideoInfo, first: int, count: int, done=None):
    """MediaPipe's 33 landmarks (x, y, z, visibility; NaN where no person is found) in the
    frames ``first`` to ``first + count - 1``: (count, 33, 4). ``done`` (a queue) hears of
    every frame."""
    mediapipe = _mediapipe()
    landmarks = []
    with (
        warnings.catch_warnings(),
        mediapipe.solutions.pose.Pose(
            static_image_mode=False, model_complexity=1, smooth_landmarks=False
        ) as model,
    ):
        # MediaPipe 0.10.14 calls a protobuf function that protobuf 4.25 marks as deprecated
        warnings.filterwarnings("ignore", "SymbolDatabase.GetPrototype", UserWarning)
        for frame in _frames(path, info, first, count):
            found = model.process(frame).pose_landmarks
            if found is None:
                landmarks.append(np.full((LANDMARKS, 4), np.nan))
            else:
                landmarks.append([(p.x, p.y, p.z, p.visibility) for p in found.landmark])
            if done is not None:
                done.put(1)
    return np.asarray(landmarks, dtype=np.float64).reshape(-1, LANDMARKS, 4)


def estimate_poses(
    path: Path, info: VideoInfo, progress: bool = True, jobs: int = 2
) -> PoseSequence:
    """Our eight joints in every frame of the video (pixels, the video's frame rate); the
    frames split into ``jobs`` stretches, each tracked by its own process."""
    _mediapipe()  # said before any process starts
    if info.n_frames < 1:
        raise InputError(f"{path} holds no frames.", path)
    jobs = max(1, min(jobs, info.n_frames // 30 or 1))
    bounds = np.linspace(0, info.n_frames, jobs + 1).round().astype(int)
    bar = tqdm(total=info.n_frames, desc="poses", unit="frame", disable=not progress)
    if jobs == 1:
        array = segment_landmarks(path, info, 0, info.n_frames, _Bar(bar))
    else:
        array = _in_processes(path, info, bounds, bar)
    bar.close()
    if not len(array):
        raise InputError(f"{path} holds no frames ffmpeg could decode.", path)
    return from_mediapipe33(array, info.fps, info.width, info.height, f"MediaPipe {path.name}")


class _Bar:
    """A queue-like ``put`` that moves a progress bar (one process)."""

    def __init__(self, bar) -> None:
        self.bar = bar

    def put(self, n: int) -> None:
        self.bar.update(n)


def _in_processes(path: Path, info: VideoInfo, bounds: np.ndarray, bar) -> np.ndarray:
    """:func:`segment_landmarks` of each stretch in a process of its own, in order."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    with (
        _spawning(),
        context.Manager() as manager,
        ProcessPoolExecutor(len(bounds) - 1, context) as pool,
    ):
        done = manager.Queue()
        parts = [
            pool.submit(segment_landmarks, path, info, int(a), int(b - a), done)
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]
        while not all(part.done() for part in parts):
            with contextlib.suppress(queue.Empty):
                bar.update(done.get(timeout=0.2))
        return np.concatenate([part.result() for part in parts])
