"""``m2p-eval bench video``: how fast ``import-video`` finds the poses of a 720p video, against
real time and against one process, both measured in the same run.

The video is yours (``--video``) or a constructed one: scikit-image's photograph of a person
moved over a grey 1280 x 720 frame at 30 fps (``--seconds`` long).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from m2p_eval.errors import InputError

WIDTH, HEIGHT, FPS = 1280, 720, 30.0


def constructed_video(path: Path, seconds: float) -> Path:
    """A 720p video of scikit-image's astronaut photograph swaying over a grey frame."""
    try:
        from skimage import data
    except ImportError:
        raise InputError(
            "bench video makes its video from scikit-image's photograph: pip install "
            "scikit-image, or give --video FILE."
        ) from None
    import cv2
    import imageio_ffmpeg

    photo = cv2.resize(data.astronaut(), (420, 420), interpolation=cv2.INTER_AREA)
    writer = imageio_ffmpeg.write_frames(str(path), (WIDTH, HEIGHT), fps=FPS, quality=None,
                                         macro_block_size=1, output_params=["-crf", "20"])  # fmt: skip
    writer.send(None)
    for k in range(int(seconds * FPS)):
        frame = np.full((HEIGHT, WIDTH, 3), 96, np.uint8)
        x = 430 + int(round(150 * np.sin(2 * np.pi * k / FPS / 3)))
        frame[150:570, x : x + 420] = photo
        writer.send(frame)
    writer.close()
    return path


def run_video_benchmark(video: Path | None, seconds: float):
    """The video's facts, and (processes, seconds taken) for one and for two processes."""
    from m2p_eval.pose.video import estimate_poses, video_info

    with tempfile.TemporaryDirectory(prefix="m2p-bench-video-") as tmp:
        path = video or constructed_video(Path(tmp) / "constructed.mp4", seconds)
        info = video_info(path)
        timings = []
        for jobs in (1, 2):
            started = time.perf_counter()
            estimate_poses(path, info, progress=False, jobs=jobs)
            timings.append((jobs, time.perf_counter() - started))
    return info, timings
