"""The SMPL body dancing a G1 qpos clip: the G1's link kinematics and the fit onto them.

``g1_kinematics(qpos)`` runs MuJoCo forward kinematics of the G1 over a clip (``G1Kinematics``:
link frames, sites, the sole points of each foot). ``fit_smpl(qpos)`` puts the same dance on
the SMPL body, per body frame (``core.timebase.FPS``):

1. The G1's link frames give the 22 SMPL joints' landmarks (``LANDMARKS``: hips at the
   hip-roll link, knees, ankles at the ankle-roll link, toes at the sole's ball, shoulders at
   the shoulder-roll link, elbows, wrists at the wrist-yaw link).
2. With the body's proportions: every bone of the body keeps its own length (the neutral rest
   skeleton, or ``rest_offsets(height)``) and takes its direction from the G1: limb bones from
   the G1's segment between the two landmarks; bones the G1 holds rigid (pelvis to hips and
   spine, the torso above its single waist joint: spine, neck, head, collars, shoulders) turn
   with the G1 link that carries them since the shared T-pose (``robot.model.tpose_qpos``).
3. SMPL rotations are fitted to those targets: each bone's world rotation is the change of
   its G1 link since the T-pose (that fixes the twist about the bone, e.g. forearm pronation),
   then the smallest swing that aims the bone at its target direction. Parent-relative
   rotations follow.
4. Root and feet: the pelvis travels where the G1's does, scaled by the ratio of pelvis heights
   (heading follows the pelvis link). Each foot is planted where the robot's is: while a G1
   foot rests on the floor (sole within ``CONTACT_M`` and slower than ``CONTACT_SPEED``) the
   body's foot target stays where it was when the contact began; the foot's height over the
   floor is the G1 sole's clearance, so nothing goes below the floor. Two-bone leg IK
   (``core.motion.ik.ground_pose``) puts ankles and toes on those targets, moving the pelvis
   up only where a leg cannot reach.

What the G1's reduced skeleton cannot express, and so the body does not do here: a spine that
bends over three joints (the G1 bends at one waist joint; spine2 and spine3 stay straight on
spine1), the neck and head (fixed on the chest), the collars (no shoulder shrug), the toes (no
toe joint), and the hands' fingers (outside the 22 joints anyway).

``fit_errors`` gives, per joint, the mean and worst distance between the fitted body's joints
and their targets.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from core.motion.fk import forward_kinematics
from core.motion.ik import ground_pose
from core.motion.skeleton import JOINT_NAMES as SMPL_NAMES
from core.motion.skeleton import NUM_JOINTS, PARENTS, REST_OFFSETS, pelvis_height
from core.timebase import FPS
from robot.frames import C_YUP_TO_ZUP, C_ZUP_TO_YUP
from robot.model import load_g1, tpose_qpos

CONTACT_M = 0.015  # a G1 foot rests on the floor: sole within this ...
CONTACT_SPEED = 0.10  # ... and slower than this (m/s, horizontal; a G1 foot gliding faster is not held)
FOOT_FLOOR_MAX_M = 0.03
BLEND_FRAMES = 3  # foot targets ease in and out of a planted stretch over this many frames

# SMPL joint -> (G1 frame whose origin is the joint, kind). Torso joints have no G1 counterpart.
LANDMARKS: dict[int, tuple[str, str]] = {
    0: ("pelvis", "body"),
    1: ("left_hip_roll_link", "body"), 2: ("right_hip_roll_link", "body"),
    4: ("left_knee_link", "body"), 5: ("right_knee_link", "body"),
    7: ("left_ankle_roll_link", "body"), 8: ("right_ankle_roll_link", "body"),
    10: ("left_toe", "site"), 11: ("right_toe", "site"),
    16: ("left_shoulder_roll_link", "body"), 17: ("right_shoulder_roll_link", "body"),
    18: ("left_elbow_link", "body"), 19: ("right_elbow_link", "body"),
    20: ("left_wrist_yaw_link", "body"), 21: ("right_wrist_yaw_link", "body"),
}
# SMPL joint -> the G1 body whose rotation (since the T-pose) the joint's bone follows.
CARRIER: dict[int, str] = {
    0: "pelvis", 1: "left_hip_yaw_link", 2: "right_hip_yaw_link", 3: "torso_link",
    4: "left_knee_link", 5: "right_knee_link", 6: "torso_link",
    7: "left_ankle_roll_link", 8: "right_ankle_roll_link", 9: "torso_link",
    10: "left_ankle_roll_link", 11: "right_ankle_roll_link", 12: "torso_link",
    13: "torso_link", 14: "torso_link", 15: "torso_link",
    16: "left_shoulder_yaw_link", 17: "right_shoulder_yaw_link",
    18: "left_wrist_roll_link", 19: "right_wrist_roll_link",
    20: "left_wrist_yaw_link", 21: "right_wrist_yaw_link",
}
# Bones (joint -> its child) aimed at the G1's own segment after the carrier's rotation.
AIMED: dict[int, int] = {1: 4, 2: 5, 4: 7, 5: 8, 16: 18, 17: 19, 18: 20, 19: 21}
RIGID_ON_G1 = ("spine2", "spine3", "neck", "head", "left_collar", "right_collar", "left_foot", "right_foot")
FEET = ((7, 10, "left"), (8, 11, "right"))  # (ankle, toe, side)
# Sole points of a G1 foot in the ankle-roll link frame: heel and ball (the toe site).
G1_SOLE = (np.array([-0.05, 0.0, -0.035]), np.array([0.12, 0.0, -0.035]))


@dataclass(frozen=True)
class G1Kinematics:
    """MuJoCo forward kinematics of a qpos clip (z-up world)."""

    xpos: np.ndarray  # (T, nbody, 3)
    xmat: np.ndarray  # (T, nbody, 3, 3)
    site: np.ndarray  # (T, nsite, 3)
    body: dict[str, int]
    sites: dict[str, int]

    def sole_points(self, side: str) -> np.ndarray:
        """(T, 2, 3): heel and ball of a foot's sole, world."""
        b = self.body[f"{side}_ankle_roll_link"]
        return self.xpos[:, b, None, :] + np.einsum("tij,kj->tki", self.xmat[:, b], np.stack(G1_SOLE))

    def landmarks(self) -> dict[int, np.ndarray]:
        """SMPL joint -> (T, 3) position of its G1 landmark (z-up)."""
        out = {}
        for j, (name, kind) in LANDMARKS.items():
            out[j] = self.site[:, self.sites[name]] if kind == "site" else self.xpos[:, self.body[name]]
        return out


_MODEL_CACHE: dict[str, Any] = {}


def _fk_model():
    if "g1" not in _MODEL_CACHE:
        _MODEL_CACHE["g1"] = load_g1(harness=False, toe_sites=True)
    return _MODEL_CACHE["g1"]


def g1_kinematics(qpos: np.ndarray) -> G1Kinematics:
    """Run ``mj_kinematics`` on every frame of ``qpos`` (T, 36)."""
    m = _fk_model().model
    d = mujoco.MjData(m)
    T = len(qpos)
    xpos = np.empty((T, m.nbody, 3))
    xmat = np.empty((T, m.nbody, 3, 3))
    site = np.empty((T, m.nsite, 3))
    for t in range(T):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        xpos[t] = d.xpos
        xmat[t] = d.xmat.reshape(-1, 3, 3)
        site[t] = d.site_xpos
    return G1Kinematics(xpos, xmat, site, {m.body(i).name: i for i in range(m.nbody)},
                        {m.site(i).name: i for i in range(m.nsite)})


# --------------------------------------------------------------------------- the SMPL fit


def _rotation_between_batch(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(T, 3, 3): the smallest rotations taking directions u (T, 3) to v (T, 3)."""
    u = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
    v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    ax = np.cross(u, v)
    s = np.linalg.norm(ax, axis=-1)
    c = np.sum(u * v, axis=-1)
    K = np.zeros(u.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -ax[..., 2], ax[..., 1], -ax[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = ax[..., 2], -ax[..., 1], ax[..., 0]
    f = np.where(s > 1e-9, (1.0 - c) / np.maximum(s * s, 1e-18), 0.5)
    R = np.eye(3) + K + f[..., None, None] * (K @ K)
    flip = (s <= 1e-9) & (c < 0)  # opposite: half turn about any perpendicular axis
    if np.any(flip):
        for t in np.where(flip)[0]:
            p = np.cross(u[t], [1.0, 0, 0] if abs(u[t, 0]) < 0.9 else [0, 1.0, 0])
            p /= np.linalg.norm(p)
            R[t] = 2.0 * np.outer(p, p) - np.eye(3)
    return R


@dataclass(frozen=True)
class SMPLFit:
    """The body's clip (``core.timebase.FPS``, y up, not yet canonicalized) and how well it fits."""

    rotations: np.ndarray  # (T, 22, 3, 3) parent-relative
    root: np.ndarray  # (T, 3)
    joints: np.ndarray  # (T, 22, 3) FK of the above
    targets: np.ndarray  # (T, 22, 3) what the fit aimed at
    contact: np.ndarray  # (T, 2) bool: the G1's left / right foot planted
    scale: float  # pelvis travel scale (body / G1)
    landmark_dist: np.ndarray  # (T, 22) pelvis-relative distance to the scaled G1 landmark (NaN: none)


def _tpose_rotations() -> dict[str, np.ndarray]:
    kin = g1_kinematics(tpose_qpos()[None])
    return {name: kin.xmat[0, i] for name, i in kin.body.items()}


def _plant(free: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Foot targets (T, 3) held at their value at the start of each planted run, eased in and
    out over ``BLEND_FRAMES`` frames."""
    out = free.copy()
    T = len(free)
    t = 0
    while t < T:
        if not contact[t]:
            t += 1
            continue
        e = t
        while e < T and contact[e]:
            e += 1
        if e - t >= 2:
            anchor = free[t].copy()
            anchor[1] = free[t:e, 1].min()  # planted: the run's lowest height
            out[t:e, [0, 2]] = anchor[[0, 2]]
            for k in range(1, BLEND_FRAMES + 1):  # ease out of the run: leave from the anchor
                if e + k - 1 < T and not contact[e + k - 1]:
                    w = k / (BLEND_FRAMES + 1)
                    out[e + k - 1, [0, 2]] = (1 - w) * anchor[[0, 2]] + w * free[e + k - 1, [0, 2]]
            for k in range(1, BLEND_FRAMES + 1):  # ease into it
                if t - k >= 0 and not contact[t - k]:
                    w = k / (BLEND_FRAMES + 1)
                    out[t - k, [0, 2]] = (1 - w) * anchor[[0, 2]] + w * out[t - k, [0, 2]]
        t = e
    return out


def fit_smpl(qpos: np.ndarray, fps: int = FPS, offsets: np.ndarray | None = None) -> SMPLFit:
    """The SMPL body dancing the G1 qpos clip (T, 36) (module doc, steps 1-4)."""
    off = np.asarray(REST_OFFSETS if offsets is None else offsets, dtype=np.float64)
    kin = g1_kinematics(qpos)
    T = len(qpos)
    R0 = _tpose_rotations()
    lm = {j: p @ C_YUP_TO_ZUP for j, p in kin.landmarks().items()}  # z-up -> y-up: p_y = C^T p_z
    # 1-3: world rotations of every joint
    G = np.empty((T, NUM_JOINTS, 3, 3))
    for j, name in CARRIER.items():
        b = kin.body[name]
        D = kin.xmat[:, b] @ R0[name].T  # change since the T-pose, z-up world
        G[:, j] = C_ZUP_TO_YUP @ D @ C_YUP_TO_ZUP
    for j, c in AIMED.items():
        aim = lm[c] - lm[j]
        G[:, j] = _rotation_between_batch(np.einsum("tij,j->ti", G[:, j], off[c]), aim) @ G[:, j]
    # the G1's rigid parts: spine2, spine3, neck, head, collars on spine1; toes on the ankle
    for j in (6, 9, 12, 13, 14, 15):
        G[:, j] = G[:, 3]
    for ankle, toe, _ in FEET:
        G[:, toe] = G[:, ankle]
    rot = np.empty_like(G)
    rot[:, 0] = G[:, 0]
    for j in range(1, NUM_JOINTS):
        rot[:, j] = np.swapaxes(G[:, PARENTS[j]], -1, -2) @ G[:, j]
    # 4: root travel, scaled; targets by bone directions with the body's lengths
    g1_pelvis_h = float(g1_kinematics(tpose_qpos()[None]).xpos[0, kin.body["pelvis"], 2])
    scale = pelvis_height(off) / g1_pelvis_h
    root = lm[0] * scale
    targets = forward_kinematics(rot, root, off)
    for j, c in AIMED.items():  # limb targets follow the G1's segment directions exactly
        d = lm[c] - lm[j]
        d /= np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
        targets[:, c] = targets[:, j] + np.linalg.norm(off[c]) * d
        # the rest of the chain below c moves with it
        for k in range(c + 1, NUM_JOINTS):
            if PARENTS[k] == c:
                targets[:, k] = targets[:, c] + np.einsum("tij,j->ti", G[:, c], off[k])
    # feet: height from the G1's sole clearance, planted while the G1's foot is
    contact = np.zeros((T, 2), dtype=bool)
    dt = 1.0 / fps
    for i, (ankle, toe, side) in enumerate(FEET):
        sole = kin.sole_points(side)  # (T, 2, 3) z-up
        # the captures' floor sits up to a few cm under one foot: measure clearance from the
        # foot's own resting height (its 5th percentile, at most FOOT_FLOOR_MAX_M)
        low = sole[..., 2].min(axis=1)
        clear = np.maximum(low - min(float(np.percentile(low, 5)), FOOT_FLOOR_MAX_M), 0.0)
        foot_xy = sole[..., :2].mean(axis=1)
        speed = np.zeros(T)
        speed[1:] = np.linalg.norm(np.diff(foot_xy, axis=0), axis=1) / dt
        speed[0] = speed[1] if T > 1 else 0.0
        contact[:, i] = (clear < CONTACT_M) & (speed < CONTACT_SPEED)
        heel_rel = np.einsum("tij,j->ti", G[:, ankle], np.array([0.0, off[toe, 1], 0.0]))[:, 1]
        toe_vec = np.einsum("tij,j->ti", G[:, ankle], off[toe])
        free = targets[:, ankle].copy()
        free[:, 1] = clear - np.minimum(heel_rel, toe_vec[:, 1])
        planted = _plant(free, contact[:, i])
        targets[:, ankle] = planted
        targets[:, toe] = planted + toe_vec
    # leg IK onto the foot targets, frame by frame
    root_fit = root.copy()
    for t in range(T):
        r, rt = ground_pose(rot[t], root[t], off, targets[t])
        rot[t], root_fit[t] = r, rt
    joints = forward_kinematics(rot, root_fit, off)
    dist = np.full((T, NUM_JOINTS), np.nan)
    for j, p in lm.items():
        dist[:, j] = np.linalg.norm((joints[:, j] - joints[:, 0]) - scale * (p - lm[0]), axis=-1)
    return SMPLFit(rotations=rot, root=root_fit, joints=joints, targets=targets, contact=contact, scale=scale,
                   landmark_dist=dist)


def fit_errors(fit: SMPLFit) -> dict[str, dict[str, float]]:
    """Per SMPL joint: mean and worst distance (m) between the fitted joint and its target."""
    e = np.linalg.norm(fit.joints - fit.targets, axis=-1)
    return {n: {"mean_m": float(e[:, j].mean()), "max_m": float(e[:, j].max())} for j, n in enumerate(SMPL_NAMES)}
