"""The virtual pianist: its files read back, repeat byte for byte, and carry the effects on purpose.

Every effect is measured from the written files with the project's readers, as a user of the data
set would see it.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import mido
import numpy as np
import pytest

from m2p_eval.data.virtual_pianist import (
    SynthConfig,
    key_x_px,
    performer_name,
    synthesize_dataset,
)
from m2p_eval.music.beats import (
    DOWNBEAT,
    LAST_BEAT,
    OTHER_BEAT,
    beat_classes,
    beats_from_midi,
    read_beat_annotations,
)
from m2p_eval.music.midi import read_midi
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.joints import JOINT_NAMES
from m2p_eval.pose.normalization import fit_normalization, normalize
from m2p_eval.pose.pose_file import read_pose_csv

SMALL = SynthConfig(performers=2, pieces=2, takes_min=2, takes_max=2, bars=(8, 8), seed=3)
FPS = 30.0
HEAD, NECK, R_SHOULDER, R_WRIST, L_SHOULDER, L_WRIST = (
    JOINT_NAMES.index(name)
    for name in ("head", "neck", "r_shoulder", "r_wrist", "l_shoulder", "l_wrist")
)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small data set, written once for the module."""
    out = tmp_path_factory.mktemp("virtual_pianist") / "set"
    synthesize_dataset(out, SMALL, progress=False)
    return out


@pytest.fixture(scope="module")
def takes(dataset: Path) -> list[dict]:
    """Every take read back: its row, MIDI, beats and pose."""
    with (dataset / "takes.csv").open(newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(line for line in stream if not line.startswith("#")))
    return [
        {
            "row": row,
            "midi": read_midi(dataset / row["midi"]),
            "beats": read_beat_annotations(dataset / row["beats"]),
            "pose": read_pose_csv(dataset / row["pose"], fps=float(row["fps"])),
        }
        for row in rows
    ]


def _files(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def test_takes_csv_lists_every_take_with_the_exact_columns(dataset: Path) -> None:
    with (dataset / "takes.csv").open(newline="", encoding="utf-8") as stream:
        reader = csv.reader(line for line in stream if not line.startswith("#"))
        header = next(reader)
        rows = list(reader)
    expected = ["take_id", "performer", "piece", "midi", "pose", "beats", "fps", "source"]
    assert header == expected
    assert [row[0] for row in rows] == [
        f"{performer}_P{piece:02d}_t{take}"
        for performer in "AB"
        for piece in (1, 2)
        for take in (1, 2)
    ]
    for row in rows:
        for relative in row[3:6]:
            assert (dataset / relative).is_file()
        assert row[6] == "30.0"


def test_every_file_reads_back_and_the_poses_cover_the_midi(takes: list[dict]) -> None:
    assert len(takes) == 8
    for take in takes:
        midi, beats, pose = take["midi"], take["beats"], take["pose"]
        assert pose.fps == FPS and pose.n_interpolated == 0
        last_offset_s = float(midi.notes[:, 1].max())
        assert pose.n_frames >= last_offset_s * FPS
        assert pose.n_frames <= (last_offset_s + 1.5) * FPS  # about 1 s of tail, not more
        x, y = pose.xy[..., 0], pose.xy[..., 1]
        assert x.min() >= 0 and x.max() < 720 and y.min() >= 0 and y.max() < 480
        assert beats.is_downbeat[0] and beats.times_s[-1] < last_offset_s
        assert set(np.unique(midi.channels)) == {0, 1}


def test_the_midi_tempo_map_holds_the_performed_beats(takes: list[dict]) -> None:
    for take in takes:
        annotated = take["beats"]
        from_midi = beats_from_midi(take["midi"])
        n = len(annotated.times_s)
        np.testing.assert_allclose(from_midi.times_s[:n], annotated.times_s, atol=1e-6)
        np.testing.assert_array_equal(from_midi.is_downbeat[:n], annotated.is_downbeat)


def test_every_performer_plays_the_same_pieces(takes: list[dict]) -> None:
    def melody(take: dict) -> list[int]:
        midi = take["midi"]
        return midi.notes[midi.channels == 0, 2].astype(int).tolist()

    by_id = {take["row"]["take_id"]: take for take in takes}
    assert melody(by_id["A_P01_t1"]) == melody(by_id["B_P01_t2"])
    assert melody(by_id["A_P02_t2"]) == melody(by_id["B_P02_t1"])
    assert melody(by_id["A_P01_t1"]) != melody(by_id["A_P02_t1"])
    # different nuances: the same score, other timing
    assert not np.allclose(by_id["A_P01_t1"]["beats"].times_s, by_id["A_P01_t2"]["beats"].times_s)


def test_the_same_config_writes_the_same_bytes_and_another_seed_other_poses(
    dataset: Path, tmp_path: Path
) -> None:
    synthesize_dataset(tmp_path / "again", SMALL, progress=False)
    assert _files(tmp_path / "again") == _files(dataset)
    other = SynthConfig(**{**SMALL.__dict__, "seed": SMALL.seed + 1})
    synthesize_dataset(tmp_path / "other", other, progress=False)
    pose = "poses/A_P01_t1.csv"
    assert (tmp_path / "other" / pose).read_bytes() != (dataset / pose).read_bytes()


def _hand_targets(midi, beats, channel: int) -> tuple[np.ndarray, np.ndarray]:
    """First onset (s) and mean key x (px) of one hand's notes in each beat it plays in.

    A beat's notes run from 50 ms before it (onset jitter is at most 25 ms) to 50 ms before the
    next beat; the last beat's run on to the end.
    """
    notes = midi.notes[midi.channels == channel]
    edges = np.r_[beats.times_s - 0.05, np.inf]
    beat = np.searchsorted(edges, notes[:, 0], side="right") - 1
    _, group = np.unique(beat, return_inverse=True)
    first = np.full(group.max() + 1, np.inf)
    np.minimum.at(first, group, notes[:, 0])
    mean_x = np.bincount(group, weights=key_x_px(notes[:, 2])) / np.bincount(group)
    return first, mean_x


def test_wrists_arrive_before_the_onsets_and_b_anticipates_longer(takes: list[dict]) -> None:
    best_lag: dict[str, list[int]] = {"A": [], "B": []}
    for take in takes:
        for channel, wrist in ((0, R_WRIST), (1, L_WRIST)):
            wrist_x = take["pose"].xy[:, wrist, 0]
            onset_s, target_x = _hand_targets(take["midi"], take["beats"], channel)
            at_onset = np.rint(onset_s * FPS).astype(int)
            error_at_onset = np.abs(wrist_x[at_onset] - target_x).mean()
            for earlier_s in (0.3, 0.5):
                before = np.rint((onset_s - earlier_s) * FPS).astype(int)
                ok = before >= 0
                error_before = np.abs(wrist_x[before[ok]] - target_x[ok]).mean()
                assert error_at_onset < 0.5 * error_before, (take["row"]["take_id"], earlier_s)
            assert error_at_onset < 3.0  # px: there, give or take the noise

            # The target as a step at each onset; the wrist leads it by some lag (frames).
            frames = np.arange(len(wrist_x))
            latest = np.searchsorted(onset_s * FPS, frames, side="right") - 1
            target = target_x[np.maximum(latest, 0)]
            lags = np.arange(0, 21)
            n = len(frames) - lags[-1]
            score = [np.corrcoef(wrist_x[:n], target[lag : lag + n])[0, 1] for lag in lags]
            best_lag[take["row"]["performer"]].append(int(lags[np.argmax(score)]))
    lag_a, lag_b = np.mean(best_lag["A"]), np.mean(best_lag["B"])
    assert lag_a >= 3  # frames: A's 0.12 s plus half a move
    assert lag_b >= lag_a + 2  # B's 0.25 s


def test_the_head_nods_around_downbeats(takes: list[dict]) -> None:
    for take in takes:
        beats, head_y = take["beats"], take["pose"].xy[:, HEAD, 1]
        times = np.arange(len(head_y)) / FPS
        near = np.zeros(len(times), dtype=bool)
        for time_s in beats.times_s[beats.is_downbeat]:
            near |= np.abs(times - time_s) <= 0.1
        in_piece = times <= beats.times_s[-1]
        displacement = head_y[near & in_piece].mean() - head_y[~near & in_piece].mean()
        assert displacement > 5.0, take["row"]["take_id"]  # px, down (y grows downwards)


def test_the_piano_roll_does_not_give_the_metre_away(takes: list[dict]) -> None:
    onsets = {DOWNBEAT: [], LAST_BEAT: [], OTHER_BEAT: []}
    changed = {DOWNBEAT: [], LAST_BEAT: [], OTHER_BEAT: []}
    sounding = {DOWNBEAT: [], LAST_BEAT: [], OTHER_BEAT: []}
    for take in takes:
        midi, beats = take["midi"], take["beats"]
        classes = beat_classes(beats)
        # a beat's notes: from 50 ms before it (onset jitter) to 50 ms before the next
        roll = piano_roll(midi.notes, fps=FPS)
        beat_frames = np.minimum(np.rint(beats.times_s * FPS).astype(int) + 1, roll.shape[1] - 1)
        for beat_class, frame in zip(classes, beat_frames, strict=True):
            sounding[beat_class].append(int(roll[:, frame].sum()))
        edges = np.r_[beats.times_s - 0.05, np.inf]
        beat_of = np.searchsorted(edges, midi.notes[:, 0], side="right") - 1
        previous = None
        for beat, beat_class in enumerate(classes):
            mine = beat_of == beat
            onsets[beat_class].append(int(mine.sum()))
            pitch_classes = frozenset((midi.notes[mine & (midi.channels == 1), 2] % 12).tolist())
            if previous is not None:
                changed[beat_class].append(pitch_classes != previous)
            previous = pitch_classes
    for counts in (onsets, sounding):  # onsets a beat; keys down in the roll just after it
        downbeats = np.mean(counts[DOWNBEAT])
        others = np.mean(counts[OTHER_BEAT] + counts[LAST_BEAT])
        assert abs(downbeats - others) <= 0.2 * others
        assert abs(np.mean(counts[LAST_BEAT]) - downbeats) <= 0.2 * downbeats
    # the harmony changes on every beat, not only at barlines
    for beat_class in changed:
        if changed[beat_class]:
            assert np.mean(changed[beat_class]) == 1.0


def test_performers_differ_after_normalisation(takes: list[dict]) -> None:
    shoulders: dict[str, list[float]] = {"A": [], "B": []}
    neck_to_head: dict[str, list[float]] = {"A": [], "B": []}
    for take in takes:
        xy = take["pose"].xy
        unit = normalize(xy, fit_normalization(xy))
        shoulders[take["row"]["performer"]].append(
            float(np.linalg.norm(unit[:, R_SHOULDER] - unit[:, L_SHOULDER], axis=1).mean())
        )
        neck_to_head[take["row"]["performer"]].append(
            float(np.linalg.norm(unit[:, HEAD] - unit[:, NECK], axis=1).mean())
        )
    for measure in (shoulders, neck_to_head):
        a, b = np.mean(measure["A"]), np.mean(measure["B"])
        assert abs(a - b) > 0.1 * max(a, b)
        assert max(measure["B"]) < min(measure["A"])  # every take, not only on average


def test_every_output_says_it_is_synthetic(dataset: Path, takes: list[dict]) -> None:
    description = json.loads((dataset / "dataset.json").read_text(encoding="utf-8"))
    assert description["synthetic"] is True
    assert set(description["performers"]) == {"A", "B"}
    assert set(description["pieces"]) == {"P01", "P02"}
    assert description["config"]["seed"] == SMALL.seed
    assert "SYNTHETIC" in (dataset / "README.md").read_text(encoding="utf-8")
    for take in takes:
        row, pose = take["row"], take["pose"]
        assert row["source"].startswith("synthetic: m2p-eval virtual pianist")
        assert f"seed {SMALL.seed}" in row["source"]
        assert pose.provenance["synthetic"].startswith("yes")
        assert pose.provenance["seed"] == str(SMALL.seed)
        assert json.loads(pose.provenance["performer_parameters"])["name"] == row["performer"]
        texts = [
            message.text
            for track in mido.MidiFile(dataset / row["midi"]).tracks
            for message in track
            if message.type == "text"
        ]
        assert any(text.startswith("synthetic: ") for text in texts)
        first_line = (dataset / row["beats"]).read_text(encoding="utf-8").splitlines()[0]
        assert first_line.startswith("# synthetic: ")


def test_performer_names_and_config_checks() -> None:
    assert [performer_name(i) for i in (0, 1, 2, 25, 26)] == ["A", "B", "C", "Z", "AA"]
    with pytest.raises(ValueError, match="takes_min"):
        SynthConfig(takes_min=4, takes_max=3)
    with pytest.raises(ValueError, match="bars"):
        SynthConfig(bars=(8, 4))


def test_more_performers_get_drawn_styles(tmp_path: Path) -> None:
    config = SynthConfig(performers=3, pieces=1, takes_min=1, takes_max=1, bars=(4, 4))
    synthesize_dataset(tmp_path, config, progress=False)
    description = json.loads((tmp_path / "dataset.json").read_text(encoding="utf-8"))
    assert list(description["performers"]) == ["A", "B", "C"]
    pose = read_pose_csv(tmp_path / "poses" / "C_P01_t1.csv", fps=30.0)
    x, y = pose.xy[..., 0], pose.xy[..., 1]
    assert x.min() >= 0 and x.max() < 720 and y.min() >= 0 and y.max() < 480
