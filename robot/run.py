"""The robot pipeline end to end: retarget (30 fps) -> resample (50 Hz) -> simulate (200 Hz).

Offline: ``retarget_motion(motion)`` and ``run_robot(motion, mode)``.
Live: ``LiveRobot`` consumes engine frames from another thread and runs the same three
stages in its own thread.
"""
from __future__ import annotations

import queue
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.motion.io import Motion
from robot.model import JOINT_NAMES, load_model
from robot.resample import StreamingResampler, resample_offline
from robot.retarget import RetargetConfig, Retargeter
from robot.sim import MODES, REF_HZ, G1Sim, Policy, policy_name
from robot.visual import G1Poser, body_poses_yup


def retarget_motion(motion: Motion, config: RetargetConfig | None = None,
                    retargeter: Retargeter | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """Retarget every frame of ``motion``; returns qpos (T, 36) at the motion's fps and stats
    (``ik_ms_p50``/``p99`` excluding the first, cold frame; flagged-frame counts; mean
    position residuals per matched frame; chain scales)."""
    cfg = config or RetargetConfig(fps=float(motion.fps))
    rt = retargeter or Retargeter(config=cfg)
    rt.calibrate(motion.offsets)
    joints = np.asarray(motion.joints, dtype=np.float64)
    rots = np.asarray(motion.rotations, dtype=np.float64)
    qs, ms, cpu = [], [], []
    flags = {"nan_frames": 0, "unreachable_frames": 0, "solver_failed_frames": 0}
    err_sum: dict[str, float] = {}
    for t in range(len(joints)):
        qs.append(rt.step(joints[t], rots[t]))
        info = rt.last
        ms.append(info.ms)
        cpu.append(info.cpu_ms)
        flags["nan_frames"] += info.nan_input
        flags["unreachable_frames"] += info.unreachable
        flags["solver_failed_frames"] += info.solver_failed
        for k, v in info.errors_m.items():
            err_sum[k] = err_sum.get(k, 0.0) + v
    ms_warm = np.asarray(ms[1:] if len(ms) > 1 else ms)
    cpu_warm = np.asarray(cpu[1:] if len(cpu) > 1 else cpu)
    n = max(1, len(joints))
    errs = {k: v / n for k, v in err_sum.items()}
    stats: dict[str, Any] = {
        "ik_ms_p50": float(np.median(ms_warm)),
        "ik_ms_p99": float(np.percentile(ms_warm, 99)),
        "ik_cpu_ms_p50": float(np.median(cpu_warm)),
        "ik_frames": len(joints),
        **flags,
        "pos_err_m": errs,
        "pelvis_err_m": errs.get("pelvis", 0.0),
        "feet_err_m": float(np.mean([errs.get(k, 0.0) for k in ("left_ankle_roll_link", "right_ankle_roll_link", "left_toe", "right_toe")])),
        "wrist_err_m": float(np.mean([errs.get(k, 0.0) for k in ("left_wrist_yaw_link", "right_wrist_yaw_link")])),
        "scales": rt.scales,
    }
    return np.stack(qs), stats


@dataclass(frozen=True)
class RobotResult:
    """Output of ``run_robot``: the robot at 50 Hz and the figures."""

    qpos: np.ndarray  # (N, 36) simulated (physics) or reference (kinematic), MuJoCo world
    reference: np.ndarray  # (N, 36) the 50 Hz reference
    joint_names: tuple[str, ...]
    fps: int
    metrics: dict[str, Any]
    log: list[str] = field(default_factory=list)


def simulate_reference(ref: np.ndarray, mode: str = "physics", *, harness: bool = True, policy: Policy | None = None,
                       sim: G1Sim | None = None) -> tuple[np.ndarray, dict[str, Any], list[str], dict[str, np.ndarray]]:
    """Play a 50 Hz reference (N, 36) in ``mode``; returns the robot's qpos (N, 36) aligned with
    the reference (physics tracks one sample late, ``G1Sim.delay_s``: the clip is padded with
    its last sample and the output shifted back), the sim's metrics, its log and per-sample
    traces (``harness_force_n``, ``harness_lift_n``, aligned like qpos)."""
    sim = sim or G1Sim(mode, policy=policy, harness=harness)
    lag = int(round(sim.delay_s * REF_HZ))
    out = np.empty_like(ref)
    force = np.zeros(len(ref))
    lift = np.zeros(len(ref))
    for k in range(len(ref) + lag):
        info = sim.step(ref[min(k, len(ref) - 1)])
        if k >= lag:
            out[k - lag] = sim.data.qpos
            force[k - lag] = info.harness_force_n
            lift[k - lag] = info.harness_lift_n
    metrics = {"mode": mode, "policy": policy_name(sim.policy) if mode == "physics" else None, "harness": bool(harness and mode == "physics"),
               "sim_delay_s": sim.delay_s, "sim_rtf": sim.rtf, **sim.metrics.summary()}
    return out, metrics, list(sim.log), {"harness_force_n": force, "harness_lift_n": lift}


def run_robot(motion: Motion, mode: str = "physics", *, harness: bool = True, policy: Policy | None = None,
              config: RetargetConfig | None = None) -> RobotResult:
    """Retarget ``motion``, resample to 50 Hz and play it in ``mode`` (kinematic|physics).
    ``policy=None``: the default tracker (``robot.sim.DEFAULT_POLICY``, inverse dynamics + PD)."""
    if mode not in ("kinematic", "physics"):
        raise ValueError(f"mode must be 'kinematic' or 'physics', got {mode!r}")
    qpos30, stats = retarget_motion(motion, config)
    ref = resample_offline(qpos30, int(motion.fps), REF_HZ)
    out, sim_metrics, log, _ = simulate_reference(ref, mode, harness=harness, policy=policy)
    metrics = {**stats, **sim_metrics}
    return RobotResult(qpos=out, reference=ref, joint_names=JOINT_NAMES, fps=REF_HZ, metrics=metrics, log=log)


class LiveRobot:
    """Retarget -> resample -> simulate in a background thread, fed by ``push_frame``.

    ``push_frame`` never blocks (the oldest frame is dropped when the queue is full).
    ``mode`` ("off" | "kinematic" | "physics") can be switched at any time with
    ``set_mode``. An exception inside the loop is caught, stored in ``last_error`` (with its
    traceback in ``last_traceback``) and the loop goes on with the next frame.
    """

    def __init__(self, mode: str = "kinematic", *, harness: bool = True, policy: Policy | None = None,
                 fps_in: int = 30, max_queue: int = 8):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self._mode = mode
        self._queue: queue.Queue = queue.Queue(maxsize=max_queue)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.retargeter = Retargeter(config=RetargetConfig(fps=float(fps_in)))
        self.resampler = StreamingResampler(fps_in, REF_HZ)
        self.sim = G1Sim("kinematic" if mode == "off" else mode, policy=policy, harness=harness)
        # a policy with its own model (robot.twist2) has other body ids than the viewer's meshes:
        # pose the product's G1 from the simulated qpos instead
        self._poser = None if self.sim.model.nbody == load_model().nbody else G1Poser()
        self._qpos: np.ndarray | None = None
        self._poses: tuple[np.ndarray, np.ndarray] | None = None
        self._ik_ms: deque[float] = deque(maxlen=300)
        self._sim_ms: deque[float] = deque(maxlen=300)
        self.frames_in = 0
        self.frames_dropped = 0
        self.frames_done = 0
        self.errors = 0
        self.last_error: str | None = None
        self.last_traceback: str | None = None

    # --- producer side -----------------------------------------------------------------
    def push_frame(self, joints: np.ndarray | None, rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray) -> None:
        """Queue one 30 fps engine frame (y-up world). ``joints`` may be None (FK is run)."""
        item = (None if joints is None else np.array(joints, dtype=np.float64),
                np.array(rotations, dtype=np.float64), np.array(root, dtype=np.float64), np.array(offsets, dtype=np.float64))
        self.frames_in += 1
        while True:
            try:
                self._queue.put_nowait(item)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                    self._queue.task_done()
                    self.frames_dropped += 1
                except queue.Empty:
                    pass

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        with self._lock:
            self._mode = mode

    @property
    def mode(self) -> str:
        return self._mode

    # --- thread ------------------------------------------------------------------------
    def start(self) -> "LiveRobot":
        if self._thread is None or not self._thread.is_alive():
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="LiveRobot", daemon=True)
            self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def __enter__(self) -> "LiveRobot":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_idle(self, timeout: float = 5.0) -> bool:
        """Block until every queued frame has been processed (tests, offline use)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if self._queue.unfinished_tasks == 0:
                return True
            time.sleep(0.002)
        return False

    def _run(self) -> None:
        current = None
        while not self._stop.is_set():
            try:
                item = self._queue.get(timeout=0.05)
            except queue.Empty:
                continue
            try:
                with self._lock:
                    mode = self._mode
                if mode != current:
                    self._switch(current, mode)
                    current = mode
                if mode != "off":
                    self._process(*item)
                self.frames_done += 1
            except Exception as e:  # noqa: BLE001 - keep the live loop alive
                self.errors += 1
                self.last_error = f"{type(e).__name__}: {e}"
                self.last_traceback = traceback.format_exc()
            finally:
                self._queue.task_done()

    def _switch(self, old: str | None, new: str) -> None:
        if new == "off":
            self.retargeter.reset()
            self.resampler.reset()
            return
        self.sim.set_mode(new)
        if old in (None, "off"):
            self.retargeter.reset()
            self.resampler.reset()
            self.sim.reseat()

    def _process(self, joints, rotations, root, offsets) -> None:
        if joints is None:
            from core.motion.fk import forward_kinematics

            joints = forward_kinematics(rotations, root, offsets)
        q30 = self.retargeter.step(joints, rotations, offsets)
        self._ik_ms.append(self.retargeter.last.ms)
        for q50 in self.resampler.push(q30):
            info = self.sim.step(q50)
            self._sim_ms.append(info.ms)
            qpos = self.sim.data.qpos.copy()
            poses = body_poses_yup(self.sim.data) if self._poser is None else self._poser.poses_yup(qpos)
            with self._lock:
                self._qpos = qpos
                self._poses = poses

    # --- consumer side -----------------------------------------------------------------
    def latest_qpos(self) -> np.ndarray | None:
        """The newest simulated (or kinematic) G1 qpos (36,), MuJoCo world; None before any."""
        with self._lock:
            return None if self._qpos is None else self._qpos.copy()

    def latest_body_poses(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Newest body poses in our y-up world: positions (B,3), wxyz (B,4) (see robot.visual)."""
        with self._lock:
            return None if self._poses is None else (self._poses[0].copy(), self._poses[1].copy())

    def metrics(self) -> dict[str, Any]:
        """Live figures: IK and sim timings, the sim's running metrics, queue counters."""
        ik = np.asarray(self._ik_ms) if self._ik_ms else np.zeros(1)
        sm = np.asarray(self._sim_ms) if self._sim_ms else np.zeros(1)
        return {
            "mode": self._mode,
            "sim_delay_s": self.sim.delay_s,
            "ik_ms_p50": float(np.median(ik)),
            "sim_ms_p50": float(np.median(sm)),
            "sim_rtf": self.sim.rtf,
            "policy": policy_name(self.sim.policy), "harness": bool(self.sim.harness),
            "frames_in": self.frames_in, "frames_done": self.frames_done,
            "frames_dropped": self.frames_dropped, "errors": self.errors,
            "last_error": self.last_error,
            "retarget_flags": {"nan_input": self.retargeter.last.nan_input, "unreachable": self.retargeter.last.unreachable},
            **self.sim.metrics.summary(),
        }
