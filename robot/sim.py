"""MuJoCo simulation of the G1 following a 50 Hz reference.

Modes:

- ``kinematic``: the reference is played as ``qpos`` (``mj_forward``); contacts, floor
  penetration, self-collisions and joint limits are checked, nothing is simulated.
- ``physics``: a ``Policy`` turns (observation, reference) into joint position targets and,
  optionally, a feedforward torque (``Action``) at 50 Hz; a loop at 200 Hz applies
  ``tau = tau_ff + kp (q* - q) + kd (qd_ref - qd)``, ``kp = armature (2 pi 10 Hz)^2``,
  ``kd = 2 zeta armature omega`` (zeta = 2), clipped at the motors' torque limits. The default
  policy (``DEFAULT_POLICY = "id"``, ``InverseDynamicsPolicy``) is computed-torque style: the
  reference's inverse dynamics with the feet on the floor gives ``tau_ff``; ``"pd"`` (plain PD
  on the reference, ``tau_ff = 0``) and ``"pd_gravity"`` stay available. With
  ``harness=True`` (default) a mocap body follows the reference root and a stiff weld
  (solref 0.02 1) holds the pelvis to it: under PD alone a free G1 falls within seconds.
  The weld's force and moment are read from ``data.efc_force`` and logged: the harness is the
  measure of how much help the motion needed.
- In physics the reference is first made consistent with the floor (a reference foot within
  1 cm of the floor is put exactly on it by shifting the root height, ``_contact_reference``),
  and by default (``lookahead=1``) the robot tracks the reference one 50 Hz sample late
  (``delay_s`` = 20 ms) so that velocity and acceleration are central differences, not
  lagging backward ones.

Instability (non-finite state, |qacc| > 1e6, or a MuJoCo warning such as bad qacc) resets
the robot to the reference and is logged. A *fall* is the pelvis dropping below
``FALL_HEIGHT_FRACTION`` of the reference pelvis height, or the torso tilting more than 60
degrees from vertical (where the reference itself bows past 60 degrees: the torso's vertical
component more than ``FALL_TILT_MARGIN_COS`` below the reference's); it is counted once and the
robot is reset to the reference (or, for a policy with a ``standing_pose``, to standing). With
the harness on, a fall means the torques plus the harness could not hold the pose (rare
by construction; read ``harness_weight_share`` / ``harness_moment_nm_mean`` for how much the
harness carried); with it off, falls are real falls.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np
from scipy.optimize import nnls

from robot.metrics import RobotMetrics, adjacent_body_pairs, self_contacts
from robot.model import G1, load_g1

MODES = ("off", "kinematic", "physics")
REF_HZ = 50
FALL_HEIGHT_FRACTION = 0.6
FALL_TILT_COS = 0.5  # cos 60 deg
FALL_TILT_MARGIN_COS = 0.25  # where the reference bows past 60 deg: a fall is this much more tilted
QACC_MAX = 1e6
# Physics mode (see ``G1Sim._contact_reference``): a reference foot within CONTACT_SNAP_M of
# the floor is snapped to PRESS_M below it (root height shifted), so the harness target is
# consistent with the contact and the legs, not the weld, carry the weight.
PRESS_M = 0.0
CONTACT_SNAP_M = 0.01


@dataclass(frozen=True)
class Observation:
    """What a policy sees at a 50 Hz step (MuJoCo z-up world)."""

    qpos: np.ndarray  # (36,)
    qvel: np.ndarray  # (35,)
    time: float


@dataclass(frozen=True)
class Reference:
    """The 50 Hz reference sample a policy tracks."""

    qpos: np.ndarray  # (36,)
    qvel: np.ndarray  # (35,) backward finite difference of the reference
    qacc: np.ndarray | None = None  # (35,) backward difference of qvel (causal; lags ~1 sample)


@dataclass(frozen=True)
class Action:
    """What a policy may return instead of bare targets: PD targets plus a feedforward torque
    (29, Nm, MuJoCo joint order) added to the PD torque at every 200 Hz control step."""

    q_target: np.ndarray  # (29,)
    tau_ff: np.ndarray  # (29,)


class Policy(Protocol):
    """Maps (observation, reference) to 29 joint position targets (rad), or an ``Action``
    (targets + feedforward torque), at 50 Hz."""

    def reset(self, qpos: np.ndarray) -> None: ...

    def act(self, obs: Observation, reference: Reference) -> np.ndarray | Action: ...


class PDReferencePolicy:
    """The default policy: the reference joint angles are the PD targets."""

    def reset(self, qpos: np.ndarray) -> None:
        pass

    def act(self, obs: Observation, reference: Reference) -> np.ndarray:
        return reference.qpos[7:]


class GravityCompPDPolicy:
    """PD targets offset by the reference pose's gravity torques: ``q* = q_ref + tau_g / kp``
    (``tau_g`` from ``qfrc_bias`` at the reference, zero velocity, base held as by the
    harness). A stand-in for what a learned tracker adds to the reference; not the default."""

    def __init__(self, g1: G1 | None = None):
        self.g1 = load_g1(harness=False) if g1 is None else g1
        self._d = mujoco.MjData(self.g1.model)

    def reset(self, qpos: np.ndarray) -> None:
        pass

    def act(self, obs: Observation, reference: Reference) -> np.ndarray:
        d, g = self._d, self.g1
        d.qpos[:] = reference.qpos
        d.qvel[:] = 0.0
        mujoco.mj_kinematics(g.model, d)
        mujoco.mj_comPos(g.model, d)
        mujoco.mj_rne(g.model, d, 0, d.qfrc_bias)  # gravity only (qvel = 0)
        return reference.qpos[7:] + d.qfrc_bias[g.dof_adr] / g.kp


# Sole points (ball and heel, inner and outer edge) in the ankle-roll link frame: the bottom of
# the foot capsules (centre z -0.025, radius 0.01).
SOLE_POINTS = np.array([[0.12, 0.026, -0.035], [0.12, -0.026, -0.035], [-0.05, 0.02, -0.035], [-0.05, -0.02, -0.035]])
SUPPORT_HEIGHT_M = 0.01  # a reference sole point this close to the floor may push on it


class InverseDynamicsPolicy:
    """Computed-torque tracking: PD on the error plus the reference's inverse dynamics.

    At each 50 Hz sample, ``mj_inverse`` (contacts and the harness off) on the reference
    ``qpos``, ``qvel``, ``qacc`` gives the generalized force ``f`` (35) that realizes the
    reference motion. Its 6 root rows cannot come from the motors: they are distributed over
    the reference's sole points within ``SUPPORT_HEIGHT_M`` of the floor (4 per foot), as
    forces in a linearized friction cone (4 edges, ``mu``), by non-negative least squares
    (``scipy.optimize.nnls``, small ridge). The joint torques are then
    ``tau = f[6:] - sum_p J_p[:, 6:]^T F_p``, clipped at the torque limits; what the feet
    cannot supply (``residual_n``: no support, outside the friction cone, flight) is left to
    the harness. PD targets stay the reference angles.

    ``acceleration=False`` drops the ``qacc`` term (gravity, Coriolis and contact only).
    """

    def __init__(self, g1: G1 | None = None, mu: float = 0.5, ridge: float = 1e-3, acceleration: bool = True):
        self.g1 = load_g1(harness=False) if g1 is None else g1
        m = self.g1.model
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self._d = mujoco.MjData(m)
        self._feet = [m.body(f"{s}_ankle_roll_link").id for s in ("left", "right")]
        self.mu = float(mu)
        self.ridge = float(ridge)
        self.acceleration = acceleration
        self._jac = np.zeros((3, m.nv))
        # friction-cone edges (z up): n +- mu t1, n +- mu t2
        self._edges = np.array([[mu, 0, 1], [-mu, 0, 1], [0, mu, 1], [0, -mu, 1]], dtype=np.float64).T  # (3, 4)
        self.residual_n = 0.0  # root force the feet could not supply on the last sample (N)
        self.support_points = 0
        self.contact_force_n = 0.0  # total vertical force asked of the floor (N)

    def reset(self, qpos: np.ndarray) -> None:
        pass

    def torques(self, reference: Reference) -> np.ndarray:
        """Feedforward joint torques (29,) for one reference sample (unclipped)."""
        m, d, g = self.g1.model, self._d, self.g1
        d.qpos[:] = reference.qpos
        d.qvel[:] = reference.qvel
        d.qacc[:] = reference.qacc if (self.acceleration and reference.qacc is not None) else 0.0
        mujoco.mj_inverse(m, d)
        f = d.qfrc_inverse.copy()
        cols, jts = [], []
        for b in self._feet:
            R = d.xmat[b].reshape(3, 3)
            for p_local in SOLE_POINTS:
                p = d.xpos[b] + R @ p_local
                if p[2] > SUPPORT_HEIGHT_M:
                    continue
                mujoco.mj_jac(m, d, self._jac, None, p, b)
                cols.append(self._jac[:, :6].T @ self._edges)  # (6, 4)
                jts.append(self._jac[:, 6:].T @ self._edges)  # (29, 4)
        self.support_points = len(cols)
        if not cols:
            self.residual_n = float(np.linalg.norm(f[:3]))
            self.contact_force_n = 0.0
            return f[g.dof_adr]
        A = np.concatenate(cols, axis=1)
        n = A.shape[1]
        scale = max(1.0, float(np.abs(f[:6]).max()))
        A_aug = np.vstack([A, np.sqrt(self.ridge) * np.eye(n)])
        x, _ = nnls(A_aug / scale, np.concatenate([f[:6], np.zeros(n)]) / scale, maxiter=20 * n)
        self.residual_n = float(np.linalg.norm((f[:6] - A @ x)[:3]))
        self.contact_force_n = float(x.sum())  # each edge has unit normal component
        tau = f[6:] - np.concatenate(jts, axis=1) @ x
        # dof 6.. are the 29 joints in MuJoCo order (dof_adr == 6 + i)
        return tau[g.dof_adr - 6]

    def act(self, obs: Observation, reference: Reference) -> Action:
        g = self.g1
        tau = np.clip(self.torques(reference), -g.torque_limit, g.torque_limit)
        return Action(reference.qpos[7:], tau)


def _twist2_policy(**kw) -> Policy:
    """The learned TWIST2 tracker (``robot.twist2``; imported on use: it needs onnxruntime)."""
    from robot.twist2 import Twist2Policy

    return Twist2Policy(**kw)


POLICIES = {"pd": PDReferencePolicy, "pd_gravity": GravityCompPDPolicy, "id": InverseDynamicsPolicy,
            "twist2": _twist2_policy}
DEFAULT_POLICY = "id"


def policy_name(policy: object) -> str:
    """The ``POLICIES`` key of a policy object (its ``name`` attribute, else its class)."""
    name = getattr(policy, "name", None)
    if isinstance(name, str):
        return name
    return next((k for k, v in POLICIES.items() if type(policy) is v), type(policy).__name__)


@dataclass
class StepInfo:
    ms: float = 0.0
    reset: str = ""  # "", "instability", "fall"
    harness_force_n: float = 0.0  # mean |weld force| over the step's control steps
    harness_lift_n: float = 0.0  # mean upward weld force on the robot


class G1Sim:
    """The G1 in MuJoCo; ``step(ref_qpos)`` advances 1/50 s in the current mode."""

    def __init__(self, mode: str = "physics", g1: G1 | None = None, policy: Policy | None = None,
                 harness: bool = True, feedforward_velocity: bool = True, press_m: float = PRESS_M,
                 lookahead: int = 1, contact_snap: bool = True):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.policy: Policy = POLICIES[DEFAULT_POLICY]() if policy is None else policy
        # a policy trained on its own model and gains (robot.twist2) brings them: ``sim_g1``
        if g1 is None:
            g1 = getattr(self.policy, "sim_g1", None) or load_g1(harness=True)
        self.g1 = g1
        self.model = self.g1.model
        self.data = mujoco.MjData(self.model)
        self.mode = mode
        self.harness = harness
        self.feedforward_velocity = feedforward_velocity and getattr(self.policy, "pd_velocity_feedforward", True)
        # a policy whose PD has no feed-forward (robot.twist2) can have MuJoCo run it, all the
        # physics steps of a 50 Hz sample in one call (used when the harness is off)
        self.native_pd = bool(getattr(self.policy, "native_pd", False)) and not self.feedforward_velocity
        self.press_m = float(press_m)
        m = self.model
        self.substeps = int(round(1.0 / REF_HZ / m.opt.timestep))  # 4 at 200 Hz
        self._act_joint = np.array([self.g1.joint_names.index(m.joint(m.actuator_trnid[a, 0]).name) for a in range(m.nu)])
        self._motor = None  # the torque motors' settings while the actuators are servos (``_servos``)
        self._eq_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "harness")
        self._mocap = int(m.body_mocapid[m.body("harness").id])
        self._pelvis = m.body("pelvis").id
        self._torso = m.body("torso_link").id
        self._adjacent = adjacent_body_pairs(m)
        feet = ("left_ankle_roll_link", "right_ankle_roll_link")
        self._feet = np.array([m.body(n).id for n in feet])
        self._setup_geoms()
        self.metrics = RobotMetrics(sample_dt=1.0 / REF_HZ, weight_n=float(mujoco.mj_getTotalmass(m) * -m.opt.gravity[2]))
        self._dref = mujoco.MjData(m)  # scratch: kinematics and contacts of the reference itself
        self._hist: deque[tuple[np.ndarray, list | None]] = deque(maxlen=3)  # newest last
        if lookahead not in (0, 1):
            raise ValueError(f"lookahead must be 0 or 1, got {lookahead!r}")
        self.lookahead = int(lookahead)
        self.contact_snap = bool(contact_snap)
        self._started = False
        self.log: list[str] = []
        self.wall_s = 0.0
        self.sim_s = 0.0

    # --- geometry helpers --------------------------------------------------------------
    def _setup_geoms(self) -> None:
        m = self.model
        kinds = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE))
        ids = [g for g in range(m.ngeom) if m.geom_bodyid[g] > 0 and (m.geom_contype[g] or m.geom_conaffinity[g])
               and int(m.geom_type[g]) in kinds]
        self._cg = np.array(ids, dtype=int)
        self._cg_r = m.geom_size[self._cg, 0]
        self._cg_h = np.where(m.geom_type[self._cg] == mujoco.mjtGeom.mjGEOM_CAPSULE, m.geom_size[self._cg, 1], 0.0)
        self._cg_body = m.geom_bodyid[self._cg]

    def _geom_low(self, d: mujoco.MjData | None = None) -> np.ndarray:
        d = self.data if d is None else d
        return d.geom_xpos[self._cg, 2] - np.abs(d.geom_xmat[self._cg, 8]) * self._cg_h - self._cg_r

    def harness_force(self) -> float:
        """Magnitude (N) of the weld's constraint force in the current ``data``."""
        return self.harness_wrench()[0]

    def harness_wrench(self) -> tuple[float, float, float]:
        """(|force| N, upward force on the robot N, |moment on the pelvis| Nm) of the weld in
        the current ``data`` (the lift and moment from ``J^T f`` on the root dofs)."""
        d = self.data
        if self._eq_id < 0 or d.nefc == 0:
            return 0.0, 0.0, 0.0
        rows = np.flatnonzero((d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id[: d.nefc] == self._eq_id))
        if len(rows) < 3:
            return 0.0, 0.0, 0.0
        f = np.zeros(d.nefc)
        f[rows] = d.efc_force[rows]
        qf = np.zeros(self.model.nv)
        mujoco.mj_mulJacTVec(self.model, d, qf, f)
        return float(np.linalg.norm(d.efc_force[rows[:3]])), float(qf[2]), float(np.linalg.norm(qf[3:6]))

    # --- control -----------------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if mode != self.mode:
            self.mode = mode
            self._started = False  # re-seat on the next reference

    def reseat(self) -> None:
        """Put the robot back on the next reference sample it gets (e.g. after a pause)."""
        self._started = False
        self._hist.clear()

    def reset(self, ref_qpos: np.ndarray) -> None:
        """Put the robot exactly on a reference pose, at rest."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = ref_qpos
        d.qvel[:] = 0.0
        self._set_harness(ref_qpos)
        mujoco.mj_forward(self.model, d)
        self.policy.reset(d.qpos.copy())
        self.metrics.break_continuity()
        self._started = True

    def _set_harness(self, ref_qpos: np.ndarray) -> None:
        d = self.data
        on = self.harness and self.mode == "physics"
        if self._eq_id >= 0:
            d.eq_active[self._eq_id] = 1 if on else 0
        if self._mocap >= 0:
            d.mocap_pos[self._mocap] = ref_qpos[:3]
            d.mocap_quat[self._mocap] = ref_qpos[3:7]

    _WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)

    def _unstable(self) -> str:
        d = self.data
        # one reduction first (this runs at every physics step, up to 1 kHz): the sums are
        # finite and qacc bounded in the normal case, and only then is nothing else to check
        qacc_max = float(np.max(np.abs(d.qacc)))
        if not (np.isfinite(qacc_max) and np.isfinite(d.qpos.sum()) and np.isfinite(d.qvel.sum())):
            return "non-finite state"
        if qacc_max > QACC_MAX:
            return f"|qacc| {qacc_max:.3g} > {QACC_MAX:g}"
        for w in self._WARNINGS:
            if d.warning[int(w)].number > self._warn[int(w)]:
                return f"MuJoCo warning {w.name}"
        return ""

    def _fallen(self, ref_qpos: np.ndarray) -> bool:
        d = self.data
        if d.xpos[self._pelvis, 2] < FALL_HEIGHT_FRACTION * max(ref_qpos[2], 0.2):
            return True
        if d.xmat[self._torso, 8] >= FALL_TILT_COS:
            return False
        # tilted past 60 degrees: a fall unless the reference itself bows that far (a dancer's
        # bow is tracking, not falling) and the robot is within FALL_TILT_MARGIN_COS of it
        dr = self._dref
        dr.qpos[:] = ref_qpos
        mujoco.mj_kinematics(self.model, dr)
        ref_up = float(dr.xmat[self._torso, 8])
        return bool(ref_up >= FALL_TILT_COS or d.xmat[self._torso, 8] < ref_up - FALL_TILT_MARGIN_COS)

    def step(self, ref_qpos: np.ndarray) -> StepInfo:
        """Advance one 50 Hz reference sample."""
        t0 = time.perf_counter()
        info = StepInfo()
        ref = np.asarray(ref_qpos, dtype=np.float64)
        if self.mode == "off":
            return info
        ref_contacts = None
        if self.mode == "physics":
            ref, ref_contacts = self._contact_reference(ref)
        if not self._started:
            # a policy that asks for it (robot.twist2, start_standing) starts standing on the
            # floor and eases into the first frame instead of being dropped onto it
            starts_standing = self.mode == "physics" and getattr(self.policy, "start_standing", False)
            self.reset(self._recovery_pose(ref)[0] if starts_standing else ref)
            self._hist.clear()
        self._hist.append((ref, ref_contacts))
        ref, ref_vel, ref_acc, ref_contacts = self._tracked()
        m, d, g = self.model, self.data, self.g1
        if self.mode == "kinematic":
            d.qpos[:] = ref
            d.qvel[:] = ref_vel
            self._set_harness(ref)
            mujoco.mj_forward(m, d)
            self.sim_s += 1.0 / REF_HZ
        else:
            self._set_harness(ref)
            obs = Observation(d.qpos.copy(), d.qvel.copy(), float(d.time))
            action = self.policy.act(obs, Reference(ref, ref_vel, ref_acc))
            if isinstance(action, Action):
                target = np.asarray(action.q_target, dtype=np.float64)
                tau_ff = np.asarray(action.tau_ff, dtype=np.float64)
            else:
                target, tau_ff = np.asarray(action, dtype=np.float64), np.zeros(29)
            if target.shape != (29,) or not np.all(np.isfinite(target)):
                self.log.append(f"t={self.sim_s:.2f}s policy returned a bad target; using the reference")
                target = ref[7:]
            if tau_ff.shape != (29,) or not np.all(np.isfinite(tau_ff)):
                self.log.append(f"t={self.sim_s:.2f}s policy returned a bad feedforward torque; using none")
                tau_ff = np.zeros(29)
            qd_ref = ref_vel[6:] if self.feedforward_velocity else 0.0
            self._warn = {int(w): d.warning[int(w)].number for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)}
            fsum = lsum = 0.0
            native = self.native_pd and not self.harness and not np.any(tau_ff)
            self._servos(native)
            if native:
                # the same PD law, computed by MuJoCo's servos at every physics step, all the
                # substeps in one call; the control metrics are sampled at both ends of the
                # 50 Hz step (a trapezoid of the per-step mean)
                d.ctrl[:] = target[self._act_joint]
                for k in (0, 1):
                    if k:
                        mujoco.mj_step(m, d, self.substeps)
                    q, qd = d.qpos[g.qpos_adr], d.qvel[g.dof_adr]
                    self.metrics.control(q, ref[7:], g.kp * (target - q) - g.kd * qd, g.torque_limit)
                why = self._unstable()
                if why:
                    self._instability(why, ref)
                    info.reset = "instability"
            for _ in range(0 if native else self.substeps):
                q = d.qpos[g.qpos_adr]
                qd = d.qvel[g.dof_adr]
                tau = tau_ff + g.kp * (target - q) + g.kd * (qd_ref - qd)
                d.ctrl[:] = np.clip(tau, -g.torque_limit, g.torque_limit)[self._act_joint]
                self.metrics.control(q, ref[7:], tau, g.torque_limit)
                mujoco.mj_step(m, d)
                why = self._unstable()
                if why:
                    self._instability(why, ref)
                    info.reset = "instability"
                    break
                if self.harness:
                    f, lift, moment = self.harness_wrench()
                    fsum += f
                    lsum += lift
                    self.metrics.harness(f, lift, moment)
            info.harness_force_n = fsum / self.substeps
            info.harness_lift_n = lsum / self.substeps
            self.sim_s += 1.0 / REF_HZ
            if not info.reset and self._fallen(ref):
                self.metrics.falls += 1
                # a policy that can stand up from its own standing pose (robot.twist2) is reset
                # there and eases back into the dance; the others go back onto the reference
                pose, where = self._recovery_pose(ref)
                msg = f"t={self.sim_s:.2f}s fall (pelvis z {d.xpos[self._pelvis, 2]:.2f} m): reset to {where}"
                self.log.append(msg)
                self.metrics.events.append(msg)
                self.reset(pose)
                info.reset = "fall"
            self.metrics.root(float(np.linalg.norm(d.qpos[:2] - ref[:2])))
        self._sample(ref_contacts)
        info.ms = (time.perf_counter() - t0) * 1e3
        self.wall_s += info.ms / 1e3
        return info

    def _recovery_pose(self, ref: np.ndarray) -> tuple[np.ndarray, str]:
        """Where a fall or an instability puts the robot: a policy that can stand up from its own
        standing pose (``standing_pose``, robot.twist2) goes there and eases back into the dance;
        the others go back onto the reference."""
        stand = getattr(self.policy, "standing_pose", None)
        return (ref, "the reference") if stand is None else (stand(ref), "standing")

    def _instability(self, why: str, ref: np.ndarray) -> None:
        self.metrics.instabilities += 1
        pose, where = self._recovery_pose(ref)
        msg = f"t={self.sim_s:.2f}s instability ({why}): reset to {where}"
        self.log.append(msg)
        self.metrics.events.append(msg)
        self.reset(pose)

    def _servos(self, on: bool) -> None:
        """``on``: the torque motors become PD servos with the model's gains (``native_pd``),
        ``force = kp (ctrl - q) - kd qd`` clipped at the torque limit -- the law the Python loop
        applies, evaluated by MuJoCo at every physics step; off: back to plain torque motors."""
        m, g = self.model, self.g1
        if on == (self._motor is not None):
            return
        fields = ("actuator_gaintype", "actuator_gainprm", "actuator_biastype", "actuator_biasprm",
                  "actuator_ctrllimited", "actuator_forcelimited", "actuator_forcerange")
        if not on:
            for f, v in zip(fields, self._motor):
                getattr(m, f)[:] = v
            self._motor = None
            return
        self._motor = tuple(getattr(m, f).copy() for f in fields)
        for a in range(m.nu):
            j = self._act_joint[a]
            m.actuator_gaintype[a] = mujoco.mjtGain.mjGAIN_FIXED
            m.actuator_gainprm[a, :] = 0.0
            m.actuator_gainprm[a, 0] = g.kp[j]
            m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
            m.actuator_biasprm[a, :] = 0.0
            m.actuator_biasprm[a, 1] = -g.kp[j]
            m.actuator_biasprm[a, 2] = -g.kd[j]
            m.actuator_ctrllimited[a] = 0
            m.actuator_forcelimited[a] = 1
            m.actuator_forcerange[a] = (-g.torque_limit[j], g.torque_limit[j])

    @property
    def delay_s(self) -> float:
        """How far the tracked reference lags the newest one given to ``step`` (physics with
        ``lookahead=1``: one 50 Hz sample, 20 ms; otherwise 0)."""
        return self.lookahead / REF_HZ if self.mode == "physics" else 0.0

    def _tracked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list | None]:
        """The reference sample to track now, its velocity and acceleration (finite
        differences at 50 Hz; the history is padded by repeating its oldest sample).

        Kinematic mode, or ``lookahead=0``: the newest sample, backward differences (velocity
        lags half a sample, acceleration one). Physics with ``lookahead=1`` (default): the
        previous sample, central differences (no lag, second-order accurate) -- the robot
        follows the reference 20 ms late instead of tracking a lagging derivative."""
        h = list(self._hist)
        while len(h) < 3:
            h.insert(0, h[0])
        dt = 1.0 / REF_HZ
        nv = self.model.nv
        v01, v12 = np.zeros(nv), np.zeros(nv)
        mujoco.mj_differentiatePos(self.model, v01, dt, h[0][0], h[1][0])
        mujoco.mj_differentiatePos(self.model, v12, dt, h[1][0], h[2][0])
        acc = (v12 - v01) / dt
        if self.mode == "physics" and self.lookahead == 1:
            return h[1][0], 0.5 * (v01 + v12), acc, h[1][1]
        return h[2][0], v12, acc, h[2][1]

    def _contact_reference(self, ref: np.ndarray) -> tuple[np.ndarray, list[tuple[str, str, float]]]:
        """Physics mode: the reference made consistent with the floor contact, and its own
        self-contacts (kinematics + collision detection on a scratch MjData).

        When the reference's lowest foot point is within ``CONTACT_SNAP_M`` of the floor it is
        a support: the root height is shifted so that point sits exactly ``press_m`` below the
        floor (the shift fades out linearly between ``CONTACT_SNAP_M`` and twice that).
        Linear interpolation to 50 Hz and the retargeter's per-frame floor correction leave
        millimetres of float or penetration, and with the pelvis welded and a foot planted a
        millimetre of leg-length mismatch near straight knees is hundreds of newtons of squeeze
        between harness and floor. The joints are untouched (tracking error is unchanged in
        meaning); the harness and the policy see the shifted root."""
        m, dr = self.model, self._dref
        dr.qpos[:] = ref
        mujoco.mj_kinematics(m, dr)
        low = self._geom_low(dr)
        foot_low = min(low[self._cg_body == b].min() for b in self._feet)
        w = float(np.clip((2 * CONTACT_SNAP_M - foot_low) / CONTACT_SNAP_M, 0.0, 1.0))
        out = ref.copy()
        if self.contact_snap:
            out[2] -= w * (foot_low + self.press_m)
        mujoco.mj_collision(m, dr)
        return out, self_contacts(m, dr, self._adjacent)

    def _sample(self, ref_contacts: list[tuple[str, str, float]] | None = None) -> None:
        d, g = self.data, self.g1
        low = self._geom_low()
        feet_low = np.array([low[self._cg_body == b].min() for b in self._feet])
        self.metrics.sample(d.qpos[g.qpos_adr], g.lower, g.upper, d.xpos[self._feet, :2], feet_low,
                            self_contacts(self.model, d, self._adjacent), float(low.min()),
                            reference_contacts=ref_contacts)

    @property
    def rtf(self) -> float:
        """Simulated seconds per wall-clock second (> 1: faster than real time)."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0
