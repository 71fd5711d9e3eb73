"""Every seeded random choice of a study, from one derivation: the order of its clips, its
excerpts, its practice clips and attention checks, their arrangements and their moments.

A choice's generator is NumPy's ``default_rng`` seeded by the first 8 bytes (read
little-endian) of the SHA-256 of a key: the key's parts (the study's name and seed, then what
the choice is for) joined by a separator, UTF-8 encoded. The same study gives the same choices
on every machine, and each purpose draws on its own stream, so adding a piece, a participant or
a check moves nothing else.

The separator is ``"\\x00"`` (:func:`study_rng`), except for the excerpts, which have always
joined the seed and the piece with ``":"`` (:func:`excerpt_rng`); both are kept, since a new
derivation would move every study's excerpts.
"""

from __future__ import annotations

import hashlib

import numpy as np

#: What joins a key's parts (a character no study name, id or purpose holds).
SEPARATOR = "\x00"


def key_digest(*parts: object, separator: str = SEPARATOR) -> bytes:
    """SHA-256 (32 bytes) of ``parts`` (each as ``str``) joined by ``separator``, UTF-8."""
    return hashlib.sha256(separator.join(str(part) for part in parts).encode()).digest()


def seeded_rng(*parts: object, separator: str = SEPARATOR) -> np.random.Generator:
    """The generator of the key ``parts``: seeded by its digest's first 8 bytes, little-endian."""
    digest = key_digest(*parts, separator=separator)
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def study_rng(study_name: str, seed: int, *purpose: str) -> np.random.Generator:
    """The generator of one of a study's choices: ``purpose`` says which (``"extras"``,
    ``"sound"``, ``"pieces"``, a participant's id)."""
    return seeded_rng(study_name, seed, *purpose)


def study_hex(study_name: str, seed: int, *purpose: str, digits: int = 16) -> str:
    """The first ``digits`` hex digits of a study key's digest (a participant id derived from a
    Prolific id): the key of :func:`study_rng`, as text."""
    return key_digest(study_name, seed, *purpose).hex()[:digits]


def excerpt_rng(seed: int, piece: str, purpose: str = "") -> np.random.Generator:
    """The generator of a piece's excerpt: the key is ``"<seed>:<piece>"``, with
    ``"\\x00<purpose>"`` after the piece for a practice or check clip's stretch. The study's name
    is not in it (so two studies of one seed cut the same excerpts), as it never was."""
    return seeded_rng(seed, piece if not purpose else f"{piece}{SEPARATOR}{purpose}", separator=":")


def item_rng(item_id: str) -> np.random.Generator:
    """The generator of an item's own choices (when a check's instruction shows, one moment for
    all its languages): seeded by the item's hex id (:func:`~m2p_eval.study.ids.derived_id`)
    read as an integer; the id is itself keyed by the study's name and seed."""
    return np.random.default_rng(int(item_id, 16))
