"""Joints, limbs, pose files (CSV, OpenPose JSON, COCO-17 and MediaPipe-33), normalisation."""
