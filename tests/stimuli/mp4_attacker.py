"""What a script learns from a served clip's bytes, and how well each feature tells conditions apart.

The attacker reads the MP4 as any parser would (:mod:`m2p_eval.stimuli.mp4_boxes`): the total
length, every box's size (keyed by its path) and the order of the boxes, each track's sample
tables (``stsz``, ``stco``, ``stsc``, ``stss``, ``stts``, ``ctts``) element by element, the
keyframe positions, the bytes each track carries in every 1-second window (the bitrate over
time), the ``mdat`` size and its bytes no sample refers to, the size of a trailing ``free`` box
(and the length without it), and the bit rates the sample descriptions state.

Inside each video sample (its own parser, not the one that pads): the NAL units by their 4-byte
length prefixes (how many a sample, each one's header byte and size by index, the slices' bytes
in every 1-second window), and in each slice's RBSP (emulation prevention removed) the PPS id
its header names, the zero bytes after its last one bit (cabac_zero_words) and its size without
them, also summed a second. Feature names say the level: ``nal[...]`` a length prefix reads,
``rbsp[...]`` a look into the payload reads.
Every vector is split into one scalar a position (a missing position is -1), so every feature is
a number a clip. :func:`auc` is the Mann-Whitney AUC (ties count one half): 1.0 or 0.0 separate
the two groups completely, 0.5 is chance.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Sequence
from pathlib import Path

from m2p_eval.stimuli.mp4_boxes import Track, box_tree, read_tracks

WINDOW_S = 1.0


def _track_features(track: Track, name: str) -> dict[str, float]:
    """One track's sample tables, element by element, and its bytes per 1-second window."""
    out: dict[str, float] = {f"{name}/samples": len(track.sizes), f"{name}/bytes": sum(track.sizes)}
    out |= {f"{name}/stsz[{i}]": s for i, s in enumerate(track.sizes)}
    out |= {f"{name}/stco[{i}]": o for i, o in enumerate(track.chunk_offsets)}
    out |= {
        f"{name}/stsc[{i}].{k}": v for i, e in enumerate(track.chunk_map) for k, v in enumerate(e)
    }
    sync = track.sync if track.sync is not None else []
    out |= {f"{name}/stss[{i}]": s for i, s in enumerate(sync)}
    out[f"{name}/keyframes"] = len(sync)
    out |= {
        f"{name}/stts[{i}].{k}": v for i, e in enumerate(track.durations) for k, v in enumerate(e)
    }
    out |= {
        f"{name}/ctts[{i}].{k}": v for i, e in enumerate(track.composition) for k, v in enumerate(e)
    }
    out[f"{name}/ctts_entries"] = len(track.composition)
    window = round(WINDOW_S * track.timescale)
    for time, size in zip(track.decode_times(), track.sizes, strict=True):
        key = f"{name}/bytes_in_second[{time // window}]"
        out[key] = out.get(key, 0) + size
    return out


def _ue(bits: str, at: int) -> tuple[int, int]:
    """An Exp-Golomb ue(v) value in a string of '0'/'1' from ``at``, and the position after it."""
    zeros = bits.index("1", at) - at
    return int(bits[at + zeros : at + 2 * zeros + 1], 2) - 1, at + 2 * zeros + 1


def _slice_rbsp(nal: bytes) -> dict[str, float]:
    """A slice NAL unit's RBSP: its header's PPS id, its trailing zero bytes, its size without."""
    rbsp = nal[1:].replace(b"\x00\x00\x03", b"\x00\x00")
    bits = "".join(f"{b:08b}" for b in rbsp[:12])
    _, at = _ue(bits, 0)  # first_mb_in_slice
    _, at = _ue(bits, at)  # slice_type
    pps, _ = _ue(bits, at)
    kept = len(rbsp.rstrip(b"\x00"))
    return {"pps_id": pps, "zero_tail": len(rbsp) - kept, "payload": kept}


def nal_features(data: bytes, track: Track, name: str) -> dict[str, float]:
    """The NAL units of every sample of a video track, and each slice's RBSP (see above)."""
    out: dict[str, float] = {}
    window = round(WINDOW_S * track.timescale)
    for i, (offset, size, time) in enumerate(
        zip(track.sample_offsets(), track.sizes, track.decode_times(), strict=True)
    ):
        sample, at, j = data[offset : offset + size], 0, 0
        second = time // window
        while at + 4 < len(sample):
            (length,) = struct.unpack(">I", sample[at : at + 4])
            nal = sample[at + 4 : at + 4 + length]
            out[f"{name}/nal[{i}][{j}].header"] = nal[0]
            out[f"{name}/nal[{i}][{j}].size"] = length
            if nal[0] & 0x1F in (1, 5):
                key = f"{name}/nal_slice_bytes_in_second[{second}]"
                out[key] = out.get(key, 0) + length
                for field, value in _slice_rbsp(nal).items():
                    out[f"{name}/rbsp[{i}][{j}].{field}"] = value
                key = f"{name}/rbsp_payload_in_second[{second}]"
                out[key] = out.get(key, 0) + out[f"{name}/rbsp[{i}][{j}].payload"]
            at, j = at + 4 + length, j + 1
        out[f"{name}/nal[{i}].count"] = j
    return out


def clip_features(data: bytes) -> dict[str, float]:
    """Every feature the attacker computes from one clip's bytes, by name."""
    boxes = box_tree(data)
    out: dict[str, float] = {"total_bytes": len(data)}
    out |= {f"box:{b.path}": b.size for b in boxes}
    order = " ".join(b.path for b in boxes).encode()
    out["box_order"] = int.from_bytes(hashlib.sha256(order).digest()[:6], "big")
    top = [b for b in boxes if "/" not in b.path]
    out["mdat_bytes"] = sum(b.size for b in top if b.kind == b"mdat")
    tracks = read_tracks(data)
    out["unreferenced_mdat_bytes"] = out["mdat_bytes"] - sum(sum(t.sizes) for t in tracks) - 8
    trailing_free = top[-1].size if top[-1].kind == b"free" else 0
    out["trailing_free_bytes"] = trailing_free
    out["bytes_before_trailing_free"] = len(data) - trailing_free
    for k, track in enumerate(tracks):
        out |= _track_features(track, f"track{k}:{track.handler}")
        if track.handler == "vide":
            out |= nal_features(data, track, f"track{k}:{track.handler}")
    for box in boxes:
        out |= _stated_rates(data[box.body], box.path) if box.kind == b"stsd" else {}
    return out


def _stated_rates(stsd: bytes, path: str) -> dict[str, float]:
    """The bit rates a sample description states: ``btrt`` (buffer, maximum, mean) and the
    ``esds`` decoder configuration's (buffer, maximum, mean)."""
    out: dict[str, float] = {}
    at = stsd.find(b"btrt")
    if at >= 0:
        values = struct.unpack(">III", stsd[at + 4 : at + 16])
        out |= {f"{path}/btrt.{k}": v for k, v in enumerate(values)}
    at = stsd.find(b"\x04\x80\x80\x80")  # the DecoderConfigDescriptor's tag and length
    if at >= 0:
        buffer_db = int.from_bytes(stsd[at + 7 : at + 10], "big")
        rates = struct.unpack(">II", stsd[at + 10 : at + 18])
        out |= {f"{path}/esds.0": buffer_db, f"{path}/esds.1": rates[0], f"{path}/esds.2": rates[1]}
    return out


def free_box_padded(data: bytes, length: int) -> bytes:
    """The clip as the renderer padded it before issue 25: a trailing ``free`` box to ``length``."""
    return data + struct.pack(">I4s", length - len(data), b"free") + bytes(length - len(data) - 8)


def auc(positives: Sequence[float], negatives: Sequence[float]) -> float:
    """P(a positive's value > a negative's), ties counting one half (the Mann-Whitney AUC)."""
    wins = sum((p > n) + 0.5 * (p == n) for p in positives for n in negatives)
    return wins / (len(positives) * len(negatives))


def feature_aucs(group_a: Sequence[Path], group_b: Sequence[Path]) -> dict[str, float]:
    """The AUC of every feature that any clip has, group ``a`` against group ``b``."""
    a = [clip_features(Path(p).read_bytes()) for p in group_a]
    b = [clip_features(Path(p).read_bytes()) for p in group_b]
    names = sorted({name for features in a + b for name in features})
    return {name: auc([f.get(name, -1) for f in a], [f.get(name, -1) for f in b]) for name in names}


def at_level(aucs: dict[str, float], level: str) -> dict[str, float]:
    """The features of one level: ``nal`` (NAL units by their length prefixes), ``rbsp`` (inside
    slices) or ``mp4`` (boxes and sample tables)."""
    found = {n: v for n, v in aucs.items() if "/nal" in n or "/rbsp" in n}
    if level == "mp4":
        return {n: v for n, v in aucs.items() if n not in found}
    return {n: v for n, v in found.items() if f"/{level}" in n}


def summary(aucs: dict[str, float]) -> dict[str, tuple[int, float, float]]:
    """Each level's count of features and the lowest and highest AUC among them."""
    out = {}
    for level in ("mp4", "nal", "rbsp"):
        values = list(at_level(aucs, level).values())
        out[level] = (len(values), min(values, default=0.5), max(values, default=0.5))
    return out


def telling(aucs: dict[str, float], low: float = 0.4, high: float = 0.6) -> dict[str, float]:
    """The features whose AUC is outside [low, high]: the ones that give a condition away."""
    return {name: value for name, value in aucs.items() if not low <= value <= high}
