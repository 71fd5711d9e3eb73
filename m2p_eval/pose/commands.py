"""``m2p-eval import-pose``: a recorded take's poses (OpenPose, COCO-17, MediaPipe-33) as the
project's pose CSV, the format a data set's ``takes.csv`` points at."""

from __future__ import annotations

import argparse

from m2p_eval.command import add_command
from m2p_eval.pose.importers import DEFAULT_MIN_CONFIDENCE

LAYOUTS = ("coco17", "mediapipe33")


def add_pose_reading_options(p: argparse.ArgumentParser) -> None:
    """How a pose input is read: the keypoint layout, the image size, the confidence floor
    (shared by ``import-pose`` and ``inspect``, so both judge a file alike)."""
    p.add_argument("--layout", choices=LAYOUTS, help="keypoint layout of a .npy/.npz array")
    p.add_argument("--width", type=int, help="image width in pixels (MediaPipe's are normalised)")
    p.add_argument("--height", type=int, help="image height in pixels (MediaPipe's are normalised)")
    p.add_argument(
        "--min-confidence",
        type=float,
        default=DEFAULT_MIN_CONFIDENCE,
        help="points scored below this are treated as missing and interpolated "
        "(default %(default)s)",
    )


def add_import_pose(sub: argparse._SubParsersAction) -> None:
    p = add_command(
        sub,
        "import-pose",
        "a recorded take's poses (OpenPose JSON, COCO-17 or MediaPipe-33 keypoints) as a pose CSV",
        "m2p-eval import-pose openpose_json/ --fps 30 -o poses/take1.csv\n"
        "m2p-eval import-pose keypoints.npy --layout mediapipe33 --width 1280 --height 720 --fps 30 -o take1.csv",
        import_pose_command,
        description=(
            "Read an OpenPose output folder (BODY_25 or COCO-18 JSON, one file a frame) or a "
            "keypoint array (.npy/.npz, COCO-17 or MediaPipe-33), keep the eight upper-body joints "
            "(deriving the neck where the layout has none), interpolate missing or low-confidence "
            "points, and write the pose CSV a data set's takes.csv points at."
        ),
    )
    p.add_argument("path", help="an OpenPose JSON folder, or a .npy/.npz keypoint array")
    p.add_argument("--fps", type=float, required=True, help="the video's frame rate")
    p.add_argument("-o", "--output", required=True, help="the pose CSV to write")
    add_pose_reading_options(p)


COMMANDS = {"import-pose": add_import_pose}


def read_pose_input(args: argparse.Namespace, fps: float):
    """The pose input named by ``args.path``, read with the options above."""
    from m2p_eval.pose.importers import read_pose

    return read_pose(
        args.path,
        fps,
        layout=args.layout,
        width=args.width,
        height=args.height,
        min_confidence=args.min_confidence,
    )


def import_pose_command(args: argparse.Namespace) -> int:
    from m2p_eval.pose.pose_file import write_pose_csv
    from m2p_eval.provenance import made_by

    pose = read_pose_input(args, args.fps)
    provenance = {
        "made_by": made_by("import-pose"),
        "source": f"{args.path} ({pose.source or 'pose input'})",
        "min_confidence": f"{args.min_confidence:g}",
        "interpolated_joint_frames": str(pose.n_interpolated),
    }
    write_pose_csv(args.output, pose, args.fps, provenance)
    share = pose.n_interpolated / max(pose.xy.shape[0] * pose.xy.shape[1], 1)
    print(
        f"wrote {args.output}: {pose.xy.shape[0]} frames ({pose.xy.shape[0] / args.fps:.1f} s) at "
        f"{args.fps:g} fps; {pose.n_interpolated} joint-frames ({share:.1%}) were missing or below "
        f"confidence {args.min_confidence:g} and were interpolated"
    )
    return 0
