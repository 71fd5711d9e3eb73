"""The survey application's state: what every view needs, typed, kept in ``app.extensions``."""

from __future__ import annotations

from dataclasses import dataclass

from flask import Flask, current_app

from m2p_eval.survey.config import SurveyConfig
from m2p_eval.survey.storage import Store

#: The key of :class:`SurveyState` in ``app.extensions``.
EXTENSION = "m2p_survey"


@dataclass(frozen=True)
class SurveyState:
    """One study's survey: its settings, its store and the experimenter's token."""

    config: SurveyConfig
    store: Store
    admin_token: str
    #: The database's URL as shown to the experimenter (password hidden).
    database: str
    #: Per-condition means shown on the admin page from the start (``--show-means``).
    show_means: bool = False


def survey_state(app: Flask | None = None) -> SurveyState:
    """The state of ``app`` (by default the application handling the current request)."""
    return (app or current_app).extensions[EXTENSION]
