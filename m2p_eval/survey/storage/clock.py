"""The survey's clock and its time stamps.

Every rule that depends on time (a clip watched long enough, a participant dropped or no longer
counted, a sign-in window, a pause's length) reads the :class:`Store`'s clock, never the wall
clock itself, so that tests move a :class:`ManualClock` instead of sleeping. Stamps are UTC ISO
8601 text to the millisecond, ``2026-12-17T05:55:00.000Z``, which sorts as time does.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime, timedelta, timezone

#: A clock: called, it says what time it is (an aware UTC datetime).
Clock = Callable[[], datetime]


def system_clock() -> datetime:
    """The wall clock, in UTC."""
    return datetime.now(timezone.utc)


class ManualClock:
    """A clock that stands still until moved (for tests and simulations)."""

    def __init__(self, start: datetime | None = None) -> None:
        self.time = start or datetime(2026, 1, 5, 9, 0, tzinfo=timezone.utc)

    def __call__(self) -> datetime:
        return self.time

    def advance(self, seconds: float) -> None:
        """Move the clock ``seconds`` on."""
        self.time += timedelta(seconds=seconds)


def stamp(moment: datetime) -> str:
    """``moment`` as a stored stamp (UTC, to the millisecond)."""
    text = moment.astimezone(timezone.utc).isoformat(timespec="milliseconds")
    return text.replace("+00:00", "Z")


def now(clock: Clock) -> str:
    """The stamp of ``clock``'s time (no default: the store's clock, never the wall clock by
    accident)."""
    return stamp(clock())


def stamp_before(seconds: float, clock: Clock) -> str:
    """The stamp of ``seconds`` before ``clock``'s time."""
    return stamp(clock() - timedelta(seconds=seconds))


def seconds_between(start: str, end: str) -> float:
    """Seconds from one stamp to another."""
    parse = datetime.fromisoformat
    return (parse(end.replace("Z", "+00:00")) - parse(start.replace("Z", "+00:00"))).total_seconds()
