"""H.264/AAC MP4 clips that browsers play, written by the ffmpeg binary imageio-ffmpeg ships.

OpenCV's VideoWriter cannot write H.264 here, so :func:`encode_mp4` pipes raw RGB frames to one
ffmpeg process. The audio, when there is some, goes through a temporary 16-bit WAV, padded or
trimmed to exactly the video's duration. The clip names nothing: no container or stream metadata,
no "Lavf"/"Lavc" encoder strings (``-fflags/-flags +bitexact``, an empty stream ``encoder`` tag)
and no x264 settings banner (the SEI NAL units are dropped with ``filter_units``). With one
thread the same input gives byte-identical files. The clip is written beside its destination and
moved into place only once ffmpeg has succeeded.

:func:`probe`, :func:`decode_audio` and :func:`decode_frames` read clips back for checks.
"""

from __future__ import annotations

import os
import re
import struct
import subprocess
import tempfile
from collections.abc import Iterable, Sequence
from os import PathLike
from pathlib import Path

import imageio_ffmpeg
import numpy as np

from m2p_eval.music.synthesis import write_wav

_STDERR_LINES = 15
#: One GOP structure for every clip: frame types fixed by the frame's number alone (no scene-cut
#: keyframes, x264's fixed B-frame pattern instead of its motion-adaptive choice), so the
#: ``stss`` and ``ctts`` tables of clips of one length are the same (see blinding.py).
ONE_GOP = ["-x264-params", "keyint=250:min-keyint=250:scenecut=0:b-adapt=0"]


def ffmpeg_exe() -> str:
    """The path of the ffmpeg binary imageio-ffmpeg ships (or the one it was pointed at)."""
    return imageio_ffmpeg.get_ffmpeg_exe()


def _stderr_tail(stderr: bytes, lines: int = _STDERR_LINES) -> str:
    return "\n".join(stderr.decode("utf-8", "replace").strip().splitlines()[-lines:])


def _write_wav(path: Path, audio: np.ndarray, sample_rate: int, n_samples: int) -> None:
    """The audio padded with silence or cut to exactly ``n_samples``, as a 16-bit WAV."""
    audio = np.asarray(audio, dtype=np.float32)
    if audio.ndim != 2 or audio.shape[1] != 2:
        raise ValueError(f"audio must be shaped (n, 2), got {audio.shape}")
    fitted = np.zeros((n_samples, 2), np.float32)
    n = min(n_samples, len(audio))
    fitted[:n] = np.nan_to_num(audio[:n])
    write_wav(path, fitted, sample_rate)


def _sized(frames: Iterable[np.ndarray]) -> Sequence[np.ndarray]:
    """``frames`` itself where its length is known (list, array), else a list of it.

    The audio is written, fitted to the video's duration, before ffmpeg starts, so the number of
    frames must be known first; pass a sequence to avoid holding a long clip in memory twice.
    """
    if (
        isinstance(frames, Sequence)
        or hasattr(frames, "__len__")
        and hasattr(frames, "__getitem__")
    ):
        return frames  # type: ignore[return-value]
    return list(frames)


def ffmpeg_command(*args: str) -> list[str]:
    """ffmpeg quiet but for errors, never reading the terminal, with ``args`` after."""
    return [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", *args]


def raw_video_args(width: int, height: int, fps: float) -> list[str]:
    """ffmpeg's description of raw RGB frames (the input that follows it)."""
    return ["-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", f"{fps:g}"]


def video_codec_args(crf: int = 20, preset: str = "medium", threads: int = 1) -> list[str]:
    """ffmpeg's video encoder arguments for the clips: H.264 High, yuv420p (what browsers play)."""
    return ["-c:v", "libx264", "-pix_fmt", "yuv420p", "-profile:v", "high", "-crf", str(crf),
            "-preset", preset, "-threads", str(threads)]  # fmt: skip


def _frame_size(frame_list: Sequence[np.ndarray]) -> tuple[int, int]:
    """The clip's (height, width), from its first frame; ValueError for what ffmpeg refuses."""
    if len(frame_list) == 0:
        raise ValueError("a clip needs at least one frame")
    first = np.asarray(frame_list[0])
    if first.ndim != 3 or first.shape[2] != 3:
        raise ValueError(f"frames must be shaped (h, w, 3), got {first.shape}")
    height, width = first.shape[:2]
    if width % 2 or height % 2:
        raise ValueError(f"width and height must be even for yuv420p, got {width}x{height}")
    return height, width


def _encode_args(
    width: int,
    height: int,
    fps: float,
    wav: Path | None,
    crf: int,
    preset: str,
    threads: int,
    one_gop: bool = True,
) -> list[str]:
    """ffmpeg's arguments, but for the output file: frames from stdin, audio from ``wav``, and
    nothing in the file that names a tool or its settings."""
    args = ffmpeg_command("-y", *raw_video_args(width, height, fps), "-i", "-")
    if wav is not None:
        args += ["-i", str(wav), "-map", "0:v:0", "-map", "1:a:0"]
    else:
        args += ["-map", "0:v:0"]
    args += ["-map_metadata", "-1", *video_codec_args(crf, preset, threads)]
    args += ONE_GOP if one_gop else []
    # x264 writes its version and settings into an SEI NAL unit: drop SEI units.
    args += ["-bsf:v", "filter_units=remove_types=6", "-metadata:s:v", "encoder="]
    if wav is not None:
        args += ["-c:a", "aac", "-b:a", "192k", "-metadata:s:a", "encoder="]
    args += ["-fflags", "+bitexact", "-flags:v", "+bitexact", "-flags:a", "+bitexact"]
    return args + ["-movflags", "+faststart", "-f", "mp4"]


def _pipe_frames(
    args: list[str], frame_list: Sequence[np.ndarray], target: Path, path: Path
) -> None:
    """Run ffmpeg writing ``target``, the frames piped to it; RuntimeError with ffmpeg's last
    stderr lines (naming ``path``, the clip's destination) if it fails."""
    height, width = np.asarray(frame_list[0]).shape[:2]
    with subprocess.Popen(
        [*args, str(target)],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    ) as proc:
        assert proc.stdin is not None and proc.stderr is not None
        broken = False
        try:
            for frame in frame_list:
                frame = np.asarray(frame)
                if frame.shape != (height, width, 3) or frame.dtype != np.uint8:
                    raise ValueError(
                        f"every frame must be uint8 shaped {(height, width, 3)}, "
                        f"got {frame.dtype} {frame.shape}"
                    )
                proc.stdin.write(np.ascontiguousarray(frame).tobytes())
            proc.stdin.close()
        except BrokenPipeError:
            broken = True  # ffmpeg quit early: its stderr says why
        except BaseException:
            proc.kill()
            raise
        stderr = proc.stderr.read()
        rc = proc.wait()
    if rc != 0 or broken:
        raise RuntimeError(
            f"ffmpeg failed (exit status {rc}) writing {path}:\n{_stderr_tail(stderr)}"
        )


def encode_mp4(
    path: str | PathLike[str],
    frames: Iterable[np.ndarray],
    fps: float,
    audio: np.ndarray | None = None,
    sample_rate: int = 44100,
    crf: int = 20,
    preset: str = "medium",
    threads: int = 1,
    one_gop: bool = True,
) -> Path:
    """Write ``frames`` (RGB uint8, all (h, w, 3)) and ``audio`` (n, 2) to an MP4 at ``path``.

    The audio is padded with silence or trimmed to ``n_frames / fps`` seconds. Width and height
    must be even (yuv420p). ``one_gop``: every clip with the frame types of :data:`ONE_GOP`
    (False: x264's own, adaptive choice, as clips were encoded before issue 25). Raises RuntimeError with ffmpeg's last stderr lines if it fails; no
    file is left at ``path`` then (an older file there is kept).
    """
    path = Path(path)
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    frame_list = _sized(frames)
    height, width = _frame_size(frame_list)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="m2p-encode-") as tmp:
        wav = None
        if audio is not None:
            wav = Path(tmp) / "audio.wav"
            _write_wav(wav, audio, sample_rate, int(round(len(frame_list) / fps * sample_rate)))
        args = _encode_args(width, height, fps, wav, crf, preset, threads, one_gop)
        fd, partial_name = tempfile.mkstemp(prefix=".partial-", suffix=".mp4", dir=path.parent)
        os.close(fd)
        partial = Path(partial_name)
        try:
            _pipe_frames(args, frame_list, partial, path)
            os.replace(partial, path)
        finally:
            partial.unlink(missing_ok=True)
    return path


def _top_level_boxes(path: Path) -> list[str]:
    """The types of the MP4 file's top-level boxes, in file order."""
    types: list[str] = []
    size_total = path.stat().st_size
    with open(path, "rb") as f:
        offset = 0
        while offset + 8 <= size_total:
            f.seek(offset)
            size, kind = struct.unpack(">I4s", f.read(8))
            if size == 1:
                (size,) = struct.unpack(">Q", f.read(8))
            elif size == 0:
                size = size_total - offset
            types.append(kind.decode("latin-1"))
            if size < 8:
                break
            offset += size
    return types


def _parse_fps(text: str) -> float | None:
    m = re.search(r"([\d.]+)(k?) fps", text)
    if not m:
        return None
    return float(m.group(1)) * (1000.0 if m.group(2) else 1.0)


def _parse_input_info(stderr: str) -> dict:
    """Codecs, size, rate and duration from ffmpeg's description of its first input."""
    # Only the input's description: the output section describes the null muxer.
    info = re.split(r"^(?:Stream mapping:|Output #0)", stderr, maxsplit=1, flags=re.M)[0]
    result: dict = {
        "video_codec": None,
        "pix_fmt": None,
        "width": None,
        "height": None,
        "fps": None,
        "audio_codec": None,
        "sample_rate": None,
        "channels": None,
        "duration_s": None,
    }
    m = re.search(r"Duration: (\d+):(\d+):(\d+(?:\.\d+)?)", info)
    if m:
        h, mi, s = m.groups()
        result["duration_s"] = int(h) * 3600 + int(mi) * 60 + float(s)
    for line in info.splitlines():
        m = re.search(r"Stream #\d+:\d+.*?: Video: (.*)", line)
        if m and result["video_codec"] is None:
            desc = m.group(1)
            result["video_codec"] = desc.split()[0].rstrip(",")
            pm = re.search(r", (\w+)(?:\(.*?\))?, (\d+)x(\d+)", desc)
            if pm:
                result["pix_fmt"] = pm.group(1)
                result["width"], result["height"] = int(pm.group(2)), int(pm.group(3))
            result["fps"] = _parse_fps(desc)
            continue
        m = re.search(r"Stream #\d+:\d+.*?: Audio: (.*)", line)
        if m and result["audio_codec"] is None:
            desc = m.group(1)
            result["audio_codec"] = desc.split()[0].rstrip(",")
            sm = re.search(r"(\d+) Hz, ([^,]+)", desc)
            if sm:
                result["sample_rate"] = int(sm.group(1))
                layout = sm.group(2).strip()
                named = {"mono": 1, "stereo": 2}
                cm = re.match(r"(\d+) channels", layout)
                result["channels"] = named.get(layout, int(cm.group(1)) if cm else None)
    return result


def probe(path: str | PathLike[str]) -> dict:
    """What a clip holds, as ffmpeg reports it, with its decoded frame count and box order.

    Keys: video_codec, pix_fmt, width, height, fps, audio_codec, sample_rate, channels,
    duration_s, n_frames, faststart (the 'moov' box precedes 'mdat'), boxes (top-level types).
    Values ffmpeg does not report (e.g. no audio stream) are None.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(path)
    cmd = [
        ffmpeg_exe(),
        "-hide_banner",
        "-nostdin",
        "-nostats",
        "-i",
        str(path),
        "-map",
        "0:v:0?",
        "-f",
        "null",
        "-progress",
        "pipe:1",
        "-",
    ]
    proc = subprocess.run(cmd, capture_output=True, check=False)
    stderr = proc.stderr.decode("utf-8", "replace")
    if proc.returncode != 0:
        raise RuntimeError(f"ffmpeg could not read {path}:\n{_stderr_tail(proc.stderr)}")
    result = _parse_input_info(stderr)
    counts = re.findall(r"^frame=(\d+)", proc.stdout.decode("ascii", "replace"), flags=re.M)
    result["n_frames"] = int(counts[-1]) if counts and result["video_codec"] else None
    boxes = _top_level_boxes(path)
    result["boxes"] = boxes
    result["faststart"] = (
        "moov" in boxes and "mdat" in boxes and boxes.index("moov") < boxes.index("mdat")
    )
    return result


def decode_audio(path: str | PathLike[str] | bytes, sample_rate: int = 44100) -> np.ndarray:
    """A clip's audio as float32 (n, 2) in [-1, 1], resampled to ``sample_rate``; ``path`` is
    a file or the clip's bytes."""
    from_bytes = isinstance(path, bytes)
    cmd = ffmpeg_command(
        "-i",
        "pipe:0" if from_bytes else str(path),
        "-map",
        "0:a:0",
        "-f",
        "s16le",
        "-acodec",
        "pcm_s16le",
        "-ac",
        "2",
        "-ar",
        str(sample_rate),
        "-",
    )
    proc = subprocess.run(cmd, input=path if from_bytes else None, capture_output=True, check=False)
    if proc.returncode != 0:
        what = "a clip" if from_bytes else str(path)
        raise RuntimeError(f"ffmpeg could not decode audio of {what}:\n{_stderr_tail(proc.stderr)}")
    pcm = np.frombuffer(proc.stdout, dtype="<i2").reshape(-1, 2)
    return (pcm.astype(np.float32) / 32768.0).astype(np.float32)


def decode_frames(
    source: str | PathLike[str] | bytes,
    size: tuple[int, int] | None = None,
    gray: bool = False,
) -> np.ndarray:
    """A clip's frames as uint8 (n, h, w, 3) RGB, or (n, h, w) with ``gray``; ``source`` is a
    file or the clip's bytes, ``size`` (width, height) scales it down first. All frames are
    held in memory (small clips, or small ``size``).

    It runs ffmpeg itself rather than ``imageio_ffmpeg.read_frames``, whose generator leaves
    ffmpeg's pipes open (a ResourceWarning) when ffmpeg has already exited.
    """
    from_bytes = isinstance(source, bytes)
    cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-nostats"]
    cmd += ["-i", "pipe:0" if from_bytes else str(source), "-map", "0:v:0"]
    if size is not None:
        cmd += ["-vf", f"scale={size[0]}:{size[1]}"]
    cmd += ["-f", "rawvideo", "-pix_fmt", "gray" if gray else "rgb24", "-"]
    proc = subprocess.run(
        cmd, input=source if from_bytes else None, capture_output=True, check=False
    )
    if proc.returncode != 0:
        what = "a clip" if from_bytes else str(source)
        raise RuntimeError(f"ffmpeg could not decode video of {what}:\n{_stderr_tail(proc.stderr)}")
    if size is None:
        info = _parse_input_info(proc.stderr.decode("utf-8", "replace"))
        size = (info["width"], info["height"])
    shape = (-1, size[1], size[0]) if gray else (-1, size[1], size[0], 3)
    return np.frombuffer(proc.stdout, np.uint8).reshape(shape).copy()


__all__ = ["decode_audio", "decode_frames", "encode_mp4", "ffmpeg_exe", "probe"]
