"""Ids that reveal nothing: stimulus ids and every other id the study derives.

An id is HMAC-SHA256 of its parts keyed by the study's name and seed, cut to 12 hex digits: the
same study gives the same ids (reproducible), and without the seed nobody can tell from an id
which piece or condition it is. A stimulus id's parts are the piece and the condition.
"""

from __future__ import annotations

import hashlib
import hmac
import re

#: The paper's two conditions, in the order the study file and the reports list them: a study
#: file may name others (several generated systems, each with its checkpoint).
CONDITIONS = ("human", "generated")
#: The recorded motion's condition; every other condition is a generated system.
RECORDED = "human"
#: A condition's name: a letter, then letters, digits, ``_`` or ``-`` (at most 32 characters).
CONDITION_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,31}")


def keyed_id(key: bytes, *parts: str) -> str:
    """The first 12 hex digits of HMAC-SHA256(``key``, ``parts`` joined by ``"\\x00"``)."""
    return hmac.new(key, "\x00".join(parts).encode(), hashlib.sha256).hexdigest()[:12]


def derived_id(study_name: str, seed: int, *parts: str) -> str:
    """A 12-hex-digit id of ``parts``, keyed by the study's name and seed."""
    return keyed_id(f"{study_name}\x00{seed}".encode(), *parts)


def stimulus_id(study_name: str, seed: int, piece: str, condition: str) -> str:
    """The id of one piece's clip in one condition (the clip's file is ``<id>.mp4``)."""
    return derived_id(study_name, seed, piece, condition)
