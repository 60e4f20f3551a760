"""Real human dance already on the G1: import G1 Moves (CC BY 4.0) for the robot and the body.

G1 Moves (M. Chaiet, 2026, github.com/experientialtech/g1-moves) is human dance captured
markerless at 60 fps and retargeted to the Unitree G1 by its authors. Each CSV row (no header,
36 columns) is the G1's root position x y z (metres, MuJoCo's z-up world), its root quaternion
x y z w, then the 29 joint angles (radians) in ``robot.model.JOINT_NAMES`` order. The data is
read from a folder the user gives; nothing of it is kept in this repository.

``import_g1moves(src, out)`` finds every ``*.csv`` under ``src`` (for G1 Moves:
``dance/<clip>/retarget/<clip>.csv``), checks each (``read_g1moves_csv``: 36 columns, at least
``MIN_SECONDS``, finite, unit quaternions, joints within the model's limits, feet on the floor)
and writes, per clip that passes:

- ``robot/<id>.npz``: the robot reference at 50 Hz in the project's qpos format (N, 36: free
  root x y z, qw qx qy qz, then the 29 joints), with the keys ``discoforcing robot --out`` writes
  (``qpos``, ``reference``, ``joint_names``, ``fps``, ``meta``), so ``discoforcing robot
  --reference`` plays it with no retargeting;
- ``motion/<id>.npz``: the same dance on the SMPL body (``core.motion.io`` schema, 30 fps,
  ``audio`` absent: the captures have no music), canonicalized like the other importers' clips;
- ``index.json`` in the corpus format, with ``failed`` naming every file that did not import
  and why, and the fit figures of ``fit_report``.

The body (``fit_smpl``), per 30 fps frame (every other capture frame):

1. MuJoCo forward kinematics of the G1 gives its link frames. The 22 SMPL joints are read off
   them (``LANDMARKS``: hips at the hip-roll link, knees, ankles at the ankle-roll link, toes at
   the sole's ball, shoulders at the shoulder-roll link, elbows, wrists at the wrist-yaw link).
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

``fit_report`` gives the fit error per joint (mean and worst distance between the fitted
body's joints and their targets over all frames).
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from core.motion.canonical import canonicalize, facing_angle
from core.motion.fk import forward_kinematics
from core.motion.ik import ground_pose
from core.motion.io import Motion, save_motion
from core.motion.skeleton import JOINT_NAMES as SMPL_NAMES
from core.motion.skeleton import NUM_JOINTS, PARENTS, REST_OFFSETS, pelvis_height, rest_offsets
from robot.frames import C_YUP_TO_ZUP, C_ZUP_TO_YUP
from robot.model import JOINT_NAMES, NQ, load_g1, tpose_qpos
from robot.resample import resample_offline
from robot.sim import FALL_TILT_COS

SOURCE_FPS = 60
BODY_FPS = 30
REF_FPS = 50
MIN_SECONDS = 2.0
LIMIT_TOL_RAD = 1e-3  # the captures sit on the model's limits to rounding
QUAT_TOL = 1e-3
FLOOR_TOL_M = 0.03  # the clip's lowest sole point must be within this of the floor
PENETRATION_TOL_M = 0.03  # and no frame's sole deeper than this below it
CONTACT_M = 0.015  # a G1 foot rests on the floor: sole within this ...
CONTACT_SPEED = 0.10  # ... and slower than this (m/s, horizontal; a G1 foot gliding faster is not held)
FOOT_FLOOR_MAX_M = 0.03
REGROUND_BAND_M = 0.06  # a G1 whose lowest sole is this close to the floor is standing
REGROUND_SMOOTH_S = 0.2
BLEND_FRAMES = 3  # foot targets ease in and out of a planted stretch over this many frames
LICENCE = ("CC BY 4.0: G1 Moves: Motion Capture Dataset for the Unitree G1 Humanoid Robot, M. Chaiet, 2026, "
           "github.com/experientialtech/g1-moves")
PERFORMERS = {"J": "Jasmine Coro", "B": "Mitch Chaiet", "M": "Mike Gassaway"}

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


class G1MovesError(ValueError):
    """One capture file that cannot be imported; the message names the file and the problem."""


# --------------------------------------------------------------------------- reading, checks


def read_g1moves_csv(path: str | Path, g1=None) -> np.ndarray:
    """One G1 Moves CSV as qpos (N, 36) at 60 fps (quaternion reordered to w x y z), after the
    checks of the module doc; ``G1MovesError`` naming the file and the first problem."""
    path = Path(path)
    try:
        a = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    except (ValueError, OSError) as e:
        raise G1MovesError(f"{path}: not a numeric CSV ({e})") from e
    if a.ndim != 2 or a.shape[1] != NQ:
        raise G1MovesError(f"{path}: has {a.shape[1] if a.ndim == 2 else '?'} columns, expected {NQ} "
                           "(root x y z, quaternion x y z w, 29 joint angles)")
    if a.shape[0] < MIN_SECONDS * SOURCE_FPS:
        raise G1MovesError(f"{path}: {a.shape[0]} rows ({a.shape[0] / SOURCE_FPS:.2f} s at 60 fps); "
                           f"need at least {MIN_SECONDS:g} s")
    bad = ~np.isfinite(a)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise G1MovesError(f"{path}: NaN or inf at row {r + 1}, column {c + 1}")
    qn = np.linalg.norm(a[:, 3:7], axis=1)
    if np.any(np.abs(qn - 1.0) > QUAT_TOL):
        r = int(np.argmax(np.abs(qn - 1.0)))
        raise G1MovesError(f"{path}: root quaternion at row {r + 1} has norm {qn[r]:.4f}, expected 1")
    g1 = g1 or load_g1(harness=False)
    joints = a[:, 7:]
    below = g1.lower - LIMIT_TOL_RAD - joints
    above = joints - g1.upper - LIMIT_TOL_RAD
    excess = np.maximum(below, above)
    if np.any(excess > 0):
        r, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        raise G1MovesError(f"{path}: {JOINT_NAMES[j]} = {joints[r, j]:.4f} rad at row {r + 1} is outside its limits "
                           f"[{g1.lower[j]:.4f}, {g1.upper[j]:.4f}]")
    q = np.empty_like(a)
    q[:, :3] = a[:, :3]
    q[:, 3] = a[:, 6]
    q[:, 4:7] = a[:, 3:6]
    q[:, 3:7] /= qn[:, None]
    q[:, 7:] = np.clip(joints, g1.lower, g1.upper)
    return q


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


def reground(qpos: np.ndarray, fps: int = SOURCE_FPS) -> tuple[np.ndarray, dict[str, float]]:
    """Put the support foot on the floor in every frame where the G1 stands.

    The captures were grounded once per clip (their lowest foot point over the whole take on
    z = 0), and in some takes the floor drifts: the standing foot hovers 2-4 cm above it for
    long stretches, which in physics hangs the robot in its harness. Where the lowest sole
    point is within ``REGROUND_BAND_M`` of the floor, the root height is shifted so that it is
    on it; elsewhere (a hop, a jump) the shift is interpolated between the neighbouring
    standing frames, and the shift is smoothed over ``REGROUND_SMOOTH_S``, so jumps keep their
    height above the floor. Returns the qpos and the shift's figures (m)."""
    from scipy.ndimage import uniform_filter1d

    kin = g1_kinematics(qpos)
    low = np.minimum(kin.sole_points("left")[..., 2].min(axis=1), kin.sole_points("right")[..., 2].min(axis=1))
    stand = low < REGROUND_BAND_M
    t = np.arange(len(qpos))
    shift = np.interp(t, t[stand], low[stand]) if stand.any() else np.zeros(len(qpos))
    shift = uniform_filter1d(shift, max(1, int(round(REGROUND_SMOOTH_S * fps))), mode="nearest")
    out = qpos.copy()
    out[:, 2] -= shift
    return out, {"shift_mean_m": float(np.mean(shift)), "shift_max_abs_m": float(np.max(np.abs(shift))),
                 "standing_share": float(np.mean(stand))}


def check_feet(path: Path, kin: G1Kinematics) -> dict[str, float]:
    """Feet on the floor: the lowest sole point of the clip within ``FLOOR_TOL_M`` of z = 0 and
    no frame deeper than ``PENETRATION_TOL_M``. Returns the floor figures; raises otherwise."""
    soles = np.concatenate([kin.sole_points("left")[..., 2], kin.sole_points("right")[..., 2]], axis=1)
    low = soles.min(axis=1)  # (T,) lowest sole point per frame
    lowest = float(low.min())
    if lowest < -PENETRATION_TOL_M:
        r = int(np.argmin(low))
        raise G1MovesError(f"{path}: a foot is {-lowest * 100:.1f} cm below the floor at frame {r} (60 fps)")
    if lowest > FLOOR_TOL_M:
        raise G1MovesError(f"{path}: the feet never come within {FLOOR_TOL_M * 100:.0f} cm of the floor "
                           f"(lowest sole point {lowest * 100:.1f} cm): is the root height right?")
    return {"lowest_sole_m": lowest, "median_support_height_m": float(np.median(low)),
            "airborne_share": float(np.mean(low > 0.05))}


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
    """The body's clip (30 fps, y up, not yet canonicalized) and how well it fits."""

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


def fit_smpl(qpos: np.ndarray, fps: int = BODY_FPS, offsets: np.ndarray | None = None) -> SMPLFit:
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


# --------------------------------------------------------------------------- the importer


def clip_id(path: Path) -> str:
    return path.stem


def _rel(target: Path, start: Path) -> str:
    return os.path.relpath(Path(target).resolve(), Path(start).resolve())


def save_reference(path: str | Path, qpos50: np.ndarray, meta: dict[str, Any]) -> Path:
    """A 50 Hz robot reference in the keys ``discoforcing robot --out`` writes."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    q = np.asarray(qpos50, dtype=np.float32)
    with open(path, "wb") as fh:
        np.savez(fh, qpos=q, reference=q, joint_names=np.asarray(JOINT_NAMES), fps=np.asarray(REF_FPS),
                 meta=np.asarray(json.dumps(meta, default=float)))
    return path


def load_reference(path: str | Path) -> tuple[np.ndarray, dict[str, Any]]:
    """(qpos (N, 36) at 50 Hz, meta) of a robot reference ``.npz``; ValueError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such robot reference")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 - zip errors, object arrays
        raise ValueError(f"{path}: not a readable .npz ({e})") from e
    if "reference" not in data and "qpos" not in data:
        raise ValueError(f"{path}: no 'reference' or 'qpos' array (not a robot reference)")
    q = np.asarray(data.get("reference", data.get("qpos")), dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != NQ or len(q) < 2:
        raise ValueError(f"{path}: robot reference has shape {q.shape}, expected (N >= 2, {NQ})")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{path}: robot reference contains NaN or inf")
    fps = int(data["fps"]) if "fps" in data else REF_FPS
    if fps != REF_FPS:
        raise ValueError(f"{path}: robot reference at {fps} Hz, expected {REF_FPS} Hz")
    names = tuple(str(n) for n in data["joint_names"]) if "joint_names" in data else JOINT_NAMES
    if names != JOINT_NAMES:
        raise ValueError(f"{path}: joint order differs from robot.model.JOINT_NAMES")
    meta = json.loads(str(data["meta"])) if "meta" in data else {}
    return q, meta


def split_of(names: list[str]) -> dict[str, str]:
    """Deterministic halves: sorted names alternate train, test (the test half is held out)."""
    return {n: ("train" if i % 2 == 0 else "test") for i, n in enumerate(sorted(names))}


def import_g1moves(src: str | Path, out: str | Path, height: float | None = None,
                   max_clips: int | None = None) -> dict[str, Any]:
    """Import every CSV under ``src`` into ``out`` (module doc); returns the report."""
    src, out = Path(src), Path(out)
    if not src.is_dir():
        raise FileNotFoundError(f"{src}: no such folder (G1 Moves keeps dance/<clip>/retarget/<clip>.csv there)")
    files = sorted(src.rglob("*.csv"), key=lambda p: p.stem)
    if not files:
        raise FileNotFoundError(f"{src}: no .csv capture files under it")
    if max_clips is not None:
        files = files[:max_clips]
    names = [clip_id(p) for p in files]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{src}: clip names {dup} occur more than once")
    splits = split_of(names)
    off = REST_OFFSETS.astype(np.float64) if height is None else rest_offsets(height).astype(np.float64)
    g1 = load_g1(harness=False)
    report: dict[str, Any] = {"source": "g1moves", "src": str(src), "out": str(out), "failed": [], "warnings": []}
    clips, errs, dists = [], [], []
    t0 = time.perf_counter()
    for path in files:
        cid = clip_id(path)
        try:
            q60 = read_g1moves_csv(path, g1)
            floor = check_feet(path, g1_kinematics(q60[::6]))  # every 10th of a second suffices
            q60, floor["reground"] = reground(q60)
            q50 = resample_offline(q60, SOURCE_FPS, REF_FPS)
            q30 = q60[::2]
            fit = fit_smpl(q30, BODY_FPS, off)
        except (G1MovesError, ValueError, OSError) as e:
            report["failed"].append({"name": path.name, "error": str(e)})
            continue
        rot, root, joints = canonicalize(fit.rotations, fit.root, off)
        yaw = float(facing_angle(forward_kinematics(fit.rotations[:1], fit.root[:1], off))[0])
        err = fit_errors(fit)
        errs.append(np.linalg.norm(fit.joints - fit.targets, axis=-1))
        dists.append(fit.landmark_dist)
        meta = {"source": "g1moves", "sequence": cid, "file": _rel(path, src), "original_fps": SOURCE_FPS,
                "split": splits[cid], "licence": LICENCE, "performer": PERFORMERS.get(cid.split("_")[0], "unknown"),
                "offsets": "REST_OFFSETS" if height is None else f"rest_offsets({height})",
                "g1_travel_scale": fit.scale, "floor": floor, "canonical_yaw_rad": yaw,
                "fit_error_m": {n: round(v["mean_m"], 5) for n, v in err.items()},
                "rigid_on_g1": list(RIGID_ON_G1)}
        npz = out / "motion" / f"{cid}.npz"
        m = Motion(rotations=rot, root=root, offsets=off, joints=joints, fps=BODY_FPS, meta=meta)
        save_motion(npz, m, {"contact": fit.contact.astype(np.int8)})
        ref = out / "robot" / f"{cid}.npz"
        save_reference(ref, q50, {"source": "g1moves", "sequence": cid, "licence": LICENCE, "original_fps": SOURCE_FPS,
                                  "mode": "reference", "motion": _rel(npz, ref.parent)})
        clips.append({"id": cid, "motion": _rel(npz, out), "audio": None, "robot": _rel(ref, out),
                      "split": splits[cid], "style": "human", "seconds": round(len(m) / BODY_FPS, 4),
                      "frames": len(m), "robot_frames": int(len(q50)), "licence": LICENCE,
                      "performer": meta["performer"]})
    out.mkdir(parents=True, exist_ok=True)
    fr = fit_report(np.concatenate(errs, axis=0), np.concatenate(dists, axis=0)) if errs else {}
    index = {"version": 1, "fps": BODY_FPS, "sr": 22050, "source": "g1moves", "licence": LICENCE,
             "clips": clips, "failed": report["failed"], "fit_error": fr}
    (out / "index.json").write_text(json.dumps(index, indent=1) + "\n")
    report.update(clips=len(clips), seconds=round(float(sum(c["seconds"] for c in clips)), 3),
                  splits={s: sum(c["split"] == s for c in clips) for s in ("train", "val", "test")},
                  index=str(out / "index.json"), fit_error=fr, elapsed_s=round(time.perf_counter() - t0, 1))
    return report


def fit_report(err: np.ndarray, landmark_dist: np.ndarray | None = None) -> dict[str, Any]:
    """Per joint mean / worst fit error (cm) over all frames ``err`` (T, 22) in metres; with
    ``landmark_dist`` (T, 22), also the mean pelvis-relative distance of each joint from its G1
    landmark scaled by the travel scale (the two bodies' proportions differ: not a fit error)."""
    per = {}
    for j, n in enumerate(SMPL_NAMES):
        per[n] = {"mean": round(100 * float(err[:, j].mean()), 3), "max": round(100 * float(err[:, j].max()), 3)}
        if landmark_dist is not None and np.all(np.isfinite(landmark_dist[:, j])):
            per[n]["g1_landmark_mean"] = round(100 * float(landmark_dist[:, j].mean()), 2)
    return {"per_joint_cm": per,
            "mean_cm": round(100 * float(err.mean()), 3), "max_cm": round(100 * float(err.max()), 3),
            "frames": int(err.shape[0])}


# --------------------------------------------------------------------------- playing it


def play_reference(path: str | Path, mode: str = "physics", *, harness: bool = True, policy=None):
    """Play a 50 Hz reference file on the simulated G1 (no retargeting): a ``robot.run.RobotResult``."""
    from robot.run import RobotResult, simulate_reference
    from robot.sim import REF_HZ

    if mode not in ("kinematic", "physics"):
        raise ValueError(f"mode must be 'kinematic' or 'physics', got {mode!r}")
    ref, _ = load_reference(path)
    out, metrics, log, _ = simulate_reference(ref, mode, harness=harness, policy=policy)
    return RobotResult(qpos=out, reference=ref, joint_names=JOINT_NAMES, fps=REF_HZ,
                       metrics={"reference": str(path), **metrics}, log=log)


# --------------------------------------------------------------------------- physics table

SUMMARY_KEYS = ("seconds", "falls", "tracking_error_rad", "harness_weight_share", "harness_force_n_mean",
                "harness_moment_nm_mean", "torque_saturation", "foot_slip_m_per_s", "ref_foot_slip_m_per_s",
                "limit_hits", "self_collisions", "penetration_max_m")


def reference_clip_figures(ref: np.ndarray) -> dict[str, Any]:
    """Physics and kinematic figures of one 50 Hz reference, as ``robot.report.run_clip`` gives
    for a retargeted motion (without the retarget's residuals: there is no retargeting here)."""
    from robot.run import simulate_reference

    _, kin, _, _ = simulate_reference(ref, "kinematic")
    c0 = time.thread_time()
    _, phys, log, _ = simulate_reference(ref, "physics")
    cpu = time.thread_time() - c0
    fig = {k: v for k, v in phys.items() if k not in ("mode", "harness", "self_collision_pairs")}
    fig["self_collision_pairs"] = dict(list(phys["self_collision_pairs"].items())[:5])
    fig["sim_cpu_rtf"] = phys["seconds"] / cpu if cpu > 0 else 0.0
    fig["ref_foot_slip_m_per_s"] = kin["foot_slip_m_per_s"]
    fig["ref_penetration_max_m"] = kin["penetration_max_m"]
    fig["log"] = log[:5]
    kin_ref = g1_kinematics(ref)
    tilt = kin_ref.xmat[:, kin_ref.body["torso_link"], 2, 2] < FALL_TILT_COS
    fig["ref_tilt_past_60_s"] = float(tilt.sum()) / REF_FPS  # the sim's fall test fires on these by itself
    return fig


def _summary(figs: list[dict[str, Any]]) -> dict[str, Any]:
    from robot.report import aggregate

    ok = [f for f in figs if "error" not in f]
    out = aggregate(ok) if ok else {"clips": 0}
    out["failed_clips"] = [f["id"] for f in figs if "error" in f]
    if ok and all("ref_tilt_past_60_s" in f for f in ok):
        out["ref_tilt_past_60_s"] = float(sum(f["ref_tilt_past_60_s"] for f in ok))
    return out


def physics_report(human_dir: str | Path, out_dir: str | Path, synth_dir: str | Path | None = None,
                   synth_split: str = "test", model_dir: str | Path | None = None,
                   max_clips: int | None = None, verbose: bool = False) -> dict[str, Any]:
    """The G1 in physics on every imported real dance clip (its own reference, no retargeting),
    beside the same figures for a synthesized corpus split and for a folder of generated motion
    (both retargeted first, ``robot.report.run_clip``). A clip that fails is a row with its error,
    never dropped. Writes ``human_dance.json`` and ``human_dance.md`` into ``out_dir``."""
    from core.data.index import read_index
    from core.motion.io import load_motion
    from robot.report import run_clip

    human_dir = Path(human_dir)
    idx = read_index(human_dir)
    sets: dict[str, list[dict[str, Any]]] = {"human": []}
    t0 = time.perf_counter()
    human = [c for c in idx["clips"] if c.get("robot")][:max_clips]
    if not human:
        raise ValueError(f"{human_dir}: no clips with a robot reference (import with 'data import-g1moves')")
    for c in human:
        try:
            ref, _ = load_reference(human_dir / c["robot"])
            fig = reference_clip_figures(ref)
        except Exception as e:  # noqa: BLE001 - a failing clip is a row, not a crash
            fig = {"error": f"{type(e).__name__}: {e}", "seconds": c.get("seconds", 0.0)}
        fig.update(id=c["id"], split=c.get("split"))
        sets["human"].append(fig)
        if verbose:
            print(f"human {c['id']}: {fig.get('harness_weight_share', fig.get('error'))}", flush=True)
    jobs: list[tuple[str, str, Path]] = []
    if synth_dir is not None:
        sidx = read_index(synth_dir)
        splits = {s.strip() for s in synth_split.split(",")}
        jobs += [("synthesized", c["id"], Path(synth_dir) / c["motion"]) for c in sidx["clips"]
                 if synth_split == "all" or c.get("split") in splits][:max_clips]
    if model_dir is not None:
        files = sorted(Path(model_dir).glob("*.npz"))
        if not files:
            raise ValueError(f"{model_dir}: no generated .npz motion files")
        jobs += [("model", p.stem, p) for p in files][:max_clips] if max_clips else [("model", p.stem, p) for p in files]
    for name, cid, path in jobs:
        try:
            fig, _ = run_clip(load_motion(path))
        except Exception as e:  # noqa: BLE001
            fig = {"error": f"{type(e).__name__}: {e}", "seconds": 0.0}
        fig.update(id=cid)
        sets.setdefault(name, []).append(fig)
        if verbose:
            print(f"{name} {cid}: {fig.get('harness_weight_share', fig.get('error'))}", flush=True)
    report = {"human": str(human_dir), "synthesized": str(synth_dir) if synth_dir else None,
              "synth_split": synth_split, "model": str(model_dir) if model_dir else None,
              "elapsed_s": round(time.perf_counter() - t0, 1),
              "summary": {k: _summary(v) for k, v in sets.items()}, "per_clip": sets}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "human_dance.json").write_text(json.dumps(report, indent=1, default=float) + "\n")
    (out_dir / "human_dance_table.md").write_text(physics_markdown(report) + "\n")
    return report


def _row(name: str, a: dict[str, Any], clips: Any) -> str:
    if "error" in a:
        return f"| {name} | {clips} | {a.get('seconds', 0):.0f} | failed: {a['error']} |" + " |" * 10
    tilt = a.get("ref_tilt_past_60_s")
    tilt_s = "n/a" if tilt is None else f"{tilt:.1f}"
    return (f"| {name} | {clips} | {a['seconds']:.0f} | {a['falls']:.0f} | {a['tracking_error_rad']:.3f} "
            f"| {100 * a['harness_weight_share']:.0f}% | {a['harness_force_n_mean']:.0f} | {a['harness_moment_nm_mean']:.1f} "
            f"| {100 * a['torque_saturation']:.2f}% | {a['foot_slip_m_per_s']:.2f} ({a['ref_foot_slip_m_per_s']:.2f}) "
            f"| {a['limit_hits']:.0f} | {a['self_collisions']:.0f} | {tilt_s} |")


def physics_markdown(report: dict[str, Any]) -> str:
    """Two tables: one row per set (length-weighted), then one row per real dance clip."""
    head = ("| {} | clips | s | falls | tracking rad | harness weight share | harness abs force N | harness moment Nm "
            "| torque sat. | foot slip m/s (ref) | limit hits | self-coll. | ref torso past 60 deg, s |")
    sep = "|" + "|".join(["---"] * 13) + "|"
    lines = [head.format("set"), sep]
    for name, a in report["summary"].items():
        lines.append(_row(name, a, a.get("clips", 0)))
        if a.get("failed_clips"):
            lines.append(f"| {name}: failed | {len(a['failed_clips'])} | {', '.join(a['failed_clips'])} |" + " |" * 10)
    lines += ["", head.format("real dance clip"), sep]
    for f in report["per_clip"]["human"]:
        lines.append(_row(f"{f['id']} ({f.get('split')})", f, 1))
    return "\n".join(lines)


class ReferencePlayer:
    """A 50 Hz reference on the live simulated G1, following a 30 fps playhead (the studio's
    motion playback of an imported clip): ``push_index(i)`` asks for music frame ``i``; a
    background thread steps the simulator through every reference sample up to that time
    (``set_mode`` kinematic / physics / off; a jump back re-seats the robot). The same
    consumer methods as ``robot.run.LiveRobot`` (``latest_body_poses``, ``latest_qpos``,
    ``metrics``, ``last_error``, ``sim``)."""

    def __init__(self, reference: str | Path | np.ndarray, mode: str = "kinematic", *, harness: bool = True,
                 policy=None, fps_in: int = BODY_FPS):
        import threading

        from robot.sim import MODES, G1Sim

        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.reference = reference if isinstance(reference, np.ndarray) else load_reference(reference)[0]
        self.fps_in = int(fps_in)
        self._mode = mode
        self.sim = G1Sim("kinematic" if mode == "off" else mode, policy=policy, harness=harness)
        self._lock = threading.Lock()
        self._want = threading.Condition(self._lock)
        self._target = -1
        self._next = 0
        self._stop = False
        self._poses = None
        self._qpos = None
        self.last_error: str | None = None
        self.samples_done = 0
        self._thread = threading.Thread(target=self._run, name="ReferencePlayer", daemon=True)

    def start(self) -> "ReferencePlayer":
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        with self._want:
            self._stop = True
            self._want.notify_all()
        self._thread.join(timeout)

    @property
    def mode(self) -> str:
        return self._mode

    def set_mode(self, mode: str) -> None:
        from robot.sim import MODES

        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        with self._want:
            if mode != "off" and mode != self._mode:
                self.sim.set_mode(mode)
                self.sim.reseat()
            self._mode = mode

    def sample_for(self, index: int) -> int:
        """The reference sample at music frame ``index`` (clamped to the clip)."""
        return int(min(len(self.reference) - 1, max(0, index * REF_FPS // self.fps_in)))

    def push_index(self, index: int) -> None:
        with self._want:
            self._target = self.sample_for(index)
            self._want.notify_all()

    def wait_idle(self, timeout: float = 5.0) -> bool:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            with self._lock:
                if self._next > self._target:
                    return True
            time.sleep(0.002)
        return False

    def _run(self) -> None:
        from robot.visual import body_poses_yup

        while True:
            with self._want:
                while not self._stop and (self._next > self._target or self._mode == "off"):
                    self._want.wait(0.05)
                if self._stop:
                    return
                if self._target < self._next - 1:  # the playhead jumped back: start over there
                    self._next = self._target
                    self.sim.reseat()
                k = self._next
            try:
                self.sim.step(self.reference[k])
                poses = body_poses_yup(self.sim.data)
                with self._lock:
                    self._qpos = self.sim.data.qpos.copy()
                    self._poses = poses
                    self._next = k + 1
                    self.samples_done += 1
            except Exception as e:  # noqa: BLE001 - keep playing
                self.last_error = f"{type(e).__name__}: {e}"
                with self._lock:
                    self._next = k + 1

    def latest_body_poses(self):
        with self._lock:
            return None if self._poses is None else (self._poses[0].copy(), self._poses[1].copy())

    def latest_qpos(self):
        with self._lock:
            return None if self._qpos is None else self._qpos.copy()

    def metrics(self) -> dict[str, Any]:
        return {"mode": self._mode, "sim_rtf": self.sim.rtf, "samples_done": self.samples_done,
                "reference_samples": len(self.reference), "last_error": self.last_error, **self.sim.metrics.summary()}


def reference_beside(motion_path: str | Path) -> Path | None:
    """The robot reference that ``import_g1moves`` wrote beside an imported body clip
    (``<corpus>/robot/<id>.npz`` for ``<corpus>/motion/<id>.npz``), or None."""
    p = Path(motion_path)
    cand = p.parent.parent / "robot" / p.name
    return cand if p.parent.name == "motion" and cand.is_file() else None
