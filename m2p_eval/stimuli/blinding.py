"""Clips that say nothing by their size: every clip of a study padded to one byte length.

Recorded motion moves more than generated motion, so its H.264 stream is larger; a participant
sees a clip's size in every response (``Content-Length``, ``Content-Range: bytes 0-0/SIZE``).
After rendering, every clip gets a trailing top-level ``free`` box (ISO/IEC 14496-12, 8.1.2:
"free space", ignored by players) that brings it to the study's common length: the largest
clip's length plus at least one 8-byte box header, rounded up to a multiple of 4096 bytes. The
file stays a valid MP4 with its ``moov`` box first (fast start); padding again first removes the
padding it finds, so a re-render of some clips re-pads them all to one length.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from os import PathLike
from pathlib import Path

from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically

BOX_HEADER = 8
ROUND_TO = 4096


def top_level_boxes(data: bytes, source: str = "clip") -> list[tuple[bytes, int, int]]:
    """The top-level boxes of an MP4 as (type, offset, size in bytes)."""
    boxes, offset = [], 0
    while offset < len(data):
        if len(data) - offset < BOX_HEADER:
            raise InputError(f"{source}: {len(data) - offset} stray bytes after the last box.")
        size, kind = struct.unpack(">I4s", data[offset : offset + BOX_HEADER])
        if size == 1:  # a 64-bit size follows the type
            size = struct.unpack(">Q", data[offset + 8 : offset + 16])[0]
        elif size == 0:  # the box runs to the end of the file
            size = len(data) - offset
        if size < BOX_HEADER or offset + size > len(data):
            raise InputError(f"{source}: a {kind!r} box at byte {offset} overruns the file.")
        boxes.append((kind, offset, size))
        offset += size
    return boxes


def unpadded_length(path: str | PathLike[str]) -> int:
    """The clip's length in bytes without a trailing ``free`` box (the padding)."""
    data = Path(path).read_bytes()
    boxes = top_level_boxes(data, str(path))
    if boxes and boxes[-1][0] == b"free" and len(boxes) > 1:
        return boxes[-1][1]
    return len(data)


def common_length(lengths: Iterable[int]) -> int:
    """The length every clip is padded to: room for one box header, in whole 4096-byte blocks."""
    longest = max(lengths)
    return -(-(longest + BOX_HEADER) // ROUND_TO) * ROUND_TO


def pad_to(path: str | PathLike[str], length: int) -> bool:
    """Make the clip exactly ``length`` bytes with one trailing ``free`` box; True if it changed."""
    path = Path(path)
    data = path.read_bytes()
    core = data[: unpadded_length(path)]
    room = length - len(core)
    if room < BOX_HEADER:
        raise ValueError(f"{path}: {len(core)} bytes leave no room for padding to {length}")
    padded = core + struct.pack(">I4s", room, b"free") + bytes(room - BOX_HEADER)
    if padded == data:
        return False
    write_atomically(path, padded)
    return True


def pad_clips(paths: Iterable[str | PathLike[str]]) -> int:
    """Pad every clip to the clips' common length; returns that length in bytes."""
    paths = [Path(p) for p in paths]
    length = common_length(unpadded_length(p) for p in paths)
    for path in paths:
        pad_to(path, length)
    return length
