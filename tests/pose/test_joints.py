"""The joint order, limbs and pose-file column names that every stage shares."""

from __future__ import annotations

from m2p_eval.pose.joints import CONF_COLUMNS, JOINT_NAMES, LIMBS, N_JOINTS, POSE_COLUMNS


def test_joint_order_is_openpose_first_eight() -> None:
    # nose, neck, RShoulder, RElbow, RWrist, LShoulder, LElbow, LWrist
    assert JOINT_NAMES == (
        "head",
        "neck",
        "r_shoulder",
        "r_elbow",
        "r_wrist",
        "l_shoulder",
        "l_elbow",
        "l_wrist",
    )
    assert N_JOINTS == 8


def test_limbs_are_the_authors_seven_bones_and_connect_every_joint() -> None:
    assert LIMBS == ((0, 1), (1, 2), (2, 3), (3, 4), (1, 5), (5, 6), (6, 7))
    reached = {0}
    for _ in LIMBS:
        reached |= {b for a, b in LIMBS if a in reached} | {a for a, b in LIMBS if b in reached}
    assert reached == set(range(N_JOINTS))


def test_pose_columns_match_the_design_document() -> None:
    design = (
        "head_x, head_y, neck_x, neck_y, r_shoulder_x, r_shoulder_y, r_elbow_x, r_elbow_y, "
        "r_wrist_x, r_wrist_y, l_shoulder_x, l_shoulder_y, l_elbow_x, l_elbow_y, "
        "l_wrist_x, l_wrist_y"
    )
    assert design.split(", ") == list(POSE_COLUMNS)
    assert tuple(f"{name}_conf" for name in JOINT_NAMES) == CONF_COLUMNS
