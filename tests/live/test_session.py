"""The live session on a clock the test moves: notes stamped as they come equal offline
generation, a file fed at its own times equals ``generate --online``, resumes lose nothing, a
saved session reads back, a metronome feeds the beat branch."""

from __future__ import annotations

import numpy as np
import pytest

from m2p_eval.data.takes import load_take, read_takes
from m2p_eval.live.recording import save_session
from m2p_eval.live.session import LiveSession, Metronome, expand, merge_overlaps
from m2p_eval.live.sources import FileSource
from m2p_eval.model.online import OnlineGenerator, collect, stream_notes
from m2p_eval.music.beats import metric_features, read_beat_annotations
from m2p_eval.music.midi import read_midi
from m2p_eval.music.piano_roll import piano_roll
from m2p_eval.pose.pose_file import read_pose_csv
from tests.helpers import random_notes, write_notes_midi
from tests.live.helpers import offline, small_checkpoint

FPS = 30.0


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def play(session: LiveSession, clock: Clock, notes: np.ndarray, end_s: float, step_s: float):
    """Play ``notes`` into the session as a player would: each event when the clock reaches it,
    the ticker's ticks every ``step_s`` in between."""
    events = sorted(
        [(on, 1, int(p), int(v)) for on, _, p, v in notes]
        + [(off, 0, int(p), 0) for _, off, p, _ in notes]
    )
    start = clock.t
    k = 0
    for tick in np.arange(step_s, end_s, step_s):
        while k < len(events) and events[k][0] <= tick:
            time_s, kind, pitch, velocity = events[k]
            clock.t = start + time_s
            session.note("on" if kind else "off", pitch, velocity)
            k += 1
        clock.t = start + tick
        session.tick()


def test_notes_stamped_as_they_come_give_offline_generation():
    checkpoint = small_checkpoint()
    clock = Clock()
    session = LiveSession(checkpoint, clock=clock)
    notes = random_notes(6.0, seed=3)
    play(session, clock, notes, 8.0, 0.011)  # ticks off the frame grid
    made = np.array(session.normalized)
    played = session.played_notes()
    # the times it stamped are the player's (overlapping notes of a pitch pair up otherwise,
    # but sound the same)
    np.testing.assert_array_equal(piano_roll(played, FPS, 240), piano_roll(notes, FPS, 240))
    expected, expected_px = offline(checkpoint, played, len(made) + session.delay_frames)
    last_tick = np.arange(0.011, 8.0, 0.011)[-1]  # frames before it are heard
    assert len(made) == int(last_tick * FPS) - session.delay_frames + 1
    np.testing.assert_allclose(made, expected[: len(made)], atol=1e-5)
    np.testing.assert_allclose(np.array(session.pixels), expected_px[: len(made)], atol=1e-3)
    # each pose left as soon as it was determined: the delay is the model's, no more
    assert session.ready_s(0) == session.delay_frames / FPS


def test_a_file_fed_at_its_own_times_equals_generate_online(tmp_path):
    checkpoint = small_checkpoint()
    notes = random_notes(5.0, seed=5)
    midi = write_notes_midi(tmp_path / "take.mid", [(a, b, int(p), int(v)) for a, b, p, v in notes])
    source = FileSource(midi)
    clock = Clock()
    session = LiveSession(checkpoint, clock=clock, file=source)
    for tick in np.arange(0.0, source.end_s + 1.0, 0.017):  # a ticker late by anything
        clock.t = 100.0 + tick
        session.tick()
    file_notes = read_midi(midi).notes
    online, _ = collect(
        stream_notes(OnlineGenerator(checkpoint), file_notes, end_s=source.end_s + 1.0)
    )
    made = np.array(session.normalized)
    usable = len(made) - checkpoint.settings.smoothing_frames  # the end is finish()'s own
    assert usable > 100
    np.testing.assert_array_equal(made[:usable], online[:usable])
    assert [e.source for e in session.notes] == ["file"] * len(session.notes)


def drain(watcher) -> list[dict]:
    messages = []
    while not watcher.empty():
        messages += expand(watcher.get_nowait())
    return messages


def test_a_watcher_resumes_where_it_was_and_another_sees_it_all():
    checkpoint = small_checkpoint()
    clock = Clock()
    session = LiveSession(checkpoint, clock=clock)
    first = session.subscribe(0)
    play(session, clock, random_notes(3.0, seed=1), 3.0, 1 / FPS)
    messages = drain(first)
    assert messages[0]["type"] == "hello" and messages[0]["frames"] == 0
    got = [p["frame"] for m in messages if m["type"] == "poses" for p in m["poses"]]
    assert got == list(range(len(session.normalized)))
    made = len(session.normalized)
    resumed = drain(session.subscribe(40, epoch=session.epoch))
    assert resumed[0] == {**resumed[0], "type": "hello", "frames": made, "epoch": 0}
    frames = [p["frame"] for m in resumed[1:] for p in m["poses"]]
    assert frames == list(range(40, made))  # in chunks of at most 300
    assert resumed[1]["poses"][0]["normalized"] == [float(v) for v in session.normalized[40]]
    # a held key is in the hello, so a page that joins lights it
    session.note("on", 61)
    assert drain(session.subscribe(made))[0]["sounding"] == [61]
    session.restart()
    assert len(session.normalized) == len(session.notes) == 0 and session.now() == 0.0
    assert session.epoch == 1
    play(session, clock, random_notes(2.0, seed=2), 2.0, 1 / FPS)
    # a page from before the restart asks to resume at frame 40: it is given the new frame 0 on
    again = drain(session.subscribe(40, epoch=0))
    assert again[0]["epoch"] == 1
    assert [p["frame"] for m in again[1:] for p in m["poses"]][:1] == [0]


def test_a_saved_session_reads_back_as_a_take(tmp_path):
    checkpoint = small_checkpoint()
    clock = Clock()
    session = LiveSession(checkpoint, clock=clock)
    notes = random_notes(4.0, seed=2)
    play(session, clock, notes, 5.0, 1 / FPS)
    paths = save_session(session, tmp_path, "small.pt")
    midi = read_midi(paths["midi"])
    played = merge_overlaps(session.played_notes())  # as the model heard them
    assert len(played) < len(session.played_notes())  # this one has overlapping notes
    for column in (0, 1):  # each pitch's onsets and offsets (however overlapping ones pair up)
        saved = sorted(zip(midi.notes[:, 2], midi.notes[:, column], strict=True))
        wanted = sorted(zip(played[:, 2], played[:, column], strict=True))
        np.testing.assert_array_equal([p for p, _ in saved], [p for p, _ in wanted])
        np.testing.assert_allclose([t for _, t in saved], [t for _, t in wanted], atol=1 / 480)
    # the saved notes sound in the frames the model heard them in: the motion regenerates
    assert np.array_equal(piano_roll(midi.notes, FPS, 150), piano_roll(played, FPS, 150))
    pose = read_pose_csv(paths["pose"], FPS)
    np.testing.assert_allclose(pose.xy, np.array(session.pixels), atol=1e-3)
    assert pose.provenance["checkpoint"] == "small.pt"
    (take,) = read_takes(tmp_path)
    assert take.performer == "live" and take.pose == paths["pose"].resolve()
    assert load_take(take).n_frames == len(session.pixels)
    again = save_session(session, tmp_path, "small.pt")
    assert len(read_takes(tmp_path)) == 2 and again["midi"] != paths["midi"]


def test_a_metronome_feeds_the_beat_branch_and_is_needed_by_it(tmp_path):
    checkpoint = small_checkpoint(use_beats=True)
    with pytest.raises(ValueError, match="metronome"):
        LiveSession(checkpoint)
    clock = Clock()
    metronome = Metronome(bpm=90.0, beats_per_bar=3)
    session = LiveSession(checkpoint, metronome, clock=clock)
    watcher = session.subscribe(0)
    notes = random_notes(5.0, seed=4)
    play(session, clock, notes, 6.0, 1 / FPS)
    made = np.array(session.normalized)
    metric = metric_features(metronome.beats(10.0), len(made) + session.delay_frames, FPS)
    expected, _ = offline(checkpoint, session.played_notes(), len(made) + 13, metric)
    np.testing.assert_allclose(made, expected[: len(made)], atol=1e-5)
    beats = [m for m in drain(watcher) if m["type"] == "beat"]
    saved = read_beat_annotations(save_session(session, tmp_path, "beats.pt")["beats"])
    np.testing.assert_allclose(saved.times_s, [b["t"] for b in beats], atol=1e-6)
    assert list(saved.is_downbeat) == [b["downbeat"] for b in beats]
    assert [b["t"] for b in beats] == pytest.approx(list(1.0 + np.arange(8) * 60 / 90))
    assert [b["downbeat"] for b in beats] == [True, False, False] * 2 + [True, False]


def test_smoothing_can_be_cut_to_lower_the_delay():
    checkpoint = small_checkpoint()
    assert LiveSession(checkpoint).delay_frames == 13
    assert LiveSession(checkpoint, smoothing_frames=3).delay_frames == 11


def test_saved_times_stay_in_their_frames_even_just_before_a_boundary(tmp_path):
    from m2p_eval.live.recording import notes_to_midi

    # 0.3 ms before a frame boundary: the nearest 1/960 s tick is in the next frame
    onsets = np.arange(1, 21) / FPS - 0.0003
    notes = np.column_stack([onsets, onsets + 0.5, np.arange(50, 70), np.full(20, 64)])
    path = tmp_path / "edges.mid"
    path.write_bytes(notes_to_midi(notes, "test"))
    read = read_midi(path).notes
    np.testing.assert_array_equal(
        (read[:, 0] / (1 / FPS)).astype(int), (notes[:, 0] / (1 / FPS)).astype(int)
    )
    np.testing.assert_array_equal(piano_roll(read, FPS, 40), piano_roll(notes, FPS, 40))


def test_the_history_is_bounded_and_a_save_holds_what_is_kept(tmp_path):
    """A session past its caps keeps the latest poses and notes only; a replay is capped; the
    saved take starts at the first frame kept, its notes shifted with it."""
    from m2p_eval.live.limits import LiveLimits

    limits = LiveLimits(max_poses_kept=60, max_notes_kept=1000, max_replay_frames=20)
    checkpoint = small_checkpoint()
    clock = Clock()
    session = LiveSession(checkpoint, clock=clock, limits=limits)
    notes = random_notes(6.0, seed=4)
    play(session, clock, notes, 6.0, 1 / FPS)
    assert session.frames_made > 120 and len(session.normalized) == len(session.pixels) == 60
    assert session.first_kept_frame == session.frames_made - 60
    replay = drain(session.subscribe(0))
    frames = [p["frame"] for m in replay[1:] for p in m["poses"]]
    assert frames == list(range(session.frames_made - 20, session.frames_made))
    assert all(not m["poses"] for m in drain(session.subscribe(None))[1:])  # asked for none
    first = session.first_kept_frame
    paths = save_session(session, tmp_path, "small.pt")
    pose = read_pose_csv(paths["pose"], FPS)
    assert pose.n_frames == 60
    np.testing.assert_allclose(pose.xy, np.array(session.pixels), atol=1e-3)
    saved = read_midi(paths["midi"]).notes
    kept = notes[notes[:, 0] >= first / FPS]
    np.testing.assert_allclose(saved[:, 0], kept[:, 0] - first / FPS, atol=1 / FPS)
    small = LiveSession(checkpoint, clock=clock, limits=LiveLimits(max_notes_kept=10))
    for k in range(50):
        small.note("on" if k % 2 == 0 else "off", 60)
    assert len(small.notes) == 10
