"""The Unitree G1 (29 DoF) MuJoCo model: loading, joint names, limits, PD gains.

``qpos`` layout (nq = 36): free root ``[x, y, z, qw, qx, qy, qz]`` (MuJoCo z-up world, the
robot faces +x) then the 29 hinge joints in MuJoCo order (``JOINT_NAMES``). ``qvel`` has 35
entries (6 root, 29 joints). Actuator ``i`` is a torque motor on joint ``i``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

G1_XML = Path(__file__).resolve().parents[1] / "assets" / "g1" / "g1.xml"
NQ = 36
NV = 35
NUM_JOINTS = 29

JOINT_NAMES: tuple[str, ...] = (
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint", "left_knee_joint",
    "left_ankle_pitch_joint", "left_ankle_roll_joint",
    "right_hip_pitch_joint", "right_hip_roll_joint", "right_hip_yaw_joint", "right_knee_joint",
    "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint",
    "left_shoulder_pitch_joint", "left_shoulder_roll_joint", "left_shoulder_yaw_joint", "left_elbow_joint",
    "left_wrist_roll_joint", "left_wrist_pitch_joint", "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint", "right_elbow_joint",
    "right_wrist_roll_joint", "right_wrist_pitch_joint", "right_wrist_yaw_joint",
)

# Joint velocity limits (rad/s) of the G1 actuators (Unitree 7520-14: 32, 7520-22: 20,
# 5020: 37, 4010: 22), by joint-name pattern.
_VELOCITY_LIMITS = (
    (r".*_hip_pitch_joint|.*_hip_yaw_joint|waist_yaw_joint", 32.0),
    (r".*_hip_roll_joint|.*_knee_joint", 20.0),
    (r".*_wrist_pitch_joint|.*_wrist_yaw_joint", 22.0),
    (r".*", 37.0),
)
NATURAL_FREQ_HZ = 10.0
DAMPING_RATIO = 2.0
# Toe points (sole level, ball of the foot) in the ankle-roll link frame, added for the IK.
TOE_SITE_POS = (0.12, 0.0, -0.035)


@dataclass(frozen=True)
class G1:
    """The loaded model and the per-joint numbers every robot module uses (MuJoCo order)."""

    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    qpos_adr: np.ndarray  # (29,) index of each joint in qpos
    dof_adr: np.ndarray  # (29,) index of each joint in qvel
    lower: np.ndarray  # (29,) joint limits, rad
    upper: np.ndarray
    torque_limit: np.ndarray  # (29,) Nm (actuator ctrlrange)
    velocity_limit: np.ndarray  # (29,) rad/s
    armature: np.ndarray  # (29,) kg m^2
    kp: np.ndarray  # (29,) Nm/rad = armature * (2 pi 10 Hz)^2
    kd: np.ndarray  # (29,) Nm s/rad = 2 * zeta * armature * omega, zeta = 2

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    def body_names(self) -> list[str]:
        return [self.model.body(i).name for i in range(self.model.nbody)]


def _velocity_limit(name: str) -> float:
    for pat, v in _VELOCITY_LIMITS:
        if re.fullmatch(pat, name):
            return v
    raise KeyError(name)


def _spec(xml: Path = G1_XML, *, harness: bool = True, toe_sites: bool = False) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(xml))
    if not harness:
        for eq in list(spec.equalities):
            spec.delete(eq)
    if toe_sites:
        for side in ("left", "right"):
            spec.body(f"{side}_ankle_roll_link").add_site(name=f"{side}_toe", pos=list(TOE_SITE_POS), size=[0.01, 0, 0])
    return spec


def load_model(*, harness: bool = True, toe_sites: bool = False) -> mujoco.MjModel:
    """A fresh ``MjModel`` of the G1 (each call returns a new, independent model).

    ``harness=False`` drops the pelvis weld (used by the IK, which needs no constraints);
    ``toe_sites=True`` adds ``left_toe`` / ``right_toe`` sites at the ball of each foot.
    """
    spec = _spec(harness=harness, toe_sites=toe_sites)
    return spec.compile()


def hinge_joints(m: mujoco.MjModel) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The model's hinge joints in order: names, qpos and dof addresses, lower and upper limits,
    armature, and the actuator force limit (inf where the joint sets none)."""
    js = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    return ([m.joint(j).name for j in js], m.jnt_qposadr[js].copy(), m.jnt_dofadr[js].copy(),
            m.jnt_range[js, 0].copy(), m.jnt_range[js, 1].copy(), m.dof_armature[m.jnt_dofadr[js]].copy(),
            np.where(m.jnt_actfrclimited[js], m.jnt_actfrcrange[js, 1], np.inf))


def load_g1(*, harness: bool = True, toe_sites: bool = False) -> G1:
    """Load the model and collect joint names, limits, torque limits and PD gains."""
    m = load_model(harness=harness, toe_sites=toe_sites)
    names, qadr, dadr, lo, hi, arm, _ = hinge_joints(m)
    if tuple(names) != JOINT_NAMES:
        raise RuntimeError(f"{G1_XML}: unexpected joint order {names}")
    tau = np.zeros(len(names))
    for a in range(m.nu):
        j = m.actuator_trnid[a, 0]
        tau[names.index(m.joint(j).name)] = m.actuator_ctrlrange[a, 1]
    arm = np.asarray(arm)
    omega = 2.0 * np.pi * NATURAL_FREQ_HZ
    return G1(
        model=m, joint_names=tuple(names), qpos_adr=np.asarray(qadr), dof_adr=np.asarray(dadr),
        lower=np.asarray(lo), upper=np.asarray(hi), torque_limit=tau,
        velocity_limit=np.array([_velocity_limit(n) for n in names]), armature=arm,
        kp=arm * omega**2, kd=2.0 * DAMPING_RATIO * arm * omega,
    )


def actuator_joint_order(m: mujoco.MjModel) -> np.ndarray:
    """For each actuator, the index (into ``JOINT_NAMES``) of the joint it drives."""
    return np.array([JOINT_NAMES.index(m.joint(m.actuator_trnid[a, 0]).name) for a in range(m.nu)])


def tpose_qpos(g1: G1 | None = None) -> np.ndarray:
    """The G1 in the human rest pose (T-pose): arms straight out sideways, palms down, legs
    straight, pelvis at its default height. Used to calibrate retargeting offsets."""
    q = np.zeros(NQ)
    q[:3] = (0.0, 0.0, 0.793)
    q[3] = 1.0
    j = {n: 7 + i for i, n in enumerate(JOINT_NAMES)}
    q[j["left_shoulder_roll_joint"]] = np.pi / 2
    q[j["right_shoulder_roll_joint"]] = -np.pi / 2
    q[j["left_elbow_joint"]] = np.pi / 2
    q[j["right_elbow_joint"]] = np.pi / 2
    return q
