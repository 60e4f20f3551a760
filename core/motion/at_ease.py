"""Standing at ease: the pose a dancer comes to rest in, with a little breathing.

SMPL's rest pose is a T-pose (arms straight out, every rotation the identity). It is the right
reference for offsets and retargeting, and the wrong thing to show: a body that stops in it
looks like a program that crashed. ``at_ease`` is the pose the stream starts from and the one
beat lock's *hold* eases into in silence: arms hanging a little away from the body with the
elbows soft, both feet flat and level under the hips (so they share the weight), the pelvis at
standing height, and a slow breath (about 15 breaths a minute) that lifts the chest and the
shoulders by a few millimetres, so a body at rest still looks alive.

The pose is built from the skeleton's own offsets, so a user's SMPL body stands at ease too.
World frame as everywhere: y up, the body faces +z, the lowest foot joint on the floor.
"""
from __future__ import annotations

import numpy as np

from core.motion.fk import forward_kinematics
from core.motion.skeleton import JOINT_INDEX, pelvis_height

# Why these angles: the upper arm hangs 8 degrees out from the body's side (not pressed into the
# hip, where the skinned mesh would fold), the elbow is bent 15 degrees forward, as a relaxed arm
# is; the neck leans the head 4 degrees down from the T-pose's level gaze.
ARM_DOWN_DEG = 82.0
ELBOW_DEG = 15.0
HEAD_DOWN_DEG = 4.0
BREATH_PERIOD_S = 4.0  # about 15 breaths a minute, a resting adult's rate
BREATH_CHEST_DEG = 0.8  # the upper spine's lean back at the top of a breath
BREATH_SHOULDER_DEG = 1.2  # the collars' lift at the top of a breath


def _rz(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def breath(t_s: float) -> float:
    """The breath's depth at time ``t_s`` seconds, in [0, 1] (0 breathed out, 1 breathed in);
    smooth, so the body never jerks."""
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * float(t_s) / BREATH_PERIOD_S)


def at_ease_rotations(t_s: float = 0.0) -> np.ndarray:
    """Parent-relative joint rotations (22, 3, 3) of standing at ease at time ``t_s`` (the
    breath); the root's is the identity (facing +z)."""
    R = np.tile(np.eye(3), (22, 1, 1))
    j = JOINT_INDEX
    b = breath(t_s)
    # In the T-pose the left arm points along +x and the right along -x: a turn about z lowers
    # each toward -y. The elbow bends about the forearm's own y axis, which points the hand
    # forward (+z) for the left arm at a negative angle and for the right at a positive one.
    R[j["left_shoulder"]] = _rz(-ARM_DOWN_DEG)
    R[j["right_shoulder"]] = _rz(ARM_DOWN_DEG)
    R[j["left_elbow"]] = _ry(-ELBOW_DEG)
    R[j["right_elbow"]] = _ry(ELBOW_DEG)
    R[j["neck"]] = _rx(HEAD_DOWN_DEG)
    # breathing: the chest leans back a little and the collars rise (about z, as the arms turn)
    R[j["spine3"]] = _rx(-BREATH_CHEST_DEG * b)
    R[j["left_collar"]] = _rz(BREATH_SHOULDER_DEG * b)
    R[j["right_collar"]] = _rz(-BREATH_SHOULDER_DEG * b)
    return R


def at_ease(offsets: np.ndarray, t_s: float = 0.0, heading: np.ndarray | None = None,
            xz: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The at-ease pose of the skeleton ``offsets`` (22, 3) at time ``t_s``.

    ``heading`` (3, 3) turns the body about y (a rotation about y; default facing +z) and ``xz``
    (2,) places its pelvis on the floor (default the origin). Returns ``rotations`` (22, 3, 3),
    ``root`` (3,) and ``joints`` (22, 3) (forward kinematics of the two), float64."""
    offsets = np.asarray(offsets, np.float64)
    if offsets.shape != (22, 3):
        raise ValueError(f"at_ease needs (22, 3) joint offsets, got shape {offsets.shape}")
    R = at_ease_rotations(t_s)
    if heading is not None:
        H = np.asarray(heading, np.float64)
        if H.shape != (3, 3):
            raise ValueError(f"heading must be a (3, 3) rotation, got shape {H.shape}")
        R[0] = H
    root = np.array([0.0, pelvis_height(offsets), 0.0])
    if xz is not None:
        root[[0, 2]] = np.asarray(xz, np.float64).reshape(2)
    joints = forward_kinematics(R, root, offsets)
    return {"rotations": R, "root": root, "joints": joints}


def heading_of(root_rotation: np.ndarray) -> np.ndarray:
    """The turn about y (3, 3) of a global root rotation: where the body faces, level."""
    f = np.asarray(root_rotation, np.float64) @ np.array([0.0, 0.0, 1.0])
    yaw = float(np.arctan2(f[0], f[2]))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
