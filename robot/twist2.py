"""TWIST2: a learned whole-body tracker for the G1, behind ``robot.sim.Policy``.

The TWIST2 general motion tracker (Ze et al., 2025; MIT; ``assets/twist2/SOURCE.md``) is an
MLP trained with RL in simulation to track any retargeted 29-DoF G1 reference on its own
feet. It runs here with onnxruntime on the CPU, against the MJCF it was trained on (MuJoCo,
1 kHz physics, PGS), with the interface it was trained with:

- 50 Hz policy; PD at every 1 kHz physics step, ``tau = kp (q* - q) - kd qd`` clipped at
  ``+-kp`` (and at the joints' ``actuatorfrcrange``), ``q* = default + 0.5 clip(a, -10, 10)``.
- Command (35): reference root velocity x, y in the reference root frame, root height, root
  roll and pitch, root yaw rate (root frame), the 29 reference joint angles. It is built
  causally from the 50 Hz reference ``G1Sim`` tracks (its central-difference velocity of the
  sample one step back; nothing later is seen).
- Proprioception (92): base angular velocity (body frame) x 0.25, base roll and pitch,
  ``q - default``, ``qd x 0.05`` with the four ankle entries zeroed, the previous raw action.
- Network input (1432): this step's frame (command + proprioception, 127), the 10 previous
  frames (oldest first, zeros at the start), the command again.

What the product adds around it (none of it changes the network's interface):

- **Outer loop** (``OuterLoop``): the policy sees velocities, never positions, so left alone
  its root drifts metres off the reference on takes that travel. The horizontal position
  error and the heading error feed back into the commanded velocity and yaw rate
  (proportional, clipped), and the velocity is expressed in the robot's heading, not the
  reference's, so the robot walks back onto the avatar's path.
- **Ease in** (``EASE_S``): after every ``reset`` (start, fall recovery) the command is blended
  from the pose the robot was reset to into the reference over ``EASE_S`` seconds.
- **Standing pose** (``standing_pose``): where ``G1Sim`` resets the robot after a fall: the
  trained default pose, feet on the floor, at the reference's position and heading.

Options measured and left off by default (``docs/experiments/twist2.md``: on the 28 G1 Moves takes
none beats the default on falls, joint error and root distance at once): a causal acceleration
limiter on the reference joints (``joint_acc_max``, cuts the retargeter's one-sample shoulder
flips), a position deadband in the outer loop (``OuterLoop.deadband_m``), and starting a take from
the standing pose instead of its first frame (``start_standing``).

A missing or malformed ONNX file raises ``Twist2Error`` with a message naming the file and
the problem (callers such as the studio fall back to kinematic mode on it).
"""
from __future__ import annotations

import copy
import functools
import math
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from robot.model import G1, JOINT_NAMES, _velocity_limit, hinge_joints
from robot.sim import REF_HZ, Observation, Reference

TWIST2_DIR = Path(__file__).resolve().parents[1] / "assets" / "twist2"
TWIST2_XML = TWIST2_DIR / "g1_sim2sim_29dof.xml"
CHECKPOINT = "twist2_1017_25k.onnx"
TWIST2_ONNX = TWIST2_DIR / CHECKPOINT

# --- the trained interface (assets/twist2/SOURCE.md) ---------------------------------------
_LEG_DEFAULT = [-0.2, 0.0, 0.0, 0.4, -0.2, 0.0]
DEFAULT_Q = np.array(_LEG_DEFAULT + _LEG_DEFAULT + [0.0, 0.0, 0.0]
                     + [0.0, 0.4, 0.0, 1.2, 0.0, 0.0, 0.0] + [0.0, -0.4, 0.0, 1.2, 0.0, 0.0, 0.0])
_LEG_KP, _LEG_KD = [100, 100, 100, 150, 40, 40], [2, 2, 2, 4, 2, 2]
_ARM_KP, _ARM_KD = [40, 40, 40, 40, 4, 4, 4], [5, 5, 5, 5, 0.2, 0.2, 0.2]
KP = np.array(_LEG_KP + _LEG_KP + [150] * 3 + _ARM_KP + _ARM_KP, dtype=np.float64)
KD = np.array(_LEG_KD + _LEG_KD + [4] * 3 + _ARM_KD + _ARM_KD, dtype=np.float64)
ACTION_SCALE = 0.5
ACTION_CLIP = 10.0
ANG_VEL_SCALE = 0.25
JOINT_VEL_SCALE = 0.05
ANKLE_JOINTS = tuple(JOINT_NAMES.index(f"{s}_ankle_{a}_joint") for s in ("left", "right") for a in ("pitch", "roll"))
HISTORY = 10
CMD_DIM = 35
PROPRIO_DIM = 92
FRAME_DIM = CMD_DIM + PROPRIO_DIM  # 127
OBS_DIM = FRAME_DIM + HISTORY * FRAME_DIM + CMD_DIM  # 1432
NUM_ACTIONS = 29

# blend from the reset pose into the reference (fall recovery, start): 2 s, not 1 s, because a
# robot just put back standing and eased in over 1 s fell again on the hard takes; on all 28 G1
# Moves takes 8 falls against 13 at the same joint error (docs/experiments/twist2.md)
EASE_S = 2.0


class Twist2Error(RuntimeError):
    """The TWIST2 policy cannot be used (missing / malformed ONNX file, onnxruntime absent)."""


@dataclass(frozen=True)
class OuterLoop:
    """Position / heading feedback into the command (``gain`` 0 turns a term off).

    ``v_cmd = v_ref + clip(pos_gain * (p_ref - p), pos_max)`` (horizontal, world frame), then
    expressed in the reference root frame turned to the robot's heading;
    ``yaw_rate_cmd = yaw_rate_ref + clip(yaw_gain * wrap(yaw_ref - yaw), yaw_max)``."""

    pos_gain: float = 1.0  # 1/s
    pos_max: float = 0.5  # m/s
    yaw_gain: float = 1.0  # 1/s
    yaw_max: float = 1.0  # rad/s
    vel_gain: float = 0.0  # velocity-error feedback: + vel_gain * (v_ref - v_robot, low-passed)
    vel_tau_s: float = 0.5  # low-pass time constant of the robot's measured velocity
    ref_vel_tau_s: float = 0.0  # > 0: low-pass the reference's root velocity and yaw rate (causal, first order)
    deadband_m: float = 0.0  # position error up to this is left alone (the correction acts on |e| - deadband)


NO_OUTER_LOOP = OuterLoop(0.0, 0.0, 0.0, 0.0, 0.0)


# --- the model ------------------------------------------------------------------------------
@functools.lru_cache(maxsize=4)
def _compiled(xml: str, harness: bool) -> mujoco.MjModel:
    if not Path(xml).is_file():
        raise Twist2Error(f"{xml}: TWIST2 MJCF not found (vendored under assets/twist2)")
    spec = mujoco.MjSpec.from_file(xml)
    if harness:
        spec.worldbody.add_body(name="harness", mocap=True, pos=[0.0, 0.0, 0.793])
        spec.add_equality(name="harness", type=mujoco.mjtEq.mjEQ_WELD, name1="harness", name2="pelvis",
                          objtype=mujoco.mjtObj.mjOBJ_BODY, active=False, solref=[0.02, 1.0],
                          data=[0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0])
    return spec.compile()


def load_twist2_g1(*, harness: bool = True, xml: Path = TWIST2_XML) -> G1:
    """The G1 as TWIST2 was trained on it (``assets/twist2``'s MJCF, 1 kHz), as a ``G1`` with the
    policy's gains: ``kp``, ``kd`` and ``torque_limit = min(kp, actuatorfrcrange)`` (the policy's
    clip at ``+-kp`` and the joint's own force range, whichever binds first).

    ``harness=True`` adds the product's pelvis harness (a mocap body ``harness`` and an inactive
    weld ``harness``, as in ``assets/g1/g1.xml``) so ``G1Sim(harness=...)`` works on it too."""
    m = copy.deepcopy(_compiled(str(xml), harness))  # each caller its own model; compiling the meshes takes seconds
    names, qadr, dadr, lo, hi, arm, frc = hinge_joints(m)
    if tuple(names) != JOINT_NAMES:
        raise Twist2Error(f"{xml}: unexpected joint order {names}")
    return G1(model=m, joint_names=tuple(names), qpos_adr=np.asarray(qadr), dof_adr=np.asarray(dadr),
              lower=np.asarray(lo), upper=np.asarray(hi), torque_limit=np.minimum(KP, np.asarray(frc)),
              velocity_limit=np.array([_velocity_limit(n) for n in names]), armature=np.asarray(arm),
              kp=KP.copy(), kd=KD.copy())


def load_session(path: str | Path = TWIST2_ONNX) -> Any:
    """An onnxruntime session on ``path`` (CPU, one thread), its interface checked.
    ``Twist2Error`` names the file and what is wrong with it."""
    path = Path(path)
    if not path.is_file():
        raise Twist2Error(f"{path}: TWIST2 policy file not found")
    try:
        import onnxruntime as ort
    except ImportError as e:  # pragma: no cover - a declared dependency
        raise Twist2Error(f"onnxruntime is not installed ({e}); pip install onnxruntime") from e
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1  # one core: the policy is 0.8 M parameters, threads only cost here
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        sess = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # noqa: BLE001 - onnxruntime raises several types for a bad file
        raise Twist2Error(f"{path}: not a loadable ONNX model ({type(e).__name__}: {str(e).splitlines()[0][:200]})") from e
    ins, outs = sess.get_inputs(), sess.get_outputs()
    if len(ins) != 1 or ins[0].shape[-1] != OBS_DIM:
        raise Twist2Error(f"{path}: expected one input of width {OBS_DIM}, got {[(i.name, i.shape) for i in ins]}")
    if len(outs) < 1 or outs[0].shape[-1] != NUM_ACTIONS:
        raise Twist2Error(f"{path}: expected an output of width {NUM_ACTIONS}, got {[(o.name, o.shape) for o in outs]}")
    return sess


# --- orientation helpers (MuJoCo quaternions, w x y z) ----------------------------------------
def roll_pitch_yaw(q: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of a unit quaternion (w, x, y, z): the x-y-z fixed-axis angles
    (scipy ``as_euler("xyz")``), as the policy was trained with."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, dtype=np.float64))
    return R.reshape(3, 3).T @ v


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


# --- the policy -------------------------------------------------------------------------------
class Twist2Policy:
    """The TWIST2 tracker as a ``robot.sim.Policy``; ``G1Sim`` runs it on ``sim_g1`` (its own
    model and gains) with no PD velocity feed-forward (``pd_velocity_feedforward = False``).

    ``onnx_path``: the checkpoint (default the vendored ``CHECKPOINT``); ``outer_loop``: the
    position / heading feedback (``NO_OUTER_LOOP`` for the bare command); ``joint_order``: a
    permutation applied to the robot's joints in the observation (identity; a test swaps two
    to show a wrong observation is noticed)."""

    name = "twist2"
    pd_velocity_feedforward = False
    native_pd = True  # plain PD, no feed-forward: G1Sim may let MuJoCo's servos run it

    def __init__(self, onnx_path: str | Path | None = None, outer_loop: OuterLoop = OuterLoop(),
                 ease_s: float = EASE_S, joint_order: np.ndarray | None = None, g1: G1 | None = None,
                 joint_acc_max: float = 0.0, start_standing: bool = False):
        self.onnx_path = Path(onnx_path) if onnx_path is not None else TWIST2_ONNX
        self.session = load_session(self.onnx_path)
        self._in = self.session.get_inputs()[0].name
        self.sim_g1 = load_twist2_g1(harness=True) if g1 is None else g1
        self.outer_loop = outer_loop
        self.ease_s = float(ease_s)
        if joint_acc_max < 0.0:
            raise ValueError(f"joint_acc_max must be >= 0 (0: off), got {joint_acc_max}")
        self.joint_acc_max = float(joint_acc_max)
        self.start_standing = bool(start_standing)
        self._jq: np.ndarray | None = None
        self._jv = np.zeros(NUM_ACTIONS)
        self.joint_order = np.arange(NUM_ACTIONS) if joint_order is None else np.asarray(joint_order, dtype=int)
        if sorted(self.joint_order.tolist()) != list(range(NUM_ACTIONS)):
            raise ValueError("joint_order must be a permutation of the 29 joints")
        self._stand_z = self._standing_height()
        self._hist: deque[np.ndarray] = deque(maxlen=HISTORY)
        self.last_action = np.zeros(NUM_ACTIONS, dtype=np.float32)
        self._ease_from: np.ndarray | None = None
        self._t_since_reset = 0.0
        self.policy_ms = 0.0
        self.last_command = np.zeros(CMD_DIM)
        self.reset(np.concatenate([[0.0, 0.0, self._stand_z, 1.0, 0.0, 0.0, 0.0], DEFAULT_Q]))

    # --- Policy protocol ----------------------------------------------------------------
    def reset(self, qpos: np.ndarray) -> None:
        """Clear the history and the previous action; ease from ``qpos`` into the reference."""
        self._hist.clear()
        for _ in range(HISTORY):
            self._hist.append(np.zeros(FRAME_DIM, dtype=np.float32))
        self.last_action = np.zeros(NUM_ACTIONS, dtype=np.float32)
        q = np.asarray(qpos, dtype=np.float64)
        r, p, _ = roll_pitch_yaw(q[3:7])
        self._ease_from = np.concatenate([[q[2], r, p], q[7:]])
        self._t_since_reset = 0.0
        self._v_robot = np.zeros(2)
        self._v_ref = np.zeros(4)
        self._jq = None
        self._jv = np.zeros(NUM_ACTIONS)

    def act(self, obs: Observation, reference: Reference) -> np.ndarray:
        x = self.observation(obs, reference)
        t0 = time.perf_counter()
        a = self.session.run(None, {self._in: x[None, :]})[0][0]
        self.policy_ms = (time.perf_counter() - t0) * 1e3
        self.last_action = np.asarray(a, dtype=np.float32)
        self._t_since_reset += 1.0 / REF_HZ
        return DEFAULT_Q + ACTION_SCALE * np.clip(self.last_action.astype(np.float64), -ACTION_CLIP, ACTION_CLIP)

    # --- the observation ----------------------------------------------------------------
    def command(self, obs: Observation, reference: Reference) -> np.ndarray:
        """The 35-wide mimic command for this step (outer loop and ease-in applied)."""
        ref = reference.qpos
        rq = ref[3:7]
        v_world = np.array(reference.qvel[:3], dtype=np.float64)
        yaw_rate = float(reference.qvel[5])  # free joint: angular velocity in the root frame
        r_ref, p_ref, y_ref = roll_pitch_yaw(rq)
        _, _, y_rob = roll_pitch_yaw(obs.qpos[3:7])
        ol = self.outer_loop
        if ol.ref_vel_tau_s > 0.0:  # the pelvis sway of the dance, smoothed before the policy sees it
            b = min(1.0, (1.0 / REF_HZ) / ol.ref_vel_tau_s)
            self._v_ref = (1.0 - b) * self._v_ref + b * np.r_[v_world, yaw_rate]
            v_world, yaw_rate = self._v_ref[:3].copy(), float(self._v_ref[3])
        a = min(1.0, (1.0 / REF_HZ) / max(ol.vel_tau_s, 1e-6))
        self._v_robot = (1.0 - a) * self._v_robot + a * obs.qvel[:2]
        if ol.pos_gain != 0.0 or ol.vel_gain != 0.0:
            e = ref[:2] - obs.qpos[:2]
            if ol.deadband_m > 0.0:
                ne = float(np.linalg.norm(e))
                e = e * (max(0.0, ne - ol.deadband_m) / ne) if ne > 0.0 else e
            corr = ol.pos_gain * e + ol.vel_gain * (v_world[:2] - self._v_robot)
            n = float(np.linalg.norm(corr))
            if n > ol.pos_max:
                corr *= ol.pos_max / n
            v_world[:2] += corr
        dyaw = _wrap(y_rob - y_ref)
        if ol.yaw_gain != 0.0:
            yaw_rate += float(np.clip(-ol.yaw_gain * dyaw, -ol.yaw_max, ol.yaw_max))
        if ol.pos_gain != 0.0 or ol.yaw_gain != 0.0 or ol.vel_gain != 0.0:
            # the robot moves in its own heading: undo the heading difference first
            c, s = math.cos(-dyaw), math.sin(-dyaw)
            v_world = np.array([c * v_world[0] - s * v_world[1], s * v_world[0] + c * v_world[1], v_world[2]])
        v_local = _quat_rotate_inverse(rq, v_world)
        target = np.concatenate([[ref[2], r_ref, p_ref], self._limited_joints(ref[7:])])
        w = _smoothstep(self._t_since_reset / self.ease_s) if self.ease_s > 0 else 1.0
        if w < 1.0 and self._ease_from is not None:
            target = (1.0 - w) * self._ease_from + w * target
        cmd = np.empty(CMD_DIM)
        cmd[0:2] = w * v_local[:2]
        cmd[2] = target[0]
        cmd[3:5] = target[1:3]
        cmd[5] = w * yaw_rate
        cmd[6:] = target[3:]
        self.last_command = cmd
        return cmd

    def _limited_joints(self, q_ref: np.ndarray) -> np.ndarray:
        """The reference joint angles through a causal acceleration and velocity limiter
        (``joint_acc_max`` rad/s^2, the motors' velocity limits): the spikes of a retargeted take
        (1000 rad/s^2 at the 99th percentile on J_Dance5_Hype) are cut, a reachable reference
        passes unchanged. Off (the reference as it is) when ``joint_acc_max`` is 0."""
        if self.joint_acc_max <= 0.0:
            return q_ref
        dt = 1.0 / REF_HZ
        if self._jq is None:
            self._jq = np.array(q_ref, dtype=np.float64)
            self._jv = np.zeros(NUM_ACTIONS)
            return self._jq.copy()
        e = q_ref - self._jq
        # the fastest speed from which it can still stop on the target at this deceleration in
        # whole 50 Hz steps (no overshoot of a jump); a nearer target is reached in one step
        ad = self.joint_acc_max * dt
        v_stop = ad * (np.sqrt(2.0 * np.abs(e) / (ad * dt) + 0.25) - 0.5)
        v_want = np.clip(e / dt, -v_stop, v_stop)
        dv = np.clip(v_want - self._jv, -ad, ad)
        vlim = self.sim_g1.velocity_limit
        self._jv = np.clip(self._jv + dv, -vlim, vlim)
        self._jq = self._jq + self._jv * dt
        return self._jq.copy()

    def proprioception(self, obs: Observation) -> np.ndarray:
        """The 92-wide proprioception of the robot state in ``obs``."""
        g = self.sim_g1
        q = obs.qpos[g.qpos_adr][self.joint_order]
        qd = obs.qvel[g.dof_adr][self.joint_order].copy()
        qd[list(ANKLE_JOINTS)] = 0.0
        r, p, _ = roll_pitch_yaw(obs.qpos[3:7])
        return np.concatenate([obs.qvel[3:6] * ANG_VEL_SCALE, [r, p], q - DEFAULT_Q, qd * JOINT_VEL_SCALE,
                               self.last_action.astype(np.float64)])

    def observation(self, obs: Observation, reference: Reference) -> np.ndarray:
        """The 1432-wide network input for this step; pushes this step's frame into the history."""
        cmd = self.command(obs, reference)
        frame = np.concatenate([cmd, self.proprioception(obs)]).astype(np.float32)
        x = np.concatenate([frame, *self._hist, cmd.astype(np.float32)])
        self._hist.append(frame)
        return x

    # --- recovery -------------------------------------------------------------------------
    def _standing_height(self) -> float:
        """Pelvis height at which the default pose's lowest foot point touches the floor."""
        m = self.sim_g1.model
        d = mujoco.MjData(m)
        d.qpos[:] = 0.0
        d.qpos[2] = 1.0
        d.qpos[3] = 1.0
        d.qpos[self.sim_g1.qpos_adr] = DEFAULT_Q
        mujoco.mj_kinematics(m, d)
        feet = {m.body(f"{s}_ankle_roll_link").id for s in ("left", "right")}
        low = min(d.geom_xpos[g, 2] - m.geom_size[g, 0] for g in range(m.ngeom)
                  if m.geom_bodyid[g] in feet and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE)
        return 1.0 - float(low)

    def standing_pose(self, ref_qpos: np.ndarray) -> np.ndarray:
        """The trained default pose standing on the floor at the reference's x, y and heading."""
        _, _, yaw = roll_pitch_yaw(ref_qpos[3:7])
        q = np.zeros(len(ref_qpos))
        q[:2] = ref_qpos[:2]
        q[2] = self._stand_z
        q[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        q[7:] = DEFAULT_Q
        return q
