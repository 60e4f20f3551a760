"""The one place where our y-up world meets MuJoCo's z-up world.

Ours (DESIGN.md): y up, the body faces +z, its left is +x, floor y = 0.
MuJoCo (the G1 model): z up, the robot faces +x, its left is +y, floor z = 0.

So forward z -> x, left x -> y, up y -> z: a cyclic permutation of the axes, a proper
rotation ``C`` (det +1) with ``p_zup = C @ p_yup``. A world rotation ``R`` (mapping a body's
frame to the world) converts as ``C @ R @ C.T``; a rotation whose source frame is a human
bone frame expressed in y-up axes converts as ``C @ R`` (``yup_to_zup_frame``).
"""
from __future__ import annotations

import numpy as np

# p_zup = C @ p_yup
C_YUP_TO_ZUP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
C_ZUP_TO_YUP = C_YUP_TO_ZUP.T
# The same rotation as a (w, x, y, z) quaternion: 120 degrees about (1, 1, 1)/sqrt(3).
Q_YUP_TO_ZUP = np.array([0.5, 0.5, 0.5, 0.5])
Q_ZUP_TO_YUP = np.array([0.5, -0.5, -0.5, -0.5])


def yup_to_zup(points: np.ndarray) -> np.ndarray:
    """Points or vectors (..., 3) from our y-up world to MuJoCo's z-up world."""
    p = np.asarray(points)
    return p[..., [2, 0, 1]]


def zup_to_yup(points: np.ndarray) -> np.ndarray:
    """Points or vectors (..., 3) from MuJoCo's z-up world to our y-up world."""
    p = np.asarray(points)
    return p[..., [1, 2, 0]]


def rotation_yup_to_zup(R: np.ndarray) -> np.ndarray:
    """World rotations (..., 3, 3) expressed in y-up axes -> the same rotations in z-up axes
    (``C R C^T``): both source and target frames change axes."""
    return C_YUP_TO_ZUP @ np.asarray(R) @ C_ZUP_TO_YUP


def rotation_zup_to_yup(R: np.ndarray) -> np.ndarray:
    """Inverse of ``rotation_yup_to_zup``."""
    return C_ZUP_TO_YUP @ np.asarray(R) @ C_YUP_TO_ZUP


def yup_to_zup_frame(R: np.ndarray) -> np.ndarray:
    """Orientation of a frame (..., 3, 3) in the y-up world -> the same frame's orientation in
    the z-up world (only the world axes change: ``C R``)."""
    return C_YUP_TO_ZUP @ np.asarray(R)


def zup_to_yup_frame(R: np.ndarray) -> np.ndarray:
    """Orientation of a frame (..., 3, 3) in MuJoCo's world -> in our y-up world (``C^T R``);
    this is what a y-up viewer needs for a body whose vertices are in the body frame."""
    return C_ZUP_TO_YUP @ np.asarray(R)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) wxyz quaternions."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], -1)


def zup_to_yup_frame_quat(wxyz: np.ndarray) -> np.ndarray:
    """``zup_to_yup_frame`` for (..., 4) wxyz quaternions (e.g. MuJoCo's ``data.xquat``)."""
    return quat_mul(np.broadcast_to(Q_ZUP_TO_YUP, np.shape(wxyz)), wxyz)


def yup_to_zup_frame_quat(wxyz: np.ndarray) -> np.ndarray:
    """``yup_to_zup_frame`` for (..., 4) wxyz quaternions."""
    return quat_mul(np.broadcast_to(Q_YUP_TO_ZUP, np.shape(wxyz)), wxyz)
