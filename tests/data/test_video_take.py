"""``m2p-eval import-video`` on a constructed video whose answer is known: a photograph of a
person (scikit-image's astronaut) moved along a known path over a grey frame, with a sound track
of synthesised notes that start at a known offset. The joints MediaPipe finds follow the path,
the offset is found within one frame, the take is a data set's; and the refusals."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pandas as pd
import pretty_midi
import pytest

from m2p_eval.cli import main
from m2p_eval.data.takes import read_takes
from m2p_eval.music.synthesis import render_excerpt
from m2p_eval.pose.pose_file import read_pose_csv

pytestmark = pytest.mark.slow  # MediaPipe on some 200 frames

FPS, WIDTH, HEIGHT = 30.0, 640, 360
OFFSET_S = 1.2345  # video time = MIDI time + OFFSET_S
MUSIC_S = 6.0
RATE = 44100


def shift(t: np.ndarray) -> np.ndarray:
    """Where the photograph is moved at video time ``t`` (seconds): (dx, dy) pixels."""
    return np.stack([80 * np.sin(2 * np.pi * t / 2.5), 25 * np.sin(2 * np.pi * t / 1.7)], -1)


def _midi(path) -> np.ndarray:
    """Notes at irregular times (a seeded draw), written as a MIDI file; their (n, 4) array."""
    rng = np.random.default_rng(3)
    onsets = np.cumsum(rng.uniform(0.12, 0.45, 40))
    onsets = onsets[onsets < MUSIC_S - 0.5]
    notes = np.column_stack([onsets, onsets + 0.3, rng.integers(48, 84, len(onsets)),
                             np.full(len(onsets), 80)])  # fmt: skip
    midi = pretty_midi.PrettyMIDI()
    piano = pretty_midi.Instrument(0)
    piano.notes = [pretty_midi.Note(80, int(p), float(a), float(b)) for a, b, p, _ in notes]
    midi.instruments.append(piano)
    midi.write(str(path))
    return notes


def _video(path, notes: np.ndarray, sound: bool = True) -> np.ndarray:
    """The constructed video; returns the photograph's top-left corner at every frame."""
    from skimage import data

    from m2p_eval.stimuli.encode import encode_mp4

    photo = cv2.resize(data.astronaut(), (260, 260), interpolation=cv2.INTER_AREA)
    n_frames = int(round((OFFSET_S + MUSIC_S + 0.5) * FPS))
    corners = np.rint(np.array([190, 60]) + shift(np.arange(n_frames) / FPS)).astype(int)
    frames = []
    for x, y in corners:
        frame = np.full((HEIGHT, WIDTH, 3), 96, np.uint8)
        frame[y : y + 260, x : x + 260] = photo
        frames.append(frame)
    audio = None
    if sound:
        music = render_excerpt(notes, np.zeros((0, 3)), 0.0, MUSIC_S, sample_rate=RATE)
        audio = np.zeros((int(n_frames / FPS * RATE), 2), np.float32)
        start = int(round(OFFSET_S * RATE))
        audio[start : start + len(music)] = 4 * music
        audio += np.random.default_rng(0).normal(0, 0.002, audio.shape).astype(np.float32)
    encode_mp4(path, frames, FPS, audio, RATE, crf=18)
    return corners


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    folder = tmp_path_factory.mktemp("video")
    notes = _midi(folder / "take.mid")
    corners = _video(folder / "take.mp4", notes)
    return folder, corners


def test_the_joints_follow_the_path_and_the_offset_is_found_within_a_frame(made, capsys):
    folder, corners = made
    out = folder / "mydata"
    argv = ["import-video", str(folder / "take.mp4"), "--midi", str(folder / "take.mid")]
    assert main([*argv, "-o", str(out), "--performer", "astronaut"]) == 0
    said = capsys.readouterr().out
    (take,) = read_takes(out)
    assert (take.take_id, take.performer, take.fps) == ("take", "astronaut", FPS)
    table = pd.read_csv(out / "takes.csv", comment="#")
    offset = float(table["offset_s"][0])
    assert abs(offset - OFFSET_S) < 1 / FPS, offset  # within one frame
    assert float(table["offset_confidence"][0]) > 0.5 and "from the sound" in said
    assert (table["width"][0], table["height"][0]) == (WIDTH, HEIGHT)
    poses = read_pose_csv(take.pose, FPS)
    assert poses.n_frames == int(math.floor((len(corners) / FPS - offset) * FPS))
    # the pose file's frame k is the video at MIDI time k / fps + offset: where the photograph
    # was then (between two video frames: as the pose file interpolates them)
    at = np.arange(poses.n_frames) + offset * FPS
    path = np.column_stack([np.interp(at, np.arange(len(corners)), c) for c in corners.T])
    moved = path - path.mean(axis=0)
    # head, neck, shoulders (the photograph shows them; its elbows and wrists are out of it):
    # within 12 px RMS of the path (under 5% of the 260 px photograph; MediaPipe's own error on
    # this still, measured frame by frame without the motion: 2.5 px for the head, up to 9.4 px
    # for a shoulder), the head within 4 px
    for joint, tolerance in ((0, 4.0), (1, 12.0), (2, 12.0), (5, 12.0)):
        followed = poses.xy[:, joint] - poses.xy[:, joint].mean(axis=0)
        error = np.sqrt(np.mean(np.sum((followed - moved) ** 2, axis=1)))
        assert error < tolerance, (joint, error)  # pixels (the path spans 160 x 50)
        assert np.corrcoef(followed[:, 0], moved[:, 0])[0, 1] > 0.98
        assert poses.confidence[:, joint].mean() > 0.9
    assert (out / "midi" / "take.mid").read_bytes() == (folder / "take.mid").read_bytes()
    assert "import-video" in take.pose.read_text().splitlines()[0]


def test_an_offset_by_hand_and_the_refusals(made, tmp_path, capsys):
    folder, _ = made
    notes = _midi(tmp_path / "other.mid")
    _video(tmp_path / "silent.mp4", notes, sound=False)
    out = tmp_path / "mydata"
    argv = ["import-video", str(tmp_path / "silent.mp4"), "--midi", str(tmp_path / "other.mid")]
    assert main([*argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "has no sound to line other.mid up with; set the offset by hand with --offset" in err
    assert "Traceback" not in err and not (out / "takes.csv").exists()
    assert main([*argv, "-o", str(out), "--offset", "1.2345"]) == 0
    table = pd.read_csv(out / "takes.csv", comment="#", keep_default_na=False)
    assert table["offset_s"][0] == 1.2345 and table["offset_confidence"][0] == ""
    assert main([*argv, "-o", str(out), "--offset", "1"]) == 2  # the same take id again
    assert "already lists the take silent; choose another with --take-id" in capsys.readouterr().err
    assert main([*argv, "-o", str(out), "--offset", "1", "--take-id", "etude #4"]) == 2
    assert "--take-id 'etude #4': expected letters, digits" in capsys.readouterr().err
    # sound that is not this MIDI's: noise only
    noisy = tmp_path / "noise.mp4"
    from m2p_eval.stimuli.encode import encode_mp4

    rng = np.random.default_rng(1)
    frames = [np.full((HEIGHT, WIDTH, 3), 96, np.uint8)] * 60
    encode_mp4(noisy, frames, FPS, rng.normal(0, 0.05, (2 * RATE, 2)).astype(np.float32), RATE)
    argv = ["import-video", str(noisy), "--midi", str(tmp_path / "other.mid"), "-o", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "its sound gives no clear offset against other.mid" in err and "--offset" in err
