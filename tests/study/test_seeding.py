"""The one derivation of a study's seeded choices, against a recomputation written out here
(``struct`` rather than ``int.from_bytes``, the key's bytes spelt by hand)."""

from __future__ import annotations

import hashlib
import struct

import numpy as np

from m2p_eval.study.seeding import (
    excerpt_rng,
    item_rng,
    key_digest,
    seeded_rng,
    study_hex,
    study_rng,
)


def by_hand(key: bytes) -> np.random.Generator:
    """NumPy's generator seeded by the first 8 bytes of SHA-256(key), as an unsigned
    little-endian 64-bit integer."""
    (seed,) = struct.unpack("<Q", hashlib.sha256(key).digest()[:8])
    return np.random.default_rng(seed)


def same_stream(a: np.random.Generator, b: np.random.Generator) -> bool:
    return np.array_equal(a.integers(0, 2**62, 20), b.integers(0, 2**62, 20))


def test_a_study_choice_is_keyed_by_name_seed_and_purpose_joined_by_nul():
    key = b"tiny\x007\x00extras"
    assert key_digest("tiny", 7, "extras") == hashlib.sha256(key).digest()
    assert same_stream(study_rng("tiny", 7, "extras"), by_hand(key))
    assert same_stream(seeded_rng("tiny", 7, "extras"), by_hand(key))
    participant = b"tiny\x007\x00ab12cd34ef56ab78"
    assert same_stream(study_rng("tiny", 7, "ab12cd34ef56ab78"), by_hand(participant))


def test_every_part_of_the_key_moves_the_stream():
    base = study_rng("tiny", 7, "sound").integers(0, 2**62, 5)
    for other in (("tinY", 7, "sound"), ("tiny", 8, "sound"), ("tiny", 7, "extras")):
        assert not np.array_equal(study_rng(*other).integers(0, 2**62, 5), base)


def test_participant_ids_from_prolific_are_the_keys_first_hex_digits():
    key = b"tiny\x007\x00prolific\x00PID-1"
    assert study_hex("tiny", 7, "prolific", "PID-1") == hashlib.sha256(key).hexdigest()[:16]
    assert len(study_hex("tiny", 7, "x", digits=12)) == 12


def test_excerpts_keep_their_own_key_seed_colon_piece():
    assert same_stream(excerpt_rng(7, "A_P01"), by_hand(b"7:A_P01"))
    assert same_stream(excerpt_rng(7, "A_P01", "check1"), by_hand(b"7:A_P01\x00check1"))
    assert not same_stream(excerpt_rng(7, "A_P01"), by_hand(b"7\x00A_P01"))  # not study_rng's


def test_an_items_generator_is_seeded_by_its_hex_id():
    assert same_stream(item_rng("0a1b2c3d4e5f"), np.random.default_rng(0x0A1B2C3D4E5F))
