"""What each clip of a study shows, computed without drawing anything: a piece's performance and
recorded take, its excerpt, and each condition's motion in pixels.

"human" is the recorded pose; a generated system is its model run over the whole performance
(so the LSTM is warmed up when the excerpt starts, as online use would be), then drawn at the
recorded take's position and size (its normalisation fitted to the take; the checkpoint's own
where the piece has no recorded pose). A clip shows its excerpt's frames of that motion.
``render`` (:mod:`m2p_eval.stimuli.render`) draws these motions and ``analyze --study``
(:mod:`m2p_eval.analysis.measures`) measures them, so both see the same poses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.offline import generate_normalized, to_pixels
from m2p_eval.music.beats import Beats, beats_from_midi, metric_features, read_beat_annotations
from m2p_eval.music.midi import MidiPerformance, read_midi
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.normalization import fit_normalization
from m2p_eval.pose.pose_file import PoseSequence, read_pose_csv
from m2p_eval.study.excerpt import Excerpt, choose_excerpt
from m2p_eval.study.ids import RECORDED, stimulus_id
from m2p_eval.study.manifest import ManifestRow
from m2p_eval.study.schema import Study, StudyPiece


def piece_beats(piece: StudyPiece, performance: MidiPerformance | None = None) -> Beats:
    """A piece's beats: its beat file's, else its MIDI's metre (``performance``: the MIDI, if
    already read)."""
    if piece.beats:
        return read_beat_annotations(piece.beats)
    return beats_from_midi(performance if performance is not None else read_midi(piece.midi))


def load_checkpoints(study: Study) -> dict[str, Checkpoint]:
    """Each generated system's checkpoint, checked for the study's frame rate."""
    checkpoints = {}
    for system in study.systems:
        path = study.checkpoint(system)
        checkpoints[system] = checkpoint = Checkpoint.load(path)
        if abs(checkpoint.config.fps - study.fps) > 1e-9:
            raise InputError(
                f"{path} ({system}) runs at {checkpoint.config.fps:g} fps but the study at "
                f"{study.fps:g}; expected the same frame rate.",
                path,
            )
    return checkpoints


@dataclass
class PieceMotion:
    """One piece of a study: its MIDI, its recorded pose (if any), how many frames each covers,
    and each condition's whole-take motion, computed once when first asked for."""

    study: Study
    piece: StudyPiece
    checkpoints: dict[str, Checkpoint]
    performance: MidiPerformance
    recorded: PoseSequence | None
    midi_frames: int
    _motion: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @classmethod
    def read(
        cls, study: Study, piece: StudyPiece, checkpoints: dict[str, Checkpoint]
    ) -> PieceMotion:
        """Read the piece's files; raises InputError when the pose stops a second or more
        before the music."""
        performance = read_midi(piece.midi)
        hop_s = 1 / study.fps
        midi_frames = int(float(performance.notes[:, 1].max()) / hop_s)
        recorded = read_pose_csv(piece.pose, study.fps) if piece.pose else None
        if recorded is not None and recorded.n_frames < midi_frames - study.fps:
            raise InputError(
                f"{piece.pose} has {recorded.n_frames} frames ({recorded.n_frames / study.fps:.1f} "
                f"s) but {piece.midi.name} plays for {midi_frames / study.fps:.1f} s; expected the "
                "pose to cover the performance.",
                piece.pose,
            )
        return cls(study, piece, checkpoints, performance, recorded, midi_frames)

    @property
    def total_frames(self) -> int:
        """The take's frames: the recorded pose's, else the MIDI's."""
        return self.recorded.n_frames if self.recorded is not None else self.midi_frames

    def excerpt(self, avoid: tuple[int, int] | None = None, purpose: str = "") -> Excerpt:
        """An excerpt of the clip's length that the recording and the MIDI both cover
        (``avoid`` and ``purpose``: see :func:`~m2p_eval.study.excerpt.choose_excerpt`)."""
        study = self.study
        return choose_excerpt(
            self.performance.notes,
            self.piece.piece_id,
            study.seed,
            study.clip_frames,
            study.fps,
            min(self.total_frames, self.midi_frames),
            study.max_silence_s,
            source=str(study.path),
            avoid=avoid,
            purpose=purpose,
        )

    def whole_take(self, condition: str) -> np.ndarray:
        """A condition's motion over the whole take, (total_frames, 8, 2) pixels."""
        if condition not in self._motion:
            self._motion[condition] = self._motion_of(condition)
        return self._motion[condition]

    def _motion_of(self, condition: str) -> np.ndarray:
        """The recorded pose, or the condition's model run over the whole performance."""
        if condition == RECORDED:
            return self.recorded.xy
        study, frames = self.study, self.total_frames
        checkpoint = self.checkpoints[condition]
        beats = piece_beats(self.piece, self.performance)  # read (and checked) either way
        roll = piano_roll(self.performance.notes, study.fps, frames)
        metric = metric_features(beats, frames, study.fps) if checkpoint.config.use_beats else None
        normalized = generate_normalized(checkpoint.model, checkpoint.settings, roll, metric)
        if self.recorded is not None:
            normalization = fit_normalization(self.recorded.xy)
        else:
            normalization = checkpoint.normalization
        return to_pixels(normalized, normalization, truncate=False).astype(np.float64)

    def clip_motion(self, condition: str, excerpt: Excerpt) -> np.ndarray:
        """A condition's motion over the excerpt's frames, (n_frames, 8, 2) pixels."""
        frames = slice(excerpt.start_frame, excerpt.start_frame + excerpt.n_frames)
        return self.whole_take(condition)[frames]

    def stimulus_row(
        self, condition: str, excerpt: Excerpt, inputs_sha256: str = ""
    ) -> ManifestRow:
        """The manifest row of the piece's stimulus clip in ``condition`` (the file's hash
        empty; ``inputs_sha256``: what ``render`` hashes to tell whether to redo it)."""
        study, piece = self.study, self.piece
        sid = stimulus_id(study.name, study.seed, piece.piece_id, condition)
        return ManifestRow(
            sid, piece.piece_id, condition, piece.performer, piece.take, excerpt.start_s,
            excerpt.duration_s, f"{sid}.mp4", "", inputs_sha256,
        )  # fmt: skip


def stimulus_motions(study: Study) -> list[tuple[ManifestRow, np.ndarray]]:
    """Each stimulus clip of a rating design, as ``render`` makes it: its manifest row (without
    the file's hash nor the inputs' hash) and the poses its skeleton is drawn from,
    (frames, 8, 2) pixels. Nothing is drawn, synthesised or written."""
    if study.side_by_side:
        raise InputError(
            f"{study.path}: a {study.design} study shows two motions a clip; the measures are "
            "computed for rating studies."
        )
    checkpoints = load_checkpoints(study)
    motions = []
    for piece in study.pieces:
        source = PieceMotion.read(study, piece, checkpoints)
        excerpt = source.excerpt()
        for condition in study.conditions:
            row = source.stimulus_row(condition, excerpt)
            motions.append((row, source.clip_motion(condition, excerpt)))
    return motions
