"""An MP4's box tree and its tracks' sample tables, read as a script reading a served clip would.

Conventions (ISO/IEC 14496-12): a box is a 32-bit big-endian size (1: a 64-bit size follows the
type; 0: to the end of its parent), a 4-character type, then its body. Full boxes (``stsz``,
``stco`` ...) start their body with a version byte and 24 bits of flags. Sample numbers here
count from 0 (the file's ``stss`` counts from 1); sizes and offsets are in bytes, durations and
times in the track's ``mdhd`` timescale units.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from m2p_eval.errors import InputError

BOX_HEADER = 8
#: Boxes whose body is nothing but child boxes (the ones a clip of this project holds).
CONTAINERS = frozenset({b"moov", b"trak", b"mdia", b"minf", b"stbl", b"dinf", b"edts", b"udta"})


@dataclass(frozen=True)
class Box:
    """One box: its type, where it starts, its size and header length in bytes, its path."""

    kind: bytes
    offset: int
    size: int
    header: int
    path: str

    @property
    def body(self) -> slice:
        """The box's body (after its header) as a slice of the file's bytes."""
        return slice(self.offset + self.header, self.offset + self.size)


def _boxes_in(data: bytes, start: int, end: int, parent: str, source: str) -> list[Box]:
    """The boxes between ``start`` and ``end`` and, depth first, those inside containers."""
    boxes, offset, seen = [], start, {}
    while offset < end:
        if end - offset < BOX_HEADER:
            raise InputError(f"{source}: {end - offset} stray bytes after the last box.")
        size, kind = struct.unpack(">I4s", data[offset : offset + BOX_HEADER])
        header = BOX_HEADER
        if size == 1:
            size, header = struct.unpack(">Q", data[offset + 8 : offset + 16])[0], 16
        elif size == 0:
            size = end - offset
        if size < header or offset + size > end:
            raise InputError(f"{source}: a {kind!r} box at byte {offset} overruns the file.")
        name = kind.decode("latin-1")
        seen[name] = seen.get(name, -1) + 1
        path = f"{parent}/{name}[{seen[name]}]" if parent else f"{name}[{seen[name]}]"
        box = Box(kind, offset, size, header, path)
        boxes.append(box)
        if kind in CONTAINERS:
            boxes += _boxes_in(data, offset + header, offset + size, path, source)
        offset += size
    return boxes


def box_tree(data: bytes, source: str = "clip") -> list[Box]:
    """Every box of the file, depth first in file order; paths such as ``moov[0]/trak[1]``."""
    return _boxes_in(data, 0, len(data), "", source)


def _table(body: bytes, fmt: str, first: int = 8) -> list[tuple]:
    """A full box's table: a 32-bit entry count at byte 4, then entries of ``fmt`` from ``first``."""
    (count,) = struct.unpack(">I", body[4:8])
    size = struct.calcsize(">" + fmt)
    return [struct.unpack(">" + fmt, body[first + k * size : first + (k + 1) * size])
            for k in range(count)]  # fmt: skip


@dataclass
class Track:
    """One track's handler (``vide``, ``soun``), timescale and sample tables, as stored."""

    handler: str
    timescale: int
    sizes: list[int] = field(default_factory=list)  # stsz: bytes a sample
    chunk_offsets: list[int] = field(default_factory=list)  # stco or co64: file offsets
    chunk_map: list[tuple[int, int, int]] = field(default_factory=list)  # stsc entries
    sync: list[int] | None = None  # stss as sample numbers from 0; None: every sample is sync
    durations: list[tuple[int, int]] = field(default_factory=list)  # stts (count, delta)
    composition: list[tuple[int, int]] = field(default_factory=list)  # ctts (count, offset)

    def sample_offsets(self) -> list[int]:
        """Each sample's file offset, from the chunk offsets, the chunk map and the sizes."""
        offsets, sample = [], 0
        for chunk, start in enumerate(self.chunk_offsets):
            per_chunk = next(n for first, n, _ in reversed(self.chunk_map) if first <= chunk + 1)
            for _ in range(per_chunk):
                offsets.append(start)
                start += self.sizes[sample]
                sample += 1
        return offsets

    def decode_times(self) -> list[int]:
        """Each sample's decoding time, in timescale units, from ``stts``."""
        times, now = [], 0
        for count, delta in self.durations:
            for _ in range(count):
                times.append(now)
                now += delta
        return times


def _stsz(body: bytes) -> list[int]:
    uniform, count = struct.unpack(">II", body[4:12])
    if uniform:
        return [uniform] * count
    return list(struct.unpack(f">{count}I", body[12 : 12 + 4 * count]))


def _read_track(data: bytes, boxes: list[Box], trak: Box) -> Track:
    """The track whose ``trak`` box is ``trak``, from the boxes inside it."""
    inside = {b.path[len(trak.path) + 1 :]: b for b in boxes if b.path.startswith(trak.path + "/")}
    hdlr = data[inside["mdia[0]/hdlr[0]"].body]
    mdhd = data[inside["mdia[0]/mdhd[0]"].body]
    timescale = struct.unpack(">I", mdhd[20:24] if mdhd[0] == 1 else mdhd[12:16])[0]
    track = Track(hdlr[8:12].decode("latin-1"), timescale)
    for box in inside.values():
        body, kind = data[box.body], box.kind
        if kind == b"stsz":
            track.sizes = _stsz(body)
        elif kind in (b"stco", b"co64"):
            track.chunk_offsets = [e[0] for e in _table(body, "I" if kind == b"stco" else "Q")]
        elif kind == b"stsc":
            track.chunk_map = _table(body, "III")  # type: ignore[assignment]
        elif kind == b"stss":
            track.sync = [e[0] - 1 for e in _table(body, "I")]
        elif kind == b"stts":
            track.durations = _table(body, "II")  # type: ignore[assignment]
        elif kind == b"ctts":
            track.composition = _table(body, "Ii" if body[0] == 1 else "II")  # type: ignore[assignment]
    return track


def read_tracks(data: bytes, source: str = "clip") -> list[Track]:
    """The file's tracks in ``moov`` order."""
    boxes = box_tree(data, source)
    return [_read_track(data, boxes, b) for b in boxes if b.kind == b"trak"]


def children(boxes: list[Box], parent: str) -> list[Box]:
    """The boxes directly inside the box at path ``parent`` ("" for the top level), in order."""
    depth = parent.count("/") + 1 if parent else 0
    prefix = parent + "/" if parent else ""
    return [b for b in boxes if b.path.startswith(prefix) and b.path.count("/") == depth]


def rebuild(data: bytes, boxes: list[Box], box: Box, bodies: dict[str, bytes]) -> bytes:
    """``box`` written again with 32-bit sizes: a body from ``bodies`` (by path) where given,
    containers from their rebuilt children, every other body as it was."""
    if box.path in bodies:
        body = bodies[box.path]
    elif box.kind in CONTAINERS:
        body = b"".join(rebuild(data, boxes, c, bodies) for c in children(boxes, box.path))
    else:
        body = data[box.body]
    return struct.pack(">I4s", BOX_HEADER + len(body), box.kind) + body


def stsz_body(sizes: list[int]) -> bytes:
    """An ``stsz`` body listing every sample's size in bytes."""
    return struct.pack(f">III{len(sizes)}I", 0, 0, len(sizes), *sizes)


def stco_body(offsets: list[int]) -> bytes:
    """An ``stco`` body: every chunk's file offset in bytes (each under 4 GiB)."""
    return struct.pack(f">II{len(offsets)}I", 0, len(offsets), *offsets)


def stsc_body(samples_per_chunk: list[int]) -> bytes:
    """An ``stsc`` body for chunks of these many samples, runs of equal counts as one entry."""
    entries = [(k + 1, n) for k, n in enumerate(samples_per_chunk)
               if k == 0 or samples_per_chunk[k - 1] != n]  # fmt: skip
    packed = b"".join(struct.pack(">III", first, n, 1) for first, n in entries)
    return struct.pack(">II", 0, len(entries)) + packed


__all__ = [
    "Box",
    "Track",
    "box_tree",
    "children",
    "read_tracks",
    "rebuild",
    "stco_body",
    "stsc_body",
    "stsz_body",
]
