"""What the survey refuses, as domain errors: the store and the views raise them, and the web
layer alone turns each into an HTTP status (``survey.web.STATUS``) and, for the page's script,
its ``kind`` in the JSON answer. The message is one sentence for a person."""

from __future__ import annotations


class SurveyRefusal(Exception):
    """A request the survey does not accept; ``kind`` names the reason for machines."""

    kind = "refused"


class InvalidRequest(SurveyRefusal):
    """A field of the request is missing or out of its range."""

    kind = "invalid"


class UnknownParticipant(SurveyRefusal):
    """No participant is signed in, or the id names nobody."""

    kind = "unknown_participant"


class WrongClip(SurveyRefusal):
    """The clip named is not the participant's at that position."""

    kind = "wrong_clip"


class OutOfOrder(SurveyRefusal):
    """Not the participant's current trial (rated elsewhere, a stale tab, a pause)."""

    kind = "out_of_order"


class AlreadyRated(SurveyRefusal):
    """The trial holds another answer already; the first one is kept."""

    kind = "already_rated"


class TooEarly(SurveyRefusal):
    """A rating sooner than the clip could have been watched: ``wait_s`` seconds too soon."""

    kind = "too_early"

    def __init__(self, wait_s: float) -> None:
        super().__init__("please watch the whole clip before you answer.")
        self.wait_s = wait_s


class ClipNotServed(TooEarly):
    """A rating of a clip whose every byte the server has not yet sent to the participant: as
    a too-early answer, the page asks them to watch it (``wait_s`` before they may try again)."""

    kind = "clip_not_served"

    def __init__(self, wait_s: float = 1.0) -> None:
        super().__init__(wait_s)


class ReportsUsedUp(SurveyRefusal):
    """The participant has made every "the video does not play" report allowed."""

    kind = "reports_used_up"


class RateLimited(SurveyRefusal):
    """Too many wrong tries from one address within a while (the admin sign-in)."""

    kind = "rate_limited"

    def __init__(self, window_s: float) -> None:
        super().__init__(f"too many tries; try again in {window_s / 60:.0f} minutes.")
        self.window_s = window_s


class EnrolmentClosed(SurveyRefusal):
    """The study has all the participants it asked for (``max_participants``)."""

    kind = "study_full"

    def __init__(self, message: str = "the study has all the participants it needs.") -> None:
        super().__init__(message)
