"""The study contract: the study file, its workspace, stimulus ids, conditions and the manifest.

Every stage after the model reads a study through this package and nothing else: ``render``
(the stimuli), ``serve`` and ``export`` (the survey) and the demo. The study file's keys are in
``docs/formats.md``.
"""

from m2p_eval.study.ids import CONDITION_NAME, CONDITIONS, RECORDED, derived_id, stimulus_id
from m2p_eval.study.initialize import NewStudy, PieceChoice, init_study
from m2p_eval.study.manifest import (
    ManifestRow,
    check_clips,
    clip_path,
    read_manifest,
    write_manifest,
)
from m2p_eval.study.schema import (
    RATING_LABELS,
    AttentionCheck,
    Question,
    Study,
    StudyPiece,
    SurveySettings,
    read_study,
)
from m2p_eval.study.workspace import Workspace
from m2p_eval.study.writer import study_text, write_study

__all__ = [
    "CONDITION_NAME",
    "CONDITIONS",
    "RECORDED",
    "RATING_LABELS",
    "AttentionCheck",
    "ManifestRow",
    "NewStudy",
    "PieceChoice",
    "Question",
    "Study",
    "StudyPiece",
    "SurveySettings",
    "Workspace",
    "check_clips",
    "clip_path",
    "derived_id",
    "init_study",
    "read_manifest",
    "read_study",
    "stimulus_id",
    "study_text",
    "write_manifest",
    "write_study",
]
