"""``m2p-eval synth-data`` (the virtual pianist), ``m2p-eval import-video`` (a take from a
video and its MIDI) and ``m2p-eval inspect`` (is a MIDI, beat or pose file usable?): the inputs
of a study."""

from __future__ import annotations

import argparse
from pathlib import Path

from m2p_eval.command import add_command
from m2p_eval.errors import InputError
from m2p_eval.pose.commands import add_pose_reading_options


def add_synth_data(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "synth-data",
        "write the synthetic virtual-pianist data set (MIDI, beats, poses) for training",
        "m2p-eval synth-data data/\nm2p-eval synth-data small/ --performers 2 --pieces 3 --takes 2 --seed 1",
        synth_data_command,
        description=(
            "Write a synthetic data set shaped like the paper's: performers x pieces x takes, each "
            "take a MIDI performance, its beat annotations and the virtual pianist's motion (pose "
            "CSV in pixels of a 720x480 frame, 30 fps). Every file says it is synthetic. See "
            "m2p_eval/data/virtual_pianist/ for the generative model."
        ),
    )
    p.add_argument("output", help="folder to write (takes.csv, midi/, beats/, poses/)")
    p.add_argument(
        "--performers", type=int, default=2, help="number of performers (default %(default)s)"
    )
    p.add_argument(
        "--pieces",
        type=int,
        default=8,
        help="pieces, each played by every performer (default %(default)s)",
    )
    p.add_argument(
        "--takes",
        default="3-5",
        help="takes a performer and piece: N or MIN-MAX (default %(default)s)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed (default %(default)s); the same seed gives the same files",
    )


def synth_data_command(args: argparse.Namespace) -> int:
    from m2p_eval.data.virtual_pianist import SynthConfig, synthesize_dataset

    try:
        low, _, high = args.takes.partition("-")
        takes = (int(low), int(high or low))
    except ValueError:
        raise InputError(
            f"--takes must be a number or a range like 3-5, not {args.takes!r}."
        ) from None
    if args.performers < 1 or args.pieces < 1 or not 1 <= takes[0] <= takes[1]:
        raise InputError(
            "--performers, --pieces and --takes must be at least 1 (and --takes MIN-MAX ordered)."
        )
    config = SynthConfig(
        performers=args.performers,
        pieces=args.pieces,
        takes_min=takes[0],
        takes_max=takes[1],
        seed=args.seed,
    )
    path = synthesize_dataset(args.output, config)
    print(
        f"wrote {path}: a synthetic virtual-pianist data set (not real pianists), seed {args.seed}"
    )
    return 0


def add_inspect(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "inspect",
        "read a MIDI, beat or pose file and summarise it (checks that it is usable)",
        "m2p-eval inspect performance.mid\n"
        "m2p-eval inspect performance_annotations.txt --kind beats\n"
        "m2p-eval inspect pose.csv --fps 30",
        inspect_command,
    )
    p.add_argument(
        "path",
        help="a .mid file, a beat annotation file, a pose CSV, an OpenPose JSON folder, or .npy keypoints",
    )
    p.add_argument(
        "--kind", choices=["midi", "beats", "pose"], help="what the file is (default: by its name)"
    )
    p.add_argument(
        "--fps",
        type=float,
        default=30.0,
        help="frame rate of pose files and of the piano roll (default %(default)s)",
    )
    add_pose_reading_options(p)


def add_import_video(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "import-video",
        "make a take of a data set from a video of a pianist and the MIDI of the same performance",
        "m2p-eval import-video take.mp4 --midi take.mid -o mydata/\n"
        "m2p-eval import-video take.mp4 --midi take.mid -o mydata/ --offset 2.35 --performer A",
        import_video_command,
        description=(
            "Estimate the upper-body pose of every frame with MediaPipe Pose, line the video up "
            "with the MIDI by cross-correlating the onsets of the video's sound with those of the "
            "MIDI synthesised with the SoundFont, and write the pose file (on the MIDI's clock), "
            "a copy of the MIDI and a row of takes.csv with the offset and its confidence."
        ),
    )
    p.add_argument("video", help="a video of the pianist with its sound (MP4, MOV, MKV)")
    p.add_argument("--midi", required=True, help="the MIDI of the same performance")
    p.add_argument("-o", "--output", required=True, help="the data set folder (takes.csv)")
    p.add_argument(
        "--offset",
        type=float,
        metavar="SECONDS",
        help="video time = MIDI time + SECONDS, set by hand (default: found from the sound)",
    )
    p.add_argument("--take-id", help="the take's id (default: the video's name)")
    p.add_argument("--performer", default="me", help="who plays (default %(default)s)")
    p.add_argument("--piece", help="what is played (default: the take's id)")
    p.add_argument(
        "--soundfont", help="the SoundFont the MIDI is synthesised with (default: TimGM6mb)"
    )


def import_video_command(args: argparse.Namespace) -> int:
    from m2p_eval.data.video_take import import_video

    made = import_video(
        args.video,
        args.midi,
        args.output,
        offset_s=args.offset,
        take_id=args.take_id,
        performer=args.performer,
        piece=args.piece,
        soundfont=args.soundfont,
    )
    how = (
        "set by hand"
        if made.by_hand
        else f"from the sound, confidence {made.offset.confidence:.2f}"
    )
    print(
        f"wrote {made.pose}: {made.n_frames} frames on the MIDI's clock, {made.n_interpolated} "
        f"joint-frames interpolated; offset {made.offset.seconds:+.3f} s ({how}); take "
        f"{made.take_id} in {made.takes}"
    )
    return 0


COMMANDS = {
    "inspect": add_inspect,
    "synth-data": add_synth_data,
    "import-video": add_import_video,
}


def _guess_kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in (".mid", ".midi", ".smf"):
        return "midi"
    if path.is_dir() or suffix in (".csv", ".npy", ".npz", ".json"):
        return "pose"
    if suffix in (".txt", ".tsv") or "annotation" in path.name:
        return "beats"
    raise InputError(
        f"{path}: cannot tell from its name what it is; pass --kind midi, beats or pose.", path
    )


def inspect_command(args: argparse.Namespace) -> int:
    import numpy as np

    from m2p_eval.music.beats import beats_from_midi, read_beat_annotations
    from m2p_eval.music.midi import read_midi
    from m2p_eval.music.piano_roll import piano_roll

    path = Path(args.path)
    kind = args.kind or _guess_kind(path)
    if kind == "midi":
        perf = read_midi(path)
        roll = piano_roll(perf.notes, args.fps)
        beats = beats_from_midi(perf)
        print(f"{path}: MIDI performance")
        print(
            f"  notes: {len(perf.notes)} (pitches {int(perf.notes[:, 2].min())}-{int(perf.notes[:, 2].max())}, "
            f"channels {sorted(set(perf.channels.tolist()))})"
        )
        print(
            f"  duration: {perf.notes[:, 1].max():.2f} s to the last note-off; piano roll {roll.shape[1]} frames at {args.fps:g} fps"
        )
        print(f"  sustain pedal events: {len(perf.pedal)}")
        print(
            f"  tempo changes: {len(perf.tempo_changes)}; time signatures: "
            + ", ".join(f"{n}/{d}" for _, n, d in perf.time_signatures)
        )
        print(
            f"  beats from the tempo map: {len(beats.times_s)} ({int(beats.is_downbeat.sum())} downbeats)"
        )
    elif kind == "beats":
        beats = read_beat_annotations(path)
        gaps = np.diff(beats.times_s)
        print(f"{path}: beat annotations")
        print(
            f"  beats: {len(beats.times_s)} ({int(beats.is_downbeat.sum())} downbeats), "
            f"{beats.times_s[0]:.2f}-{beats.times_s[-1]:.2f} s"
        )
        if len(gaps):
            print(
                f"  median beat period: {np.median(gaps):.3f} s ({60 / np.median(gaps):.1f} beats a minute)"
            )
    else:
        from m2p_eval.pose.commands import read_pose_input

        pose = read_pose_input(args, args.fps)
        print(
            f"{path}: pose, {pose.n_frames} frames ({pose.n_frames / args.fps:.2f} s at {args.fps:g} fps)"
        )
        print(f"  interpolated joint-frames: {pose.n_interpolated} of {pose.n_frames * 8}")
        lo, hi = pose.xy.reshape(-1, 2).min(0), pose.xy.reshape(-1, 2).max(0)
        print(f"  x {lo[0]:.1f}-{hi[0]:.1f} px, y {lo[1]:.1f}-{hi[1]:.1f} px")
    return 0


def video_bench_command(args: argparse.Namespace) -> int:
    from m2p_eval.data.bench import run_video_benchmark

    info, timings = run_video_benchmark(Path(args.video) if args.video else None, args.seconds)
    print(
        f"import-video's poses of {info.n_frames} frames ({info.width}x{info.height}, "
        f"{info.fps:g} fps, {info.duration_s:.1f} s of video), MediaPipe Pose (full):"
    )
    baseline = timings[0][1]
    for jobs, seconds in timings:
        print(
            f"  {jobs} process{'es' if jobs > 1 else ''}: {seconds:6.1f} s, "
            f"{info.n_frames / seconds:5.1f} frames/s, {info.duration_s / seconds:4.2f}x real "
            f"time, {baseline / seconds:4.2f}x one process"
        )
    return 0


def add_bench(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "video",
        "import-video's pose estimation: frames a second, against real time and one process",
        "m2p-eval bench video\nm2p-eval bench video --video take.mp4",
        video_bench_command,
    )
    p.add_argument("--video", help="a video of your own (default: a constructed 720p one)")
    p.add_argument(
        "--seconds",
        type=float,
        default=20.0,
        help="the constructed video's length (default %(default)s)",
    )
