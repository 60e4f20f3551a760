"""SMPL's first 22 joints: names, parents and a neutral rest skeleton.

World frame: y up, the body faces +z, SMPL's left side is +x. Offsets are metres from
each joint's parent in the rest (T-)pose, close to the SMPL neutral template's joint
regressor output; a user's own SMPL file replaces them (``core.motion.smpl``).
"""
from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
NUM_JOINTS = 22
PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
# Parents for the full 24-joint SMPL body (hands 22, 23 hang off the wrists).
SMPL24_PARENTS: tuple[int, ...] = PARENTS + (20, 21)

JOINT_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}
# Left/right pairs, for mirroring.
MIRROR_PAIRS: tuple[tuple[int, int], ...] = ((1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21))
FOOT_JOINTS = (7, 8, 10, 11)  # left/right ankle, left/right toe ("foot" in SMPL is the toe)

REST_OFFSETS = np.array(
    [
        [0.000, 0.000, 0.000],    # pelvis (root; its offset is unused)
        [0.059, -0.091, -0.014],  # left_hip
        [-0.059, -0.091, -0.014], # right_hip
        [0.000, 0.109, -0.024],   # spine1
        [0.043, -0.376, 0.008],   # left_knee
        [-0.043, -0.376, 0.008],  # right_knee
        [0.000, 0.135, 0.003],    # spine2
        [-0.015, -0.398, -0.037], # left_ankle
        [0.015, -0.398, -0.037],  # right_ankle
        [0.000, 0.053, 0.025],    # spine3
        [0.026, -0.056, 0.119],   # left_foot (toe)
        [-0.026, -0.056, 0.119],  # right_foot (toe)
        [0.000, 0.214, -0.033],   # neck
        [0.078, 0.121, -0.018],   # left_collar
        [-0.078, 0.121, -0.018],  # right_collar
        [0.000, 0.089, 0.050],    # head
        [0.121, 0.045, -0.019],   # left_shoulder
        [-0.121, 0.045, -0.019],  # right_shoulder
        [0.256, -0.013, -0.027],  # left_elbow
        [-0.256, -0.013, -0.027], # right_elbow
        [0.267, 0.009, -0.006],   # left_wrist
        [-0.267, 0.009, -0.006],  # right_wrist
    ],
    dtype=np.float32,
)


SKULL = 0.17  # metres of head above the head joint, in standing_height


def rest_offsets(height: float | None = None) -> np.ndarray:
    """The neutral rest offsets (22, 3), optionally scaled to a standing height in metres."""
    off = REST_OFFSETS.copy()
    if height is not None:  # the skull allowance in standing_height is a constant, not scaled
        off *= (height - SKULL) / (standing_height(REST_OFFSETS) - SKULL)
    return off


def rest_joints(offsets: np.ndarray) -> np.ndarray:
    """Joint positions (22, 3) of the rest pose with the pelvis at the origin."""
    j = np.zeros((len(offsets), 3), dtype=np.float64)
    for i, p in enumerate(PARENTS[: len(offsets)]):
        if p >= 0:
            j[i] = j[p] + offsets[i]
    return j


def standing_height(offsets: np.ndarray) -> float:
    """Head joint to toe height of the rest pose, plus ~0.17 m of skull above the head joint."""
    j = rest_joints(offsets)
    return float(j[15, 1] - j[[10, 11], 1].min() + SKULL)


def pelvis_height(offsets: np.ndarray) -> float:
    """Height of the pelvis when standing in the rest pose with the lowest foot joint on the
    floor (the HumanML3D floor convention: floor = lowest foot joint)."""
    j = rest_joints(offsets)
    return float(-j[list(FOOT_JOINTS), 1].min())
