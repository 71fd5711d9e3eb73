"""How much the live page takes and keeps: message size and rate, pages at once, the replay a
page gets, the history a session holds; and the token bucket that limits a page's rate.

The defaults are a pianist's needs several times over: a trill of 20 notes a second is 40
messages, a ten-note chord 20 at once; a page that reconnects resumes within the last 100 s;
an hour of poses is about 60 MB.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class LiveLimits:
    """The live server's caps.

    ``max_message_bytes``: one WebSocket message from a page, bytes (a note is about 100);
    ``messages_per_s`` and ``burst``: a page's steady rate and the most at once (token bucket);
    ``max_sockets``: pages connected at once; ``max_replay_frames``: poses a (re)connecting page
    is sent at most; ``max_poses_kept`` and ``max_notes_kept``: the session's history, frames
    and note events (the oldest are let go; a save holds what is kept).
    """

    max_message_bytes: int = 4096
    messages_per_s: float = 100.0
    burst: int = 200
    max_sockets: int = 16
    max_replay_frames: int = 3000  # 100 s at 30 fps, what the page itself keeps
    max_poses_kept: int = 108_000  # an hour at 30 fps
    max_notes_kept: int = 200_000


#: WebSocket close codes (RFC 6455, 7.4.1) the server ends a page's socket with.
CLOSE_POLICY = 1008  # too many messages
CLOSE_TOO_BIG = 1009  # a message over max_message_bytes (simple_websocket's own close)


class TokenBucket:
    """``rate`` tokens a second up to ``capacity``; :meth:`take` spends one if there is one."""

    def __init__(
        self, rate: float, capacity: int, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.rate, self.capacity, self._clock = float(rate), float(capacity), clock
        self.tokens, self._last = float(capacity), clock()

    def take(self) -> bool:
        """True and one token fewer, or False when the bucket is empty."""
        now = self._clock()
        self.tokens = min(self.capacity, self.tokens + (now - self._last) * self.rate)
        self._last = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True
