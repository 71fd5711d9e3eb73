"""The :class:`Store`: every read and write of the survey, each one transaction, put together
from the store's parts (one module a concern)."""

from __future__ import annotations

from m2p_eval.survey.storage.admin import AdminRecords
from m2p_eval.survey.storage.enrolment import Enrolment
from m2p_eval.survey.storage.progress import Progress
from m2p_eval.survey.storage.queries import Queries
from m2p_eval.survey.storage.served import ClipServing
from m2p_eval.survey.storage.study import StudyRecords


class Store(StudyRecords, Enrolment, Progress, ClipServing, AdminRecords, Queries):
    """Every read and write of the survey, each one transaction: ``Store(engine, clock)``.

    The clock (:mod:`~m2p_eval.survey.storage.clock`; the wall clock by default) times every
    rule: when a trial was served and rated, who is still counted, sign-in windows, pauses.
    """
