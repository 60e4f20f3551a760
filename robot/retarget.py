"""SMPL (22 joints, y-up) -> Unitree G1 (29 DoF, z-up) retargeting with mink, GMR style.

One frame at a time, warm-started from the previous solution:

1. Targets. Human joint positions are rescaled to the robot's proportions segment by segment
   (each bone keeps its direction; its length is multiplied by the scale of its chain: legs,
   torso, arms; the pelvis is scaled about the floor origin with the leg scale, so strides
   shrink with the legs). Scales come from the rest poses of both bodies (human T-pose of the
   given offsets vs the G1 T-pose). Orientation targets are the human bones' world rotations
   times a per-body offset fixed once at the rest pose (``R_target = C G_human C^T R_rest``).
   Everything is converted to MuJoCo's z-up world in ``robot.frames``.
2. IK. mink ``FrameTask``s: pelvis, ankles and toes strongly in position; torso, thighs,
   shins, upper arms, forearms and hands mostly in orientation (hands also weakly in
   position). ``ConfigurationLimit`` + ``VelocityLimit`` (the actuators' joint speeds), daqp.
3. Floor. The root height is post-corrected so the robot's lowest collision point sits at the
   (scaled) height of the human's lowest foot joint above the floor (0 when standing): feet
   stay on the floor and never penetrate it.

Bad input never raises: a frame with NaN/inf holds the last pose, a frame whose targets the
robot cannot reach is solved as well as possible, and a solver failure holds the last pose;
each is flagged in ``Retargeter.last``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import mink
import mujoco
import numpy as np

from core.motion.skeleton import FOOT_JOINTS, PARENTS, rest_joints
from core.timebase import FPS
from robot.frames import C_YUP_TO_ZUP, C_ZUP_TO_YUP
from robot.model import G1, NQ, load_g1, tpose_qpos

LEG_JOINTS = (1, 2, 4, 5, 7, 8, 10, 11)
ARM_JOINTS = (18, 19, 20, 21)  # elbows and wrists: the bones shoulder->elbow->wrist
# (robot frame, frame type, human joint, position cost, orientation cost)
TASKS: tuple[tuple[str, str, int, float, float], ...] = (
    ("pelvis", "body", 0, 10.0, 3.0),
    ("left_ankle_roll_link", "body", 7, 10.0, 1.0),
    ("right_ankle_roll_link", "body", 8, 10.0, 1.0),
    ("left_toe", "site", 10, 5.0, 0.0),
    ("right_toe", "site", 11, 5.0, 0.0),
    ("torso_link", "body", 9, 0.0, 2.0),
    ("left_hip_yaw_link", "body", 1, 0.0, 1.0),
    ("right_hip_yaw_link", "body", 2, 0.0, 1.0),
    ("left_knee_link", "body", 4, 0.0, 1.0),
    ("right_knee_link", "body", 5, 0.0, 1.0),
    ("left_shoulder_yaw_link", "body", 16, 0.0, 1.0),
    ("right_shoulder_yaw_link", "body", 17, 0.0, 1.0),
    ("left_elbow_link", "body", 18, 0.0, 1.0),
    ("right_elbow_link", "body", 19, 0.0, 1.0),
    ("left_wrist_yaw_link", "body", 20, 4.0, 0.5),
    ("right_wrist_yaw_link", "body", 21, 4.0, 0.5),
)
# Human/robot landmark pairs used for the chain scales and reported accuracy.
ROBOT_SHOULDER = {16: "left_shoulder_roll_link", 17: "right_shoulder_roll_link"}


@dataclass(frozen=True)
class RetargetConfig:
    """Knobs of the retargeter (defaults are the measured ones)."""

    fps: float = float(FPS)
    iterations: int = 2  # IK iterations per frame, warm-started
    init_iterations: int = 30  # on the first frame / after reset (no velocity limit)
    damping: float = 1e-2  # LM damping on all dofs
    solver: str = "daqp"
    unreachable_m: float = 0.10  # pelvis/foot residual above this flags the frame
    floor_correction: bool = True
    tasks: tuple[tuple[str, str, int, float, float], ...] = TASKS


@dataclass
class FrameInfo:
    """What happened on the last ``step`` (for logs and metrics)."""

    ms: float = 0.0  # wall clock
    cpu_ms: float = 0.0  # this thread's CPU time (robust to other processes on the machine)
    nan_input: bool = False
    unreachable: bool = False
    solver_failed: bool = False
    held: bool = False  # the returned pose is the previous one
    max_error_m: float = 0.0  # largest pelvis/ankle/toe position residual (m)
    # position residual per position-matched frame (pelvis, ankles, toes, wrists), m
    errors_m: dict[str, float] = field(default_factory=dict)
    floor_shift_m: float = 0.0


def global_rotations_np(rotations: np.ndarray) -> np.ndarray:
    """Parent-relative (22,3,3) -> world rotations (22,3,3) (numpy, one frame)."""
    G = np.empty_like(rotations, dtype=np.float64)
    G[0] = rotations[0]
    for j in range(1, len(rotations)):
        G[j] = G[PARENTS[j]] @ rotations[j]
    return G


class Retargeter:
    """Stateful per-frame SMPL -> G1 retargeter. ``step`` returns qpos (36,)."""

    def __init__(self, g1: G1 | None = None, offsets: np.ndarray | None = None, config: RetargetConfig = RetargetConfig()):
        self.config = config
        self.g1 = load_g1(harness=False, toe_sites=True) if g1 is None else g1
        self.model = self.g1.model
        if self.model.site("left_toe").id < 0:  # pragma: no cover - load_g1 guarantees it
            raise ValueError("the retarget model needs toe sites (load_g1(toe_sites=True))")
        self.configuration = mink.Configuration(self.model)
        self.tasks = [mink.FrameTask(f, t, position_cost=pc, orientation_cost=oc, lm_damping=1.0)
                      for f, t, _, pc, oc in config.tasks]
        self._human_idx = np.array([h for _, _, h, _, _ in config.tasks])
        self._limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, dict(zip(self.g1.joint_names, self.g1.velocity_limit))),
        ]
        self._config_limit_only = self._limits[:1]
        self._setup_floor_geoms()
        self._robot_rest()
        self.offsets: np.ndarray | None = None
        self.last = FrameInfo()
        self._q: np.ndarray | None = None
        if offsets is not None:
            self.calibrate(offsets)

    # --- calibration -------------------------------------------------------------------
    def _setup_floor_geoms(self) -> None:
        m = self.model
        kinds = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE))
        ids = [g for g in range(m.ngeom) if m.geom_bodyid[g] > 0 and (m.geom_contype[g] or m.geom_conaffinity[g])
               and int(m.geom_type[g]) in kinds]
        self._cgeom = np.array(ids, dtype=int)
        self._cgeom_capsule = m.geom_type[self._cgeom] == mujoco.mjtGeom.mjGEOM_CAPSULE
        self._cgeom_r = m.geom_size[self._cgeom, 0]
        self._cgeom_h = np.where(self._cgeom_capsule, m.geom_size[self._cgeom, 1], 0.0)

    def lowest_point(self, data: mujoco.MjData | None = None) -> float:
        """Lowest z of the robot's collision geometry (after kinematics on ``data``)."""
        d = self.configuration.data if data is None else data
        axis_z = d.geom_xmat[self._cgeom, 8]  # z component of each geom's z axis
        low = d.geom_xpos[self._cgeom, 2] - np.abs(axis_z) * self._cgeom_h - self._cgeom_r
        return float(low.min())

    def _frame_pose(self, name: str, kind: str, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        if kind == "site":
            i = self.model.site(name).id
            return d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy()
        i = self.model.body(name).id
        return d.xpos[i].copy(), d.xmat[i].reshape(3, 3).copy()

    def _robot_rest(self) -> None:
        """Robot T-pose on the floor: rest rotations of each task frame and landmarks."""
        q = tpose_qpos(self.g1)
        self.configuration.update(q)
        q[2] -= self.lowest_point()
        self.configuration.update(q)
        d = self.configuration.data
        self.q_rest = q.copy()
        self._R_rest = np.stack([self._frame_pose(f, t, d)[1] for f, t, *_ in self.config.tasks])
        pos = lambda n: d.xpos[self.model.body(n).id].copy()  # noqa: E731
        self._rob = {
            "pelvis": pos("pelvis"),
            "ankle": 0.5 * (pos("left_ankle_roll_link") + pos("right_ankle_roll_link")),
            "shoulder": pos("left_shoulder_roll_link"),
            "wrist": pos("left_wrist_yaw_link"),
        }
        self._R_ankle_rest = {s: d.xmat[self.model.body(f"{s}_ankle_roll_link").id].reshape(3, 3).copy()
                              for s in ("left", "right")}
        # Orientation offsets: target = C G C^T R_rest  ->  store O = C^T R_rest.
        self._O = C_ZUP_TO_YUP @ self._R_rest

    def calibrate(self, offsets: np.ndarray) -> None:
        """Compute chain scales and the floor offset for a human skeleton (22,3 rest offsets)."""
        offsets = np.asarray(offsets, dtype=np.float64)
        if offsets.shape != (22, 3) or not np.all(np.isfinite(offsets)):
            raise ValueError(f"offsets must be a finite (22, 3) array, got {offsets.shape}")
        if self.offsets is not None and np.allclose(offsets, self.offsets):
            return
        hj = rest_joints(offsets)
        floor = hj[list(FOOT_JOINTS), 1].min()
        hj[:, 1] -= floor  # human rest standing on y = 0
        rob = self._rob
        h_ankle = 0.5 * (hj[7] + hj[8])
        s_leg = np.linalg.norm(rob["pelvis"] - rob["ankle"]) / np.linalg.norm(hj[0] - h_ankle)
        s_torso = np.linalg.norm(rob["shoulder"] - rob["pelvis"]) / np.linalg.norm(hj[16] - hj[0])
        s_arm = np.linalg.norm(rob["wrist"] - rob["shoulder"]) / np.linalg.norm(hj[20] - hj[16])
        scale = np.full(22, s_torso)
        scale[list(LEG_JOINTS)] = s_leg
        scale[list(ARM_JOINTS)] = s_arm
        self.scale = scale
        self.scales = {"legs": float(s_leg), "torso": float(s_torso), "arms": float(s_arm)}
        self.offsets = offsets
        # Toe sites: where the scaled human toe sits relative to the ankle at rest (the ankle
        # frame is world-aligned in the robot's rest pose).
        for side, ank, toe in (("left", 7, 10), ("right", 8, 11)):
            v = C_YUP_TO_ZUP @ (s_leg * (hj[toe] - hj[ank]))
            self.model.site_pos[self.model.site(f"{side}_toe").id] = self._R_ankle_rest[side].T @ v
        self._z_off = 0.0
        # Floor offset: the scaled rest ankles must sit where the robot's rest ankles sit.
        rest_targets = self._scaled_positions(hj)
        self._z_off = float(rob["ankle"][2] - 0.5 * (rest_targets[7, 2] + rest_targets[8, 2]))
        self.reset()

    def reset(self, qpos: np.ndarray | None = None) -> None:
        """Forget the warm start (the next frame is solved from scratch) or start from ``qpos``."""
        self._q = None if qpos is None else np.asarray(qpos, dtype=np.float64).copy()
        self._cold = qpos is None

    # --- targets -----------------------------------------------------------------------
    def _scaled_positions(self, joints: np.ndarray) -> np.ndarray:
        """Human joints (22,3) y-up -> rescaled robot-proportion targets (22,3) z-up."""
        j = np.asarray(joints, dtype=np.float64)
        p = np.empty_like(j)
        p[0] = self.scale[7] * j[0]  # pelvis: leg scale about the floor origin
        for k in range(1, 22):
            p[k] = p[PARENTS[k]] + self.scale[k] * (j[k] - j[PARENTS[k]])
        out = p @ C_YUP_TO_ZUP.T
        out[:, 2] += self._z_off
        return out

    def targets(self, joints: np.ndarray, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-task target positions (K,3) and rotations (K,3,3) in MuJoCo's world."""
        P = self._scaled_positions(joints)[self._human_idx]
        G = global_rotations_np(np.asarray(rotations, dtype=np.float64))[self._human_idx]
        R = C_YUP_TO_ZUP @ G @ self._O
        return P, R

    def _set_targets(self, P: np.ndarray, R: np.ndarray) -> None:
        wxyz = np.empty(4)
        for task, p, r in zip(self.tasks, P, R):
            mujoco.mju_mat2Quat(wxyz, r.ravel())
            task.set_target(mink.SE3(wxyz_xyz=np.concatenate([wxyz, p])))

    # --- solve -------------------------------------------------------------------------
    def _initial_guess(self, P: np.ndarray, R: np.ndarray) -> np.ndarray:
        q = self.q_rest.copy()
        q[:3] = P[0]
        wxyz = np.empty(4)
        mujoco.mju_mat2Quat(wxyz, R[0].ravel())
        q[3:7] = wxyz
        return q

    def step(self, joints: np.ndarray, rotations: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
        """Retarget one frame: joints (22,3) y-up world, rotations (22,3,3) parent-relative
        (root global), optional offsets (22,3). Returns G1 qpos (36,) in MuJoCo's world."""
        t0 = (time.perf_counter(), time.thread_time())
        info = FrameInfo()
        self.last = info
        if offsets is not None:
            self.calibrate(offsets)
        if self.offsets is None:
            raise ValueError("Retargeter.step: call calibrate(offsets) or pass offsets first")
        joints = np.asarray(joints, dtype=np.float64)
        rotations = np.asarray(rotations, dtype=np.float64)
        if joints.shape != (22, 3) or rotations.shape != (22, 3, 3):
            raise ValueError(f"expected joints (22,3) and rotations (22,3,3), got {joints.shape}, {rotations.shape}")
        if not (np.all(np.isfinite(joints)) and np.all(np.isfinite(rotations))):
            info.nan_input = info.held = True
            return self._finish(self._hold(), info, t0)

        P, R = self.targets(joints, rotations)
        self._set_targets(P, R)
        cfg = self.config
        if self._q is None:
            q0, n_iter, limits = self._initial_guess(P, R), cfg.init_iterations, self._config_limit_only
        elif self._cold:
            q0, n_iter, limits = self._q, cfg.init_iterations, self._config_limit_only
        else:
            q0, n_iter, limits = self._q, cfg.iterations, self._limits
        conf = self.configuration
        conf.update(q0)
        dt = 1.0 / cfg.fps / n_iter
        try:
            for _ in range(n_iter):
                v = mink.solve_ik(conf, self.tasks, dt, cfg.solver, damping=cfg.damping, limits=limits)
                conf.integrate_inplace(v, dt)
            q = conf.data.qpos.copy()
            if not np.all(np.isfinite(q)):
                raise FloatingPointError("non-finite IK solution")
        except Exception:  # noqa: BLE001 - NoSolutionFound, numerical trouble: hold the pose
            info.solver_failed = info.held = True
            return self._finish(self._hold(), info, t0)

        # Joint limits: ConfigurationLimit keeps them to solver precision; make it exact.
        q[7:] = np.clip(q[7:], self.g1.lower, self.g1.upper)
        q[3:7] /= np.linalg.norm(q[3:7])
        conf.update(q)
        if cfg.floor_correction:
            hj_low = max(0.0, float(joints[list(FOOT_JOINTS), 1].min()))
            shift = self.scale[7] * hj_low - self.lowest_point()
            q[2] += shift
            info.floor_shift_m = float(shift)
            conf.update(q)
        # Residuals on the position-matched frames; the strong ones (pelvis, feet) flag.
        d = conf.data
        strong = []
        for (f, t, h, pc, _), p in zip(cfg.tasks, P):
            if pc > 0.0:
                e = float(np.linalg.norm(self._frame_pose(f, t, d)[0] - p))
                info.errors_m[f] = e
                if pc >= 5.0:
                    strong.append(e)
        info.max_error_m = max(strong, default=0.0)
        info.unreachable = info.max_error_m > cfg.unreachable_m
        self._q = q.copy()
        self._cold = False
        return self._finish(q, info, t0)

    def _hold(self) -> np.ndarray:
        if self._q is None:
            return self.q_rest.copy()
        return self._q.copy()

    def _finish(self, q: np.ndarray, info: FrameInfo, t0: tuple[float, float]) -> np.ndarray:
        info.ms = (time.perf_counter() - t0[0]) * 1e3
        info.cpu_ms = (time.thread_time() - t0[1]) * 1e3
        return q

    # --- helpers for tests and metrics -------------------------------------------------
    def frame_positions(self, qpos: np.ndarray) -> dict[str, np.ndarray]:
        """World positions (MuJoCo frame) of every task frame for a qpos (runs kinematics)."""
        d = mujoco.MjData(self.model)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        return {f: self._frame_pose(f, t, d)[0] for f, t, *_ in self.config.tasks}


def standing_qpos() -> np.ndarray:
    """A neutral standing pose (arms down, knees slightly bent), feet on the floor."""
    q = np.zeros(NQ)
    q[:3] = (0.0, 0.0, 0.76)
    q[3] = 1.0
    from robot.model import JOINT_NAMES

    j = {n: 7 + i for i, n in enumerate(JOINT_NAMES)}
    for side, sgn in (("left", 1), ("right", -1)):
        q[j[f"{side}_hip_pitch_joint"]] = -0.312
        q[j[f"{side}_knee_joint"]] = 0.669
        q[j[f"{side}_ankle_pitch_joint"]] = -0.363
        q[j[f"{side}_elbow_joint"]] = 0.6
        q[j[f"{side}_shoulder_roll_joint"]] = 0.2 * sgn
        q[j[f"{side}_shoulder_pitch_joint"]] = 0.2
    return q
