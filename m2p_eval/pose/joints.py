"""The eight upper-body joints MIDI2Pose predicts, their limbs, and the pose file's column names.

The order is OpenPose's first eight keypoints (nose, neck, RShoulder, RElbow, RWrist, LShoulder,
LElbow, LWrist), which is also the layout of the network's 16 outputs (x0, y0, x1, y1, ...).
"Right" and "left" are the pianist's own, as in OpenPose, COCO and MediaPipe.
"""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "head",
    "neck",
    "r_shoulder",
    "r_elbow",
    "r_wrist",
    "l_shoulder",
    "l_elbow",
    "l_wrist",
)
N_JOINTS: int = len(JOINT_NAMES)

# Pairs of joint indices drawn as the stick figure's bones.
LIMBS: tuple[tuple[int, int], ...] = ((0, 1), (1, 2), (2, 3), (3, 4), (1, 5), (5, 6), (6, 7))

# The pose file's coordinate columns, in pixels: head_x, head_y, neck_x, ..., l_wrist_y.
POSE_COLUMNS: tuple[str, ...] = tuple(f"{name}_{axis}" for name in JOINT_NAMES for axis in "xy")

# The pose file's optional confidence columns (0..1): head_conf, neck_conf, ..., l_wrist_conf.
CONF_COLUMNS: tuple[str, ...] = tuple(f"{name}_conf" for name in JOINT_NAMES)

__all__ = ["CONF_COLUMNS", "JOINT_NAMES", "LIMBS", "N_JOINTS", "POSE_COLUMNS"]
