"""Which participants deserve a look, and why: the one rule ``/admin`` (the survey's monitor),
``m2p-eval export`` and ``m2p-eval analyze`` (flags.csv) all apply.

It reads ratings in results.csv's shape (a DataFrame, one row a rating of a study clip; every
column but ``participant_id`` and ``rating`` is used when present, as text or numbers), so the
running survey, its export and another tool's file are screened alike. A participant is
flagged, with one :class:`Flag` a reason, for:

- ``checks``: a failed attention check (``checks_failed``; a check reported as not playing
  counts as failed);
- ``same``: the same answer to every clip, over at least ``same_answer_clips`` clips;
- ``early``: answers the server refused as sooner than the clip (``early_ratings``);
- ``before_end``: answers stored before the clip could have ended, by the server's clock
  (``server_watch_s`` shorter than ``clip_s`` by more than the watch tolerance);
- ``fast``: a median answer less than ``fast_answer_s`` after the clip's end, by the server's
  clock (``server_watch_s - clip_s``) over at least ``min_timed_answers`` answers; without the
  server's columns, by the browser's ``response_ms``;
- ``reloads``: more than ``reloads_flagged`` trial pages served again (``page_loads - 1``: a
  reload, Back, another tab; the text says how many were reloads, ``reloads``);
- ``plays``: clips played more often than the study allows (``plays``, ``replays_allowed``);
- ``watched``: clips the browser says were played less than ``watched_fraction`` through, less
  the watch tolerance (``watched_s`` against ``clip_s``, or else the clip's median
  ``watched_s``);
- ``reports``: videos the participant reported as not playing (``clips_reported``);
- ``reading``: the consent and instructions pages passed faster than anyone reads them
  (``consent_s + instructions_s`` under :func:`reading_floor_s` of ``reading_words``);
- ``short``: a completion shorter than its clips and the quickest answers take
  (``completion_s`` under ``clips_answered_s + clips_answered x fast_answer_s``);
- ``download``: more than ``plain_fraction`` of the rated clips fetched whole by a request
  that no media element makes (``clip_plain_requests``: neither a Range header nor
  ``Sec-Fetch-Dest: video``/``audio``), as a script's HTTP client fetches a file.

The limits (:data:`SCREENING`) and why each is where it is:

- ``fast_answer_s = 0.4`` s after the clip's end. Choosing among five answers takes a person at
  least a choice reaction time (about 0.4-0.5 s) after the clip's last frame; the server's
  clock, from serving the trial page to storing the answer, also counts the page's and the
  video's loading, so an honest median is later still. The monitor used to subtract the watch
  tolerance (flagging only medians before -0.1 s), which let through answers given the moment
  the clip ended; the analysis used 0.4 s: 0.4 s it is, for both.
- ``watched_fraction = 1.0`` less ``WATCH_TOLERANCE_S`` (0.5 s): the paper's raters watch each
  clip whole, the survey's ``min_watch_fraction`` is 1.0 by default and its server refuses an
  answer before ``duration x fraction - WATCH_TOLERANCE_S``; the same tolerance absorbs the
  browser's coarse ``timeupdate`` clock. The analysis' former 90 % let a tenth of a clip go
  unseen.
- ``reloads_flagged = 3``: a reload or two come from a stalled video, a phone's locked screen or
  a flaky network; more than three is a pattern (the monitor's limit; the analysis used to flag
  any reload).
- ``same_answer_clips = 4`` and ``min_timed_answers = 3``: below these a same answer or a median
  says little (both limits were already shared or the monitor's).
- ``reading_wpm = 600`` words a minute, ``reading_cpm = 1200`` characters a minute for
  :data:`CHARACTER_LANGUAGES`: about 2.5 times the average silent reading speed (English 238
  words a minute, Brysbaert 2019; Japanese roughly 400-600 characters a minute), where reading
  becomes skimming. The default texts (consent and instructions bodies, counted by
  :func:`reading_units` when the survey starts) are 161 words in English, 351 characters in
  Japanese: floors of 16.1 s and 17.6 s, close to each other for the same content. The two
  pages are added up, so a slow reader of one page may be quick on the other.
- ``short``: the least time an honest participant can take, not a fraction of /admin's
  expected length (a planning figure of 6 s an answer and 2 minutes of setup: a third of it
  flags honest people in a study of 1 s clips and misses bots in one of 20 s clips). Under the
  watch check the player unlocks the answers at the clip's end, so every answered clip costs
  its length plus a choice reaction time (``fast_answer_s``); the reading pages have their own
  rule and are not counted here.
- ``plain_fraction = 0.5``: a ``<video>`` (and the preload of the next one) is fetched with
  ``Range: bytes=0-`` by the browsers' media stacks; a script's HTTP client sends a plain GET.
  Measured for Chromium by the crowd test (tests/survey/test_crowd.py: no honest participant
  has a plain request); Firefox and WebKit are not yet measured here (test_replays.py drives
  them and is where to assert it). A participant who saves one clip with "Save video as" is
  not flagged for it; one whose every clip came plainly is.
  A script that sends ``Range: bytes=0-`` is not caught by this rule (the others still see
  its pace).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from m2p_eval.study.schema import WATCH_TOLERANCE_S

if TYPE_CHECKING:  # pandas is imported where the rules run: the limits stay light to import
    import pandas as pd

#: The reasons, in the order a participant's are listed; each is a ``flag_<key>`` admin text.
FLAG_KEYS = (
    "checks",
    "same",
    "early",
    "before_end",
    "fast",
    "reloads",
    "plays",
    "watched",
    "reports",
    "reading",
    "short",
    "download",
)
#: Languages read by characters rather than words: their reading floor counts characters.
CHARACTER_LANGUAGES = ("ja", "zh")


@dataclass(frozen=True)
class Limits:
    """The screening's limits (see the module's docstring for why each is where it is)."""

    fast_answer_s: float = 0.4
    min_timed_answers: int = 3
    watched_fraction: float = 1.0
    watch_tolerance_s: float = WATCH_TOLERANCE_S
    same_answer_clips: int = 4
    reloads_flagged: int = 3
    reading_wpm: float = 600.0
    reading_cpm: float = 1200.0
    plain_fraction: float = 0.5


#: The limits /admin, export and analyze apply.
SCREENING = Limits()


@dataclass(frozen=True)
class Flag:
    """One reason to look at a participant: ``key`` (``flag_<key>`` in the admin texts),
    ``values`` (what those texts show) and ``text`` (the reason in English, for flags.csv)."""

    key: str
    values: dict[str, object] = field(default_factory=dict)
    text: str = ""


def natural_key(text: str) -> list:
    """A sort key that orders "p2" before "p10".

    >>> sorted(["p10", "p2", "p1"], key=natural_key)
    ['p1', 'p2', 'p10']
    """
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", str(text))]


def results_frame(text: str) -> pd.DataFrame:
    """A results.csv's text (its provenance lines aside) as the rules read it: every value a
    string, empty cells empty (what /admin and export screen)."""
    import io

    import pandas as pd

    from m2p_eval.provenance import strip_header

    _, body = strip_header(text)
    return pd.read_csv(io.StringIO(body), dtype=str, keep_default_na=False)


def screen(frame: pd.DataFrame, limits: Limits = SCREENING) -> dict[str, list[Flag]]:
    """Each flagged participant's reasons, in :data:`FLAG_KEYS` order; participants in
    natural order ("p2" before "p10"); the unflagged left out.

    >>> import pandas as pd
    >>> ratings = pd.DataFrame({"participant_id": ["a"] * 4 + ["b"] * 4,
    ...                         "rating": [3, 3, 3, 3, 1, 5, 2, 4]})
    >>> {who: [flag.key for flag in flags] for who, flags in screen(ratings).items()}
    {'a': ['same']}
    """
    found: dict[str, list[Flag]] = {}
    for rule in RULES:
        for participant, flag in rule(frame, limits):
            found.setdefault(str(participant), []).append(flag)
    return {p: found[p] for p in sorted(found, key=natural_key)}


def flag_participants(frame: pd.DataFrame, limits: Limits = SCREENING) -> pd.DataFrame:
    """The flagged participants as a table: ``participant_id``, ``reasons`` (in English, "; "
    between them) — analyze's flags.csv.

    >>> import pandas as pd
    >>> ratings = pd.DataFrame({"participant_id": ["a"] * 4, "rating": [3, 3, 3, 3]})
    >>> flag_participants(ratings).to_dict("records")
    [{'participant_id': 'a', 'reasons': 'gave all 4 clips the same answer (3)'}]
    """
    import pandas as pd

    rows = [
        {"participant_id": who, "reasons": "; ".join(flag.text for flag in flags)}
        for who, flags in screen(frame, limits).items()
    ]
    return pd.DataFrame(rows, columns=["participant_id", "reasons"])


def _number(frame: pd.DataFrame, column: str) -> pd.Series:
    """A column as numbers (text from a CSV included; blanks are nan); nan where absent."""
    import pandas as pd

    if column not in frame.columns:
        return pd.Series(float("nan"), index=frame.index)
    return pd.to_numeric(frame[column], errors="coerce")


def _by_participant(frame: pd.DataFrame, values: pd.Series):
    return values.groupby(frame["participant_id"].astype(str), sort=False)


def _checks(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    failed = _by_participant(frame, _number(frame, "checks_failed")).max()
    total = _by_participant(frame, _number(frame, "checks_total")).max()
    for participant, n in failed[failed > 0].items():
        of = "" if math.isnan(total[participant]) else f" of {int(total[participant])}"
        yield participant, Flag("checks", {"n": int(n)}, f"failed {int(n)}{of} attention check(s)")


def _same(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    for participant, ratings in _by_participant(frame, frame["rating"].astype(str)):
        if len(ratings) >= limits.same_answer_clips and ratings.nunique() == 1:
            answer, n = ratings.iloc[0], len(ratings)
            answer = int(answer) if answer.isdigit() else answer  # /admin's JSON: a number
            text = f"gave all {n} clips the same answer ({answer})"
            yield participant, Flag("same", {"answer": answer, "n": n}, text)


def _early(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    tries = _by_participant(frame, _number(frame, "early_ratings")).sum()
    for participant, n in tries[tries > 0].items():
        text = f"tried {int(n)} time(s) to answer before a clip ended (refused)"
        yield participant, Flag("early", {"n": int(n)}, text)


def _after_end_s(frame: pd.DataFrame) -> pd.Series | None:
    """Seconds from the clip's end to the answer by the server's clock; None without it."""
    clip_s = _number(frame, "clip_s")
    if "server_watch_s" not in frame.columns or not (clip_s > 0).any():
        return None
    # to the millisecond results.csv keeps, so 2.400 - 2.000 is 0.4, not 0.39999...
    return (_number(frame, "server_watch_s") - clip_s.where(clip_s > 0)).round(3)


def _before_end(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    after_end = _after_end_s(frame)
    if after_end is None:
        return
    counts = _by_participant(frame, after_end < -limits.watch_tolerance_s).sum()
    for participant, n in counts[counts > 0].items():
        text = f"answered {int(n)} clip(s) before the clip could end (server clock)"
        yield participant, Flag("before_end", {"n": int(n)}, text)


def _fast(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    after_end = _after_end_s(frame)
    clock = "server clock"
    if after_end is None:  # only what the browser reported
        after_end, clock = _number(frame, "response_ms") / 1000, "as the browser reported"
    timed = _by_participant(frame, after_end)
    medians, counts = timed.median(), timed.count()
    browser = _by_participant(frame, _number(frame, "response_ms")).median()
    limit_ms = 1000 * limits.fast_answer_s
    for participant, median in medians.items():
        if counts[participant] < limits.min_timed_answers or not median < limits.fast_answer_s:
            continue
        said = browser[participant]
        beside = (
            ""
            if clock != "server clock" or math.isnan(said)
            else f"; the browser said {said:.0f} ms"
        )
        text = (
            f"answered {1000 * median:.0f} ms after the clip's end (median, {clock}; under "
            f"{limit_ms:.0f} ms{beside})"
        )
        yield participant, Flag("fast", {"s": f"{median:+.1f}"}, text)


def _reloads(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    """Trial pages served again (the server's count, which a script cannot hide), with how many
    of them were reloads (the browser's word: the rest were Back, another tab or a hand-off)."""
    again = _by_participant(frame, (_number(frame, "page_loads") - 1).clip(lower=0)).sum()
    reloads = _by_participant(frame, _number(frame, "reloads").fillna(0)).sum()
    for participant, n in again[again > limits.reloads_flagged].items():
        r = int(min(reloads.get(participant, 0), n))
        text = (
            f"shown {int(n)} trial page(s) again, seeing clips again (server count; {r} of them "
            "reloads, the rest Back, another tab or a hand-off between tabs)"
        )
        yield participant, Flag("reloads", {"n": int(n), "reloads": r}, text)


def _plays(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    allowed = _number(frame, "replays_allowed").fillna(0)
    extra = _by_participant(frame, _number(frame, "plays") > 1 + allowed).sum()
    for participant, n in extra[extra > 0].items():
        text = f"played {int(n)} clip(s) more often than the study allows (the browser's count)"
        yield participant, Flag("plays", {"n": int(n)}, text)


def _watched(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    watched = _number(frame, "watched_s")
    if not watched.notna().any():
        return
    clip_s = _number(frame, "clip_s")
    key = ["stimulus_id"] if "stimulus_id" in frame.columns else ["piece", "condition"]
    typical = watched.groupby([frame[c] for c in key]).transform("median")
    length = clip_s.where(clip_s > 0, typical)
    short = watched < (limits.watched_fraction * length - limits.watch_tolerance_s).round(3)
    counts = _by_participant(frame, short).sum()
    fraction = f"{limits.watched_fraction:.0%}"
    for participant, n in counts[counts > 0].items():
        text = f"watched {int(n)} clip(s) less than {fraction} through (the browser's count)"
        yield participant, Flag("watched", {"n": int(n), "fraction": fraction}, text)


def _reports(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    reported = _by_participant(frame, _number(frame, "clips_reported")).max()
    for participant, n in reported[reported > 0].items():
        text = f"reported {int(n)} video(s) as not playing"
        yield participant, Flag("reports", {"n": int(n)}, text)


def reading_units(text: str, language: str) -> int:
    """The words of a page's text; in :data:`CHARACTER_LANGUAGES`, its characters (spaces and
    punctuation left out).

    >>> reading_units("Press play, then answer.", "en"), reading_units("再生を押す。", "ja")
    (4, 5)
    """
    if language in CHARACTER_LANGUAGES:
        return sum(ch.isalnum() for ch in text)
    return len(re.findall(r"\w+(?:['’]\w+)*", text))


def reading_floor_s(words: float, language: str, limits: Limits = SCREENING) -> float:
    """The fewest seconds in which ``words`` (:func:`reading_units`) can be read."""
    per_minute = limits.reading_cpm if language in CHARACTER_LANGUAGES else limits.reading_wpm
    return 60.0 * words / per_minute


def _first(frame: pd.DataFrame, column: str):
    """Each participant's first value of a column they repeat on every row (numbers)."""
    return _by_participant(frame, _number(frame, column)).first()


def _reading(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    if "reading_words" not in frame.columns:
        return
    read = _first(frame, "consent_s") + _first(frame, "instructions_s")
    words = _first(frame, "reading_words")
    language = frame.groupby(frame["participant_id"].astype(str), sort=False)["language"].first()
    for participant, seconds in read.items():
        if math.isnan(seconds) or math.isnan(words[participant]):
            continue
        floor = reading_floor_s(words[participant], str(language[participant]), limits)
        if seconds < floor:
            text = (
                f"spent {seconds:.1f} s on the consent and instructions ({int(words[participant])}"
                f" words; the fastest reading takes {floor:.1f} s)"
            )
            yield participant, Flag("reading", {"s": f"{seconds:.1f}", "n": f"{floor:.0f}"}, text)


def _short(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    if "completion_s" not in frame.columns:
        return
    took = _first(frame, "completion_s")
    least = _first(frame, "clips_answered_s") + limits.fast_answer_s * _first(
        frame, "clips_answered"
    )
    for participant, seconds in took[took < least.round(3)].items():
        text = (
            f"completed in {seconds:.1f} s, under the {least[participant]:.1f} s its clips and "
            "the quickest answers take"
        )
        yield (
            participant,
            Flag("short", {"s": f"{seconds:.0f}", "n": f"{least[participant]:.0f}"}, text),
        )


def _download(frame: pd.DataFrame, limits: Limits) -> Iterator[tuple[str, Flag]]:
    plain = _by_participant(frame, _number(frame, "clip_plain_requests") > 0)
    share, counts = plain.mean(), plain.sum()
    for participant in share[share > limits.plain_fraction].index:
        n = int(counts[participant])
        text = f"fetched {n} clip(s) whole by a request no browser's player makes"
        yield participant, Flag("download", {"n": n}, text)


#: The rules, in :data:`FLAG_KEYS` order.
RULES = (
    _checks,
    _same,
    _early,
    _before_end,
    _fast,
    _reloads,
    _plays,
    _watched,
    _reports,
    _reading,
    _short,
    _download,
)
