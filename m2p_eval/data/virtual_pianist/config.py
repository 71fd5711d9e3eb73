"""The virtual pianist's configuration (:class:`SynthConfig`) and its seeded random streams.

Every random draw comes from ``np.random.default_rng([seed, stream, performer, piece, take])``,
the stream one of the ``STREAM_*`` numbers below, so a configuration always writes the same bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GENERATOR = "m2p-eval virtual pianist"

# Random streams: the first number after the seed in every generator's seed sequence.
STREAM_METRES, STREAM_PIECE, STREAM_TAKES, STREAM_PERFORMANCE, STREAM_MOTION = range(5)
STREAM_PERFORMER = 5


@dataclass(frozen=True)
class SynthConfig:
    """How big a virtual-pianist data set to write, and the seed that fixes every draw.

    ``bars`` is the inclusive range of bars a piece; ``takes_min``-``takes_max`` (inclusive)
    takes per performer and piece; ``fps`` frames a second; ``width`` x ``height`` the camera
    frame in pixels.
    """

    performers: int = 2
    pieces: int = 8
    takes_min: int = 3
    takes_max: int = 5
    bars: tuple[int, int] = (16, 24)
    seed: int = 0
    fps: float = 30.0
    width: int = 720
    height: int = 480

    def __post_init__(self) -> None:
        object.__setattr__(self, "bars", tuple(int(b) for b in self.bars))
        problems = []
        if not 1 <= self.performers <= 702:
            problems.append(f"performers is {self.performers}; expected 1 to 702")
        if not 1 <= self.pieces <= 999:
            problems.append(f"pieces is {self.pieces}; expected 1 to 999")
        if not 1 <= self.takes_min <= self.takes_max:
            problems.append(
                f"takes_min, takes_max are {self.takes_min}, {self.takes_max}; "
                "expected 1 <= takes_min <= takes_max"
            )
        if len(self.bars) != 2 or not 1 <= self.bars[0] <= self.bars[1]:
            problems.append(f"bars is {self.bars}; expected (lowest, highest) with 1 <= lowest")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            problems.append(f"seed is {self.seed!r}; expected a non-negative integer")
        if not (math.isfinite(self.fps) and self.fps > 0):
            problems.append(f"fps is {self.fps}; expected a positive number of frames a second")
        if not (self.width >= 16 and self.height >= 16):
            problems.append(f"the frame is {self.width} x {self.height}; expected at least 16 px")
        if problems:
            raise ValueError("Invalid SynthConfig: " + "; ".join(problems) + ".")


#: The default data set: 2 performers x 8 pieces x 3-5 takes, seed 0.
DEFAULT_CONFIG = SynthConfig()
