"""Clips that say nothing by their bytes: one sample size table, one layout for a whole study.

Recorded motion moves more than generated motion, so its H.264 samples are larger, and a script
reads every sample's size from the ``moov`` box (``stsz``), the chunk offsets (``stco``) and the
``btrt`` bit rates. After rendering, every video sample ``i`` of every clip is padded to the
study's size for sample ``i`` (the smallest size every clip's sample ``i`` reaches, at least the
largest): inside its one slice NAL unit, with cabac_zero_words and the slice header's PPS id
(see h264_padding.py; decoders ignore both, so the decoded frames do not change), so every
sample is one NAL unit of the study's one size for it, its length prefix included. The
samples are laid out again in one order that depends on their timing only (interleaved by decoding time, a
chunk a run of one track), ``moov`` first (fast start), with ``stsz``, ``stco``, ``stsc`` and the
``btrt`` rates written from the padded sizes. Clips of one length and one GOP structure (see
``encode.py``) then have identical video tables, box sizes and bytes per second.

The audio samples are kept as they are (AAC has no fill that can be appended without parsing
the whole frame); both conditions of a piece carry the same audio, so the audio's tables name
the piece, never the condition. Every ``mdat`` ends with zero bytes no table refers to, up to the
study's one length (the longest clip's, in whole 4096-byte blocks). Padding again first removes
the padding it finds (and the filler NAL units of the padding before this one), so a re-render
of some clips re-pads them all to one table and length.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from m2p_eval.errors import InputError
from m2p_eval.files import write_atomically
from m2p_eval.stimuli.h264_padding import (
    NAL_LENGTH,
    SLICE_TYPES,
    length_prefixed,
    nal_units,
    padded_slice,
    plain_sample,
    reaches,
    slice_sizes,
    stsd_with_pps_ids,
)
from m2p_eval.stimuli.mp4_boxes import (
    BOX_HEADER,
    Box,
    Track,
    box_tree,
    children,
    read_tracks,
    rebuild,
    stco_body,
    stsc_body,
    stsz_body,
)

ROUND_TO = 4096  # every clip's length, in bytes, is a multiple of this


@dataclass
class _Clip:
    """One clip as read: its bytes, boxes, tracks and each track's samples (video unpadded)."""

    path: Path
    data: bytes
    boxes: list[Box]
    tracks: list[Track]
    samples: list[list[bytes]]


def _read_clip(path: Path) -> _Clip:
    data = path.read_bytes()
    boxes, tracks = box_tree(data, str(path)), read_tracks(data, str(path))
    samples = []
    for track in tracks:
        cut = [data[o : o + s] for o, s in zip(track.sample_offsets(), track.sizes, strict=True)]
        if track.handler == "vide":
            cut = [plain_sample(s, str(path)) for s in cut]
        samples.append(cut)
    return _Clip(path, data, boxes, tracks, samples)


def _the_slice(sample: bytes, source: Path) -> bytes:
    """A video sample's one NAL unit (the padding grows a sample of one slice only)."""
    units = nal_units(sample, str(source))
    if len(units) != 1 or units[0][0] & 0x1F not in SLICE_TYPES:
        kinds = [u[0] & 0x1F for u in units]
        raise InputError(f"{source}: a video sample of NAL unit types {kinds}, not one slice.")
    return units[0]


def video_size_table(clips: Iterable[_Clip]) -> list[int]:
    """The study's size of video sample ``i`` in bytes: the smallest that every clip's slice
    ``i`` reaches (see h264_padding.py), at least the largest slice ``i``, with its prefix."""
    reachable: list[list[dict[int, int]]] = []
    for clip in clips:
        for track, samples in zip(clip.tracks, clip.samples, strict=True):
            if track.handler != "vide":
                continue
            for i, sample in enumerate(samples):
                if i == len(reachable):
                    reachable.append([])
                reachable[i].append(slice_sizes(_the_slice(sample, clip.path)))
    table = []
    for options in reachable:
        target = max(sizes[0] for sizes in options)
        while any(reaches(sizes, target) is None for sizes in options):
            target += 1
        table.append(NAL_LENGTH + target)
    return table


def _layout(clip: _Clip, samples: list[list[bytes]]) -> list[tuple[int, list[bytes]]]:
    """The chunks, as (track, samples), in decoding-time order: a chunk a run of one track."""
    order = sorted(
        (time / track.timescale, k, i)
        for k, track in enumerate(clip.tracks)
        for i, time in enumerate(track.decode_times())
    )
    chunks: list[tuple[int, list[bytes]]] = []
    for _, k, i in order:
        if not chunks or chunks[-1][0] != k:
            chunks.append((k, []))
        chunks[-1][1].append(samples[k][i])
    return chunks


def _btrt(stsd: bytes, track: Track, sizes: list[int]) -> bytes:
    """The ``stsd`` body with its ``btrt`` rates from the padded sizes: the buffer (the largest
    sample, bytes), the maximum over 1-second windows and the mean (bits per second); a rate
    the file gives as 0 (unknown; ffmpeg's buffer and mean) stays 0."""
    at = stsd.find(b"btrt")
    if at < 0:
        return stsd
    windows: dict[int, int] = {}
    for time, size in zip(track.decode_times(), sizes, strict=True):
        windows[time // track.timescale] = windows.get(time // track.timescale, 0) + size
    buffer_db, _, mean = struct.unpack(">III", stsd[at + 4 : at + 16])
    seconds = sum(n * delta for n, delta in track.durations) / track.timescale
    mean = mean and round(8 * sum(sizes) / seconds)
    rates = struct.pack(">III", buffer_db and max(sizes), 8 * max(windows.values()), mean)
    return stsd[: at + 4] + rates + stsd[at + 16 :]


def _moov(clip: _Clip, sizes: list[list[int]], chunks: list[tuple[int, list[bytes]]],
          offsets: list[int]) -> bytes:  # fmt: skip
    """The ``moov`` box with each track's ``stsz``, ``stco``, ``stsc`` (and ``btrt``) replaced."""
    bodies: dict[str, bytes] = {}
    traks = [b for b in children(clip.boxes, "moov[0]") if b.kind == b"trak"]
    for k, (trak, track) in enumerate(zip(traks, clip.tracks, strict=True)):
        stbl = f"{trak.path}/mdia[0]/minf[0]/stbl[0]"
        mine = [n for (t, _), n in zip(chunks, offsets, strict=True) if t == k]
        bodies[f"{stbl}/stsz[0]"] = stsz_body(sizes[k])
        bodies[f"{stbl}/stco[0]"] = stco_body(mine)
        bodies[f"{stbl}/stsc[0]"] = stsc_body([len(c) for t, c in chunks if t == k])
        if track.handler == "vide":  # the audio's samples, hence its rates, are as they were
            stsd = next(b for b in clip.boxes if b.path == f"{stbl}/stsd[0]")
            with_ids = stsd_with_pps_ids(clip.data[stsd.body], str(clip.path))
            bodies[stsd.path] = _btrt(with_ids, track, sizes[k])
    moov = next(b for b in clip.boxes if b.path == "moov[0]")
    return rebuild(clip.data, clip.boxes, moov, bodies)


def _padded(clip: _Clip, table: list[int]) -> tuple[bytes, bytes]:
    """The clip's ``ftyp`` and ``moov``, and the padded samples its ``mdat`` box will hold."""
    samples = [
        [
            length_prefixed([padded_slice(_the_slice(s, clip.path), table[i] - NAL_LENGTH)])
            for i, s in enumerate(ss)
        ]
        if track.handler == "vide"
        else ss
        for track, ss in zip(clip.tracks, clip.samples, strict=True)
    ]
    sizes = [[len(s) for s in ss] for ss in samples]
    if any(box.kind == b"co64" for box in clip.boxes):
        raise InputError(f"{clip.path}: 64-bit chunk offsets are not supported.")
    chunks = _layout(clip, samples)
    ftyp = next(b for b in clip.boxes if b.kind == b"ftyp")
    head = clip.data[ftyp.offset : ftyp.offset + ftyp.size]
    start = len(head) + len(_moov(clip, sizes, chunks, [0] * len(chunks))) + 8
    offsets, at = [], start
    for _, chunk in chunks:
        offsets.append(at)
        at += sum(len(s) for s in chunk)
    payload = b"".join(s for _, chunk in chunks for s in chunk)
    return head + _moov(clip, sizes, chunks, offsets), payload


def media_bytes(path: str | PathLike[str]) -> int:
    """The bytes of the clip's samples without their padding (what the motion costs)."""
    clip = _read_clip(Path(path))
    return sum(len(s) for samples in clip.samples for s in samples)


def pad_clips(paths: Iterable[str | PathLike[str]]) -> int:
    """Pad every clip's video samples to the clips' one size table, lay them out alike and end
    every ``mdat`` at the study's one length; returns that length in bytes."""
    clips = [_read_clip(Path(p)) for p in paths]
    table = video_size_table(clips)
    parts = [_padded(clip, table) for clip in clips]
    longest = max(len(head) + BOX_HEADER + len(payload) for head, payload in parts)
    length = -(-longest // ROUND_TO) * ROUND_TO
    for clip, (head, payload) in zip(clips, parts, strict=True):
        # the audio differs by piece: the rest of the length is unreferenced bytes in the mdat
        room = length - len(head)
        padded = head + struct.pack(">I4s", room, b"mdat") + payload
        padded += bytes(room - BOX_HEADER - len(payload))
        if padded != clip.data:
            write_atomically(clip.path, padded)
    return length
