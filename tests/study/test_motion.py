"""Each stimulus clip's motion from the study, without drawing: the rows and poses that
``render`` draws and ``analyze --study`` measures (that they are render's very poses, byte for
byte, is what tests/stimuli/test_render.py's clips and the demo's measures rely on)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from m2p_eval.errors import InputError
from m2p_eval.study import read_study, stimulus_id
from m2p_eval.study.motion import PieceMotion, load_checkpoints, stimulus_motions
from tests.conftest import small_study_copy


@pytest.fixture(scope="module")
def study(tmp_path_factory, small_study_template):
    return read_study(small_study_copy(small_study_template, tmp_path_factory.mktemp("motion")))


def test_each_stimulus_shows_its_excerpts_frames_of_its_conditions_motion(study):
    motions = stimulus_motions(study)
    assert [(row.piece, row.condition) for row, _ in motions] == [
        (piece.piece_id, condition) for piece in study.pieces for condition in study.conditions
    ]
    for row, poses in motions:
        assert row.stimulus_id == stimulus_id(study.name, study.seed, row.piece, row.condition)
        assert row.file == f"{row.stimulus_id}.mp4" and row.sha256 == ""
        assert poses.shape == (study.clip_frames, 8, 2) and poses.dtype == np.float64
        piece = next(p for p in study.pieces if p.piece_id == row.piece)
        first = round(row.start_s * study.fps)
        if row.condition == "human":  # the recorded pose CSV's rows, read here with pandas
            table = pd.read_csv(piece.pose, comment="#").drop(columns="frame")
            expected = table.to_numpy(float)[first : first + study.clip_frames]
            np.testing.assert_array_equal(poses.reshape(len(poses), -1), expected)
    by_piece = {}
    for row, poses in motions:
        by_piece.setdefault(row.piece, []).append((row, poses))
    for clips in by_piece.values():
        assert len({row.start_s for row, _ in clips}) == 1  # one excerpt a piece
        assert not np.allclose(clips[0][1], clips[1][1])  # recorded and generated differ


def test_the_generated_motion_is_made_over_the_whole_take(study):
    """The model runs over the whole performance, the clip then cut from it: the excerpt's
    frames of the whole take's motion (the LSTM warmed up when the excerpt starts)."""
    source = PieceMotion.read(study, study.pieces[0], load_checkpoints(study))
    excerpt = source.excerpt()
    whole = source.whole_take("generated")
    assert len(whole) == source.total_frames > excerpt.start_frame + excerpt.n_frames
    np.testing.assert_array_equal(
        source.clip_motion("generated", excerpt),
        whole[excerpt.start_frame : excerpt.start_frame + excerpt.n_frames],
    )
    assert source.whole_take("generated") is whole  # computed once


def test_side_by_side_studies_are_refused_in_one_sentence(study):
    from dataclasses import replace

    with pytest.raises(InputError, match="shows two motions a clip"):
        stimulus_motions(replace(study, design="preference"))
