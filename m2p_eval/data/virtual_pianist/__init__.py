"""A seeded, synthetic "virtual pianist": MIDI, beats and upper-body poses shaped like MIDI2Pose's data.

No public data set pairs MIDI with a pianist's body poses, so this module writes one whose motion
carries, on purpose, each effect the MIDI2Pose paper measures: the metre moves the head and torso
in a way the piano roll cannot show (so beat features help a model), and two performers move
differently enough that a model of one fits the other worse. Nothing here is a human performance;
every file written says so.

Conventions: times in seconds, frame ``k`` at ``k / fps``; pixels of a 720 x 480 reference frame
(x right, y down; other frame sizes are the same picture scaled uniformly and centred); pitches
are MIDI numbers; a "beat" is the metre's beat (a dotted quarter in 6/8).

Pieces (shared by every performer, as in ASAP: one piece, several pianists)
    A metre of 2/4, 3/4, 4/4 or 6/8 (assigned round-robin in a seeded order, so every metre
    occurs), a nominal tempo of 60-140 beats a minute, a key (any tonic, major or natural minor),
    ``bars`` bars in 4-bar phrases. Right hand: a melody, a random walk in the scale within
    60-84, each beat's rhythm drawn from a small set of patterns (on any beat alike). Left hand:
    on every beat the same figure, a bass note (36-47) and a broken or block triad (48-59). The
    harmony changes on every beat (a new degree each beat, never the previous one), so neither
    the onsets nor the pitch classes of the roll tell a downbeat from another beat; the only
    metric cues are velocity (not in the roll) and the phrase-final ritardando (a deviation,
    noted: it marks phrase ends, every 4 bars, by timing alone).
Takes ("different nuances")
    Per take: a tempo factor (0.9-1.1), rubato (three slow sinusoids of the beat duration, 1-4 %
    each, plus a ritardando of 10-30 % growing through the last bar of each phrase), a velocity
    level (55-80) with a hairpin over each phrase (6-14) and a small downbeat accent (+6), an
    articulation factor (0.55-0.98 of the written duration), onset jitter (sd 10 ms, at most
    25 ms) and an expressive intensity (0.75-1.25) that scales the expressive motion below.
    The MIDI's tempo map has one tempo a beat, so the file's own beats (time signature + tempo
    map) are the performed beats; the beat file lists the same times (rounded to the us).
Motion (a virtual camera above and behind the pianist)
    The keyboard runs across the lower frame, pitch ``p`` at ``x = 360 + 7 (p - 60)`` px, keys at
    y ~ 390 px. Each wrist moves once a beat, on a minimum-jerk path of ``move_s``, to the mean
    key x of the notes its hand plays in that beat (right hand: the melody; left: the figure),
    arriving ``anticipation_s`` before the beat's first onset, so the model must look ahead. A
    move never starts before the previous beat's first onset; with no time left it arrives
    halfway between the two onsets. (A deviation from "once a note": with notes 0.1-0.2 s apart
    a wrist could not both be over each key when it strikes it and arrive 0.25 s before the
    next; a hand spans a beat's notes instead.) A wrist lifts
    before louder notes (up to ``wrist_lift_px``, peaking 0.12 s ahead) and a little while it
    travels (6 % of the distance). Elbows come from two-link inverse kinematics (upper arm,
    forearm), bent outwards; shoulders ride on the torso.
    The torso is a rod from the seat to the neck with a posture tilt; it sways sideways
    (``sway_px`` at the neck, period ``sway_period_bars``, phase-locked to the bars). The metre:
    a nod (head y down by ``nod_px``, neck by half of it, so the head also comes forward)
    peaking ``nod_lag_s`` after each downbeat, and a lift (``last_beat_lift_px`` up) on each
    bar's last beat, Gaussian in time with sd 0.3 beat - the largest head motion. Phrases: a
    lean of ``phrase_lean_px`` at each 4-bar boundary (rising over 0.5 beat, recovering over 2
    beats). Noise: a slow drift of the torso (three sinusoids, 0.02-0.12 Hz, ~2 px rms) and of
    each wrist (~1 px), and 1 px (sd) measurement jitter on every coordinate.
Performers
    A and B have fixed, documented styles (:data:`PERFORMER_A`, :data:`PERFORMER_B`): A is
    larger, broad-shouldered and long-necked, nods on the downbeat, anticipates by 0.12 s and
    sways little; B is smaller with narrower shoulders and a shorter neck, leans 0.15 s after
    the downbeat, anticipates by 0.25 s and sways 2.5 times as much. Per-take normalisation
    (mean x, mean y, one pooled std) removes position and overall size; the proportions,
    posture, timing and amplitudes that differ survive it. Performers C, D, ... are drawn from
    ranges spanning A and B.

Every random draw comes from ``np.random.default_rng([seed, stream, performer, piece, take])``,
so a configuration always writes the same bytes.

Modules, in the order a take is made: ``config`` (:class:`SynthConfig`, the random streams),
``performers``, ``pieces``, ``takes``, ``motion`` and ``dataset`` (the files written).
"""

from m2p_eval.data.virtual_pianist.config import GENERATOR, SynthConfig
from m2p_eval.data.virtual_pianist.dataset import synthesize_dataset
from m2p_eval.data.virtual_pianist.motion import key_x_px, take_motion
from m2p_eval.data.virtual_pianist.performers import (
    PERFORMER_A,
    PERFORMER_B,
    PerformerStyle,
    performer_name,
    performer_styles,
)
from m2p_eval.data.virtual_pianist.pieces import Piece, compose_piece
from m2p_eval.data.virtual_pianist.takes import Take, perform

__all__ = [
    "GENERATOR",
    "PERFORMER_A",
    "PERFORMER_B",
    "PerformerStyle",
    "Piece",
    "SynthConfig",
    "Take",
    "compose_piece",
    "key_x_px",
    "perform",
    "performer_name",
    "performer_styles",
    "synthesize_dataset",
    "take_motion",
]
