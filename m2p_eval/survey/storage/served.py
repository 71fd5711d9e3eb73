"""What the server has sent of each participant's clips: byte ranges, kept per trial as a
compact interval set, so that a rating can require that every byte of its clip was served.

Conventions: ranges are half-open ``[start, stop)`` in bytes; the set is stored as text,
``"<clip id>:<start>-<stop>,..."`` (the file's id, so a check's other language version starts
again), sorted and merged, in the trial's ``clip_bytes_served``. When the union first covers
the whole file, ``clip_served_at`` is stamped and later requests write nothing more.
"""

from __future__ import annotations

import sqlalchemy as sa

from m2p_eval.survey.storage.engine import StoreBase
from m2p_eval.survey.storage.tables import trials

Ranges = list[tuple[int, int]]
#: Tries of the compare-and-swap write before a concurrent request's record is left to it.
SWAP_TRIES = 8
#: The most separate ranges kept for one clip: a player asks for a few; a script that asks for
#: thousands of scattered bytes has the rest left unrecorded (its row and time stay small).
MAX_RANGES = 64


def parse_ranges(text: str, file_id: str) -> Ranges:
    """The ranges stored in ``text`` for the file ``file_id`` (none for another file)."""
    held, _, ranges = text.partition(":")
    if held != file_id or not ranges:
        return []
    return [(int(a), int(b)) for a, b in (part.split("-") for part in ranges.split(","))]


def format_ranges(file_id: str, ranges: Ranges) -> str:
    return f"{file_id}:" + ",".join(f"{a}-{b}" for a, b in ranges)


def merged(ranges: Ranges, start: int, stop: int) -> Ranges:
    """``ranges`` with ``[start, stop)`` added: sorted, touching and overlapping ones joined."""
    out: Ranges = []
    for a, b in sorted([*ranges, (start, stop)]):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def covers(ranges: Ranges, size: int) -> bool:
    """Whether the merged ``ranges`` hold every byte of a ``size``-byte file."""
    return size > 0 and len(ranges) == 1 and ranges[0][0] == 0 and ranges[0][1] >= size


class ClipServing(StoreBase):
    """The record of clip bytes served, and downloads counted, per participant's trial."""

    def clip_served(
        self,
        participant_id: str,
        item_id: str,
        file_id: str,
        start: int,
        stop: int,
        size: int,
        download: bool = False,
        plain: bool = False,
    ) -> None:
        """Record that bytes ``[start, stop)`` of the ``size``-byte file ``file_id`` (the trial
        ``item_id``'s clip, or a check's version) went to the participant, and count a
        ``download`` (from the first byte) and a ``plain`` request (no Range header, the whole file
        answered: no browser's player asks so). One read, and one write until the file is whole
        (and for each plain request)."""
        where = sa.and_(trials.c.participant_id == participant_id, trials.c.clip_id == item_id)
        for _ in range(SWAP_TRIES):
            with self.engine.begin() as conn:
                row = conn.execute(
                    sa.select(trials.c.clip_bytes_served, trials.c.clip_served_at).where(where)
                ).first()
                if row is None or (row.clip_served_at is not None and not download and not plain):
                    return  # not this participant's clip, or whole already (no write)
                old = row.clip_bytes_served
                values: dict[str, object] = {}
                if row.clip_served_at is None:
                    ranges = merged(parse_ranges(old, file_id), start, stop)
                    if len(ranges) <= MAX_RANGES:
                        values["clip_bytes_served"] = format_ranges(file_id, ranges)
                    if covers(ranges, size):
                        values["clip_served_at"] = self.now()
                if plain:
                    values["clip_plain_requests"] = trials.c.clip_plain_requests + 1
                if download:  # a start or a restart (the preload of the next clip too)
                    values["clip_downloads"] = trials.c.clip_downloads + 1
                    values["clip_first_requested_at"] = sa.func.coalesce(
                        trials.c.clip_first_requested_at, self.now()
                    )
                if not values:
                    return
                # compare and swap: a concurrent request's ranges are never written over
                swapped = conn.execute(
                    sa.update(trials)
                    .where(where, trials.c.clip_bytes_served == old)
                    .values(**values)
                )
                if swapped.rowcount:
                    return
