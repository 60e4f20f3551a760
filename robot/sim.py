"""MuJoCo simulation of the G1 following a 50 Hz reference.

Modes:

- ``kinematic``: the reference is played as ``qpos`` (``mj_forward``); contacts, floor
  penetration, self-collisions and joint limits are checked, nothing is simulated.
- ``physics``: a ``Policy`` turns (observation, reference) into joint position targets at
  50 Hz; a PD loop at 200 Hz turns them into torques, ``kp = armature (2 pi 10 Hz)^2``,
  ``kd = 2 zeta armature omega`` (zeta = 2), clipped at the motors' torque limits. With
  ``harness=True`` (default) a mocap body follows the reference root and a stiff weld
  (solref 0.02 1) holds the pelvis to it: under PD alone a free G1 falls within seconds.
  The weld's constraint force is read from ``data.efc_force`` and logged.

Instability (non-finite state, |qacc| > 1e6, or a MuJoCo warning such as bad qacc) resets
the robot to the reference and is logged. A *fall* is the pelvis dropping below
``FALL_HEIGHT_FRACTION`` of the reference pelvis height, or the torso tilting more than 60
degrees from vertical; it is counted once and the robot is reset to the reference. With
the harness on, a fall means the PD torques plus the harness could not hold the pose (rare
by construction; read ``harness_force_n_mean`` for how much the harness carried); with it
off, falls are real falls.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from robot.metrics import RobotMetrics, adjacent_body_pairs, count_self_contacts
from robot.model import G1, load_g1

MODES = ("off", "kinematic", "physics")
REF_HZ = 50
FALL_HEIGHT_FRACTION = 0.6
FALL_TILT_COS = 0.5  # cos 60 deg
QACC_MAX = 1e6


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


class Policy(Protocol):
    """Maps (observation, reference) to 29 joint position targets (rad), at 50 Hz."""

    def reset(self, qpos: np.ndarray) -> None: ...

    def act(self, obs: Observation, reference: Reference) -> np.ndarray: ...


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


POLICIES = {"pd": PDReferencePolicy, "pd_gravity": GravityCompPDPolicy}


@dataclass
class StepInfo:
    ms: float = 0.0
    reset: str = ""  # "", "instability", "fall"
    harness_force_n: float = 0.0


class G1Sim:
    """The G1 in MuJoCo; ``step(ref_qpos)`` advances 1/50 s in the current mode."""

    def __init__(self, mode: str = "physics", g1: G1 | None = None, policy: Policy | None = None,
                 harness: bool = True, feedforward_velocity: bool = True):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.g1 = load_g1(harness=True) if g1 is None else g1
        self.model = self.g1.model
        self.data = mujoco.MjData(self.model)
        self.mode = mode
        self.policy: Policy = PDReferencePolicy() if policy is None else policy
        self.harness = harness
        self.feedforward_velocity = feedforward_velocity
        m = self.model
        self.substeps = int(round(1.0 / REF_HZ / m.opt.timestep))  # 4 at 200 Hz
        self._act_joint = np.array([self.g1.joint_names.index(m.joint(m.actuator_trnid[a, 0]).name) for a in range(m.nu)])
        self._eq_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "harness")
        self._mocap = int(m.body_mocapid[m.body("harness").id])
        self._pelvis = m.body("pelvis").id
        self._torso = m.body("torso_link").id
        self._adjacent = adjacent_body_pairs(m)
        feet = ("left_ankle_roll_link", "right_ankle_roll_link")
        self._feet = np.array([m.body(n).id for n in feet])
        self._setup_geoms()
        self.metrics = RobotMetrics(sample_dt=1.0 / REF_HZ)
        self._ref_prev: np.ndarray | None = None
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

    def _geom_low(self) -> np.ndarray:
        d = self.data
        return d.geom_xpos[self._cg, 2] - np.abs(d.geom_xmat[self._cg, 8]) * self._cg_h - self._cg_r

    def harness_force(self) -> float:
        """Magnitude (N) of the weld's constraint force in the current ``data``."""
        d = self.data
        if self._eq_id < 0 or d.nefc == 0:
            return 0.0
        rows = np.flatnonzero((d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id[: d.nefc] == self._eq_id))
        if len(rows) < 3:
            return 0.0
        return float(np.linalg.norm(d.efc_force[rows[:3]]))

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
        self._ref_prev = None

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

    def _unstable(self) -> str:
        d = self.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and np.all(np.isfinite(d.qacc))):
            return "non-finite state"
        if np.max(np.abs(d.qacc)) > QACC_MAX:
            return f"|qacc| {np.max(np.abs(d.qacc)):.3g} > {QACC_MAX:g}"
        for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL):
            if d.warning[int(w)].number > self._warn[int(w)]:
                return f"MuJoCo warning {w.name}"
        return ""

    def _fallen(self, ref_qpos: np.ndarray) -> bool:
        d = self.data
        if d.xpos[self._pelvis, 2] < FALL_HEIGHT_FRACTION * max(ref_qpos[2], 0.2):
            return True
        return bool(d.xmat[self._torso, 8] < FALL_TILT_COS)

    def step(self, ref_qpos: np.ndarray) -> StepInfo:
        """Advance one 50 Hz reference sample."""
        t0 = time.perf_counter()
        info = StepInfo()
        ref = np.asarray(ref_qpos, dtype=np.float64)
        if self.mode == "off":
            return info
        if not self._started:
            self.reset(ref)
            self._ref_prev = ref.copy()
        ref_vel = np.zeros(self.model.nv)
        if self._ref_prev is not None:
            mujoco.mj_differentiatePos(self.model, ref_vel, 1.0 / REF_HZ, self._ref_prev, ref)
        self._ref_prev = ref.copy()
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
            target = np.asarray(self.policy.act(obs, Reference(ref, ref_vel)), dtype=np.float64)
            if target.shape != (29,) or not np.all(np.isfinite(target)):
                self.log.append(f"t={d.time:.2f}s policy returned a bad target; using the reference")
                target = ref[7:]
            qd_ref = ref_vel[6:] if self.feedforward_velocity else 0.0
            self._warn = {int(w): d.warning[int(w)].number for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)}
            fsum = 0.0
            for _ in range(self.substeps):
                q = d.qpos[g.qpos_adr]
                qd = d.qvel[g.dof_adr]
                tau = g.kp * (target - q) + g.kd * (qd_ref - qd)
                d.ctrl[:] = np.clip(tau, -g.torque_limit, g.torque_limit)[self._act_joint]
                self.metrics.control(q, ref[7:], tau, g.torque_limit)
                mujoco.mj_step(m, d)
                why = self._unstable()
                if why:
                    self.metrics.instabilities += 1
                    msg = f"t={d.time:.2f}s instability ({why}): reset to the reference"
                    self.log.append(msg)
                    self.metrics.events.append(msg)
                    self.reset(ref)
                    info.reset = "instability"
                    break
                if self.harness:
                    f = self.harness_force()
                    fsum += f
                    self.metrics.harness(f)
            info.harness_force_n = fsum / self.substeps
            self.sim_s += 1.0 / REF_HZ
            if not info.reset and self._fallen(ref):
                self.metrics.falls += 1
                msg = f"t={d.time:.2f}s fall (pelvis z {d.xpos[self._pelvis, 2]:.2f} m): reset to the reference"
                self.log.append(msg)
                self.metrics.events.append(msg)
                self.reset(ref)
                info.reset = "fall"
        self._sample()
        info.ms = (time.perf_counter() - t0) * 1e3
        self.wall_s += info.ms / 1e3
        return info

    def _sample(self) -> None:
        d, g = self.data, self.g1
        low = self._geom_low()
        feet_low = np.array([low[self._cg_body == b].min() for b in self._feet])
        self.metrics.sample(d.qpos[g.qpos_adr], g.lower, g.upper, d.xpos[self._feet, :2], feet_low,
                            count_self_contacts(self.model, d, self._adjacent), float(low.min()))

    @property
    def rtf(self) -> float:
        """Simulated seconds per wall-clock second (> 1: faster than real time)."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0
