"""Padding inside an H.264 slice NAL unit: every slice grown to a chosen size in bytes, the
decoded picture unchanged.

Conventions (ITU-T H.264): a NAL unit is its header byte and its payload, the RBSP with
emulation prevention (7.3.1, 7.4.1: after two zero bytes a 0x03 is inserted before any byte
0x00-0x03, and after a final zero byte). Sizes are in bytes, positions in the RBSP in bits
from the first bit after the NAL header.

Two mechanisms, both ignored by a conforming decoder:

- ``cabac_zero_word``: in a CABAC slice (the ``high`` profile's), 0x0000 words may follow the
  slice's trailing bits (7.3.2.10); in the NAL unit each is ``00 00 03``, so they grow the slice
  in steps of 3 bytes.
- the picture parameter set's id: the ``avcC`` box holds copies of the clip's one PPS that
  differ only in their ``pic_parameter_set_id`` (:data:`PPS_IDS`), whose ue(v) codes are 1, 9
  and 17 bits long. A slice header that names PPS 15 or 255 instead of PPS 0 is 1 or 2 bytes
  longer, with the rest of the slice shifted by whole bytes (its byte alignment, hence its
  CABAC data, unchanged).

Together they reach every size from the slice's own upwards: 3k, 3k + 1 or 3k + 2 bytes more.
What they cannot hide from a script that reads the RBSP, not only the NAL lengths: the
cabac_zero_words are zeros after the slice's last one bit, so the slice's own size is still
there (see tests/stimuli/mp4_attacker.py).
"""

from __future__ import annotations

import re
import struct

from m2p_eval.errors import InputError

NAL_LENGTH = 4  # bytes of each NAL unit's length prefix (the avcC's lengthSizeMinusOne + 1)
SLICE_TYPES = frozenset({1, 5})  # a non-IDR and an IDR picture's coded slice
FILLER_NAL = 12
CABAC_ZERO_WORD = b"\x00\x00\x03"  # one cabac_zero_word as the NAL unit carries it
#: PPS ids whose ue(v) codes are 1, 9 and 17 bits: a slice header 0, 1 or 2 bytes longer.
PPS_IDS = (0, 15, 255)
_NEEDS_ESCAPE = re.compile(rb"\x00\x00(?=[\x00-\x03])")


def escape(rbsp: bytes) -> bytes:
    """An RBSP (or a NAL unit's header and RBSP) with its emulation prevention bytes."""
    payload = _NEEDS_ESCAPE.sub(b"\x00\x00\x03", rbsp)
    return payload + b"\x03" if payload.endswith(b"\x00") else payload


def unescape(payload: bytes) -> bytes:
    """A NAL unit's bytes without their emulation prevention bytes."""
    return payload.replace(b"\x00\x00\x03", b"\x00\x00")


def ue_code(value: int) -> tuple[int, int]:
    """The Exp-Golomb ue(v) code of ``value``: (its bits as an integer, its length in bits)."""
    return value + 1, 2 * (value + 1).bit_length() - 1


def read_ue(rbsp: bytes, at: int) -> tuple[int, int]:
    """The ue(v) value starting at bit ``at`` of ``rbsp`` and the bit after it."""
    bits = int.from_bytes(rbsp[at // 8 : at // 8 + 8], "big")
    width = 8 * len(rbsp[at // 8 : at // 8 + 8])
    skip = at % 8
    zeros = 0
    while zeros < 32 and not (bits >> (width - 1 - skip - zeros)) & 1:
        zeros += 1
    if zeros == 32 or skip + 2 * zeros + 1 > width:
        raise InputError("an Exp-Golomb code longer than 32 bits in a parameter set or slice.")
    code = (bits >> (width - skip - 2 * zeros - 1)) & ((1 << (zeros + 1)) - 1)
    return code - 1, at + 2 * zeros + 1


def with_ue(nal: bytes, at: int, value: int) -> bytes:
    """The unescaped NAL unit ``nal`` with the ue(v) field at bit ``at`` of its RBSP replaced by
    ``value``; the new code must differ from the old in length by whole bytes."""
    old, end = read_ue(nal[1:], at)
    code, width = ue_code(value)
    grow = width - (end - at)
    if grow % 8:
        raise ValueError(f"ue({old}) -> ue({value}) moves the rest by {grow} bits")
    total = 8 * (len(nal) - 1)
    number = int.from_bytes(nal[1:], "big")
    rest_bits = total - end
    head = number >> (total - at)
    rest = number & ((1 << rest_bits) - 1)
    joined = (((head << width) | code) << rest_bits) | rest
    return nal[:1] + joined.to_bytes((total + grow) // 8, "big")


def slice_pps_bit(nal: bytes) -> int:
    """Where a slice's ``pic_parameter_set_id`` starts: after first_mb_in_slice and slice_type."""
    _, at = read_ue(nal[1:], 0)
    _, at = read_ue(nal[1:], at)
    return at


def plain_slice(payload: bytes, source: str = "clip") -> bytes:
    """A slice NAL unit (escaped) as the encoder wrote it: no cabac_zero_words, PPS 0."""
    nal = unescape(payload).rstrip(b"\x00")
    if len(nal) < 2:
        raise InputError(f"{source}: a slice NAL unit with no data.")
    at = slice_pps_bit(nal)
    pps, _ = read_ue(nal[1:], at)
    if pps not in PPS_IDS:
        raise InputError(f"{source}: a slice names PPS {pps}; this padding knows {PPS_IDS}.")
    return escape(with_ue(nal, at, 0) if pps else nal)


def slice_sizes(plain: bytes) -> dict[int, int]:
    """The escaped size of the slice ``plain`` (from :func:`plain_slice`) naming each PPS id."""
    nal = unescape(plain)
    at = slice_pps_bit(nal)
    return {pps: len(escape(with_ue(nal, at, pps))) for pps in PPS_IDS}


def reaches(sizes: dict[int, int], target: int) -> int | None:
    """The PPS id with which cabac_zero_words grow the slice to exactly ``target`` bytes."""
    for pps, size in sizes.items():
        if size <= target and (target - size) % len(CABAC_ZERO_WORD) == 0:
            return pps
    return None


def padded_slice(plain: bytes, target: int, source: str = "clip") -> bytes:
    """The slice ``plain`` grown to exactly ``target`` bytes (its NAL unit, without the length
    prefix): the PPS id from :func:`reaches`, then cabac_zero_words."""
    pps = reaches(slice_sizes(plain), target)
    if pps is None:
        raise InputError(f"{source}: a slice of {len(plain)} bytes cannot grow to {target}.")
    nal = unescape(plain)
    grown = escape(with_ue(nal, slice_pps_bit(nal), pps)) if pps else plain
    grown += CABAC_ZERO_WORD * ((target - len(grown)) // len(CABAC_ZERO_WORD))
    assert len(grown) == target  # noqa: S101 - reaches() chose pps for this
    return grown


def nal_units(sample: bytes, source: str = "clip") -> list[bytes]:
    """A video sample's NAL units (header and escaped payload each), without length prefixes."""
    units, offset = [], 0
    while offset < len(sample):
        if len(sample) - offset < NAL_LENGTH + 1:
            raise InputError(f"{source}: a video sample ends inside a NAL unit's length.")
        (length,) = struct.unpack(">I", sample[offset : offset + NAL_LENGTH])
        end = offset + NAL_LENGTH + length
        if length == 0 or end > len(sample):
            raise InputError(f"{source}: a NAL unit of {length} bytes overruns its sample.")
        units.append(sample[offset + NAL_LENGTH : end])
        offset = end
    return units


def length_prefixed(units: list[bytes]) -> bytes:
    """NAL units joined into one sample, each after its 4-byte length."""
    return b"".join(struct.pack(">I", len(u)) + u for u in units)


def plain_sample(sample: bytes, source: str = "clip") -> bytes:
    """A video sample as the encoder wrote it: filler NAL units dropped (the padding before this
    module), its slices without cabac_zero_words and naming PPS 0."""
    units = [u for u in nal_units(sample, source) if u[0] & 0x1F != FILLER_NAL]
    return length_prefixed(
        [plain_slice(u, source) if u[0] & 0x1F in SLICE_TYPES else u for u in units]
    )


def _avcc_parts(avcc: bytes) -> tuple[bytes, list[bytes], list[bytes], bytes]:
    """An avcC body's head (5 bytes), its SPS and PPS NAL units, and what follows them."""
    at, sps = 6, []
    for _ in range(avcc[5] & 0x1F):
        (n,) = struct.unpack(">H", avcc[at : at + 2])
        sps.append(avcc[at + 2 : at + 2 + n])
        at += 2 + n
    pps, count = [], avcc[at]
    at += 1
    for _ in range(count):
        (n,) = struct.unpack(">H", avcc[at : at + 2])
        pps.append(avcc[at + 2 : at + 2 + n])
        at += 2 + n
    return avcc[:5], sps, pps, avcc[at:]


def avcc_with_pps_ids(avcc: bytes, source: str = "clip") -> bytes:
    """An avcC body whose PPS list is the clip's first PPS once for each id of :data:`PPS_IDS`."""
    head, sps, pps, tail = _avcc_parts(avcc)
    first = unescape(pps[0]) if pps else b""
    if not pps or read_ue(first[1:], 0)[0] != 0:
        raise InputError(f"{source}: the avcC's first picture parameter set is not PPS 0.")
    _, at = read_ue(first[1:], read_ue(first[1:], 0)[1])  # pic_ and seq_parameter_set_id
    if not first[1 + at // 8] >> (7 - at % 8) & 1:  # entropy_coding_mode_flag
        raise InputError(
            f"{source}: CAVLC slices (x264's ultrafast preset); cabac_zero_words need CABAC."
        )
    copies = [escape(with_ue(first, 0, k)) if k else pps[0] for k in PPS_IDS]
    out = head + bytes([0xE0 | len(sps)])
    out += b"".join(struct.pack(">H", len(s)) + s for s in sps)
    out += bytes([len(copies)]) + b"".join(struct.pack(">H", len(p)) + p for p in copies)
    return out + tail


def stsd_with_pps_ids(stsd: bytes, source: str = "clip") -> bytes:
    """A video ``stsd`` body with its ``avcC`` from :func:`avcc_with_pps_ids` (the sample entry's
    and the avcC's sizes written again; the one sample entry starts at byte 8)."""
    at = stsd.find(b"avcC") - 4
    if at < 0 or stsd[12:16] != b"avc1":
        raise InputError(f"{source}: the video track's sample entry is not avc1 with an avcC.")
    (size,) = struct.unpack(">I", stsd[at : at + 4])
    avcc = avcc_with_pps_ids(stsd[at + 8 : at + size], source)
    grow = len(avcc) + 8 - size
    (entry,) = struct.unpack(">I", stsd[8:12])
    out = stsd[:8] + struct.pack(">I", entry + grow) + stsd[12:at]
    return out + struct.pack(">I4s", len(avcc) + 8, b"avcC") + avcc + stsd[at + size :]


__all__ = [
    "CABAC_ZERO_WORD",
    "PPS_IDS",
    "avcc_with_pps_ids",
    "escape",
    "nal_units",
    "padded_slice",
    "plain_sample",
    "plain_slice",
    "reaches",
    "slice_sizes",
    "stsd_with_pps_ids",
    "unescape",
]
