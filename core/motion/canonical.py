"""HumanML3D / MotionStreamer canonicalization: floor at y = 0, start at the origin, facing +z."""
from __future__ import annotations

import numpy as np

from core.motion.fk import forward_kinematics
from core.motion.rotations import rotation_y
from core.motion.skeleton import FOOT_JOINTS

# Across-body vector from these joints gives the facing direction (HumanML3D's face_joint_indx).
R_HIP, L_HIP, R_SHOULDER, L_SHOULDER = 2, 1, 17, 16


def facing_angle(joints: np.ndarray) -> np.ndarray:
    """Heading angle (..., ) about +y of the body, 0 when facing +z.

    forward = up x across, across = (r_hip - l_hip) + (r_shoulder - l_shoulder), as HumanML3D.
    """
    across = (joints[..., R_HIP, :] - joints[..., L_HIP, :]) + (joints[..., R_SHOULDER, :] - joints[..., L_SHOULDER, :])
    # up x across with up = (0, 1, 0): (across_z, 0, -across_x)
    fx, fz = across[..., 2], -across[..., 0]
    return np.arctan2(fx, fz)


def heading_matrices(joints: np.ndarray) -> np.ndarray:
    """H_t (T, 3, 3): the rotation about +y that turns the body's facing direction into +z
    (so heading-local = H_t @ world)."""
    return rotation_y(-facing_angle(joints).astype(np.float64))


def canonicalize(rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray):
    """Move a clip so that its lowest foot joint over the whole clip is on y = 0, the pelvis
    starts over the origin, and the body faces +z at frame 0.

    Returns (rotations, root, joints) with the root rotation and translation changed only.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    root = np.asarray(root, dtype=np.float64)
    joints = forward_kinematics(rotations, root, offsets)
    Ry = rotation_y(np.asarray(-facing_angle(joints[0]), dtype=np.float64))
    rot = rotations.copy()
    rot[:, 0] = Ry @ rotations[:, 0]
    origin = np.array([joints[0, 0, 0], 0.0, joints[0, 0, 2]])
    new_root = (Ry @ (root - origin)[..., None])[..., 0]
    new_joints = forward_kinematics(rot, new_root, offsets)
    floor = new_joints[:, list(FOOT_JOINTS), 1].min()
    new_root[:, 1] -= floor
    new_joints[..., 1] -= floor
    return rot, new_root, new_joints
