"""Where a study's files live, relative to its study file.

A study file ``study.toml`` has a workspace, its folder::

    study.toml
    stimuli/   clips (<stimulus_id>.mp4), manifest.csv, index.html   (m2p-eval render)
    survey/    survey.sqlite, the default database                  (m2p-eval serve)

Every stage asks this module for those paths; a command-line option may name another folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from pathlib import Path

STIMULI_DIR = "stimuli"
SURVEY_DIR = "survey"
MANIFEST_NAME = "manifest.csv"
DATABASE_NAME = "survey.sqlite"


@dataclass(frozen=True)
class Workspace:
    """The folders and files of one study, from its study file's path."""

    study_path: Path

    @classmethod
    def of(cls, study_path: str | PathLike[str]) -> Workspace:
        return cls(Path(study_path))

    @property
    def root(self) -> Path:
        """The study file's folder: paths in the study file are relative to it."""
        return self.study_path.parent

    def stimuli_dir(self, override: str | PathLike[str] | None = None) -> Path:
        """The rendered clips' folder: ``override`` if given, else ``stimuli/`` beside the study."""
        return Path(override) if override else self.root / STIMULI_DIR

    def manifest(self, stimuli_dir: str | PathLike[str] | None = None) -> Path:
        """The stimulus manifest in the clips' folder."""
        return self.stimuli_dir(stimuli_dir) / MANIFEST_NAME

    @property
    def database(self) -> Path:
        """The survey's default SQLite file, ``survey/survey.sqlite`` beside the study."""
        return (self.root / SURVEY_DIR / DATABASE_NAME).resolve()

    @property
    def database_url(self) -> str:
        """The survey's default database as an SQLAlchemy URL."""
        return f"sqlite:///{self.database}"
