"""The studio's link to the robot room: a live G1 that follows the avatar.

Wraps ``robot.run.LiveRobot`` (its own thread: retarget -> 50 Hz -> simulate; ``push_frame``
never blocks; ``latest_body_poses`` in our y-up world; ``set_mode`` off/kinematic/physics;
``last_error``). The live plot wants *current* torque saturation and harness force, not the
run's means, so ``window_metrics`` differences the simulator's accumulators between calls.
If the robot room is missing or fails, ``available`` is False and the page says why.
"""
from __future__ import annotations

from typing import Any

import numpy as np

MODES = ("off", "kinematic", "physics")
# physics trackers the studio offers: the learned controller on its own feet (default), and the
# inverse-dynamics + PD tracker held by its pelvis harness as the comparison
TRACKERS = {"twist2": "learned (TWIST2), no harness", "id": "inverse dynamics + PD, harness"}
DEFAULT_TRACKER = "twist2"


def make_controller(tracker: str) -> tuple[Any, bool]:
    """A fresh (policy, harness) for ``tracker`` (``TRACKERS``); ``robot.twist2.Twist2Error``
    when the learned controller's ONNX file is missing or malformed."""
    if tracker == "twist2":
        from robot.twist2 import Twist2Policy

        return Twist2Policy(), False
    from robot.sim import InverseDynamicsPolicy

    return InverseDynamicsPolicy(), True


class RobotLink:
    """``reference``: a 50 Hz G1 reference file (an imported real dance, ``robot/<id>.npz`` of
    ``data import-g1moves``; ``reference_for(motion_path)`` finds it beside the body clip). The
    G1 then plays it directly (``robot.reference.ReferencePlayer``, no retargeting), following the
    frames' music index, instead of retargeting the avatar.

    ``tracker`` (``TRACKERS``) drives physics: ``twist2`` (default, no harness) or ``id`` (with
    the harness). When the learned controller cannot be loaded (a missing or malformed ONNX
    file, no onnxruntime) ``note`` says why and physics falls back to kinematic playback: the
    dance goes on."""

    def __init__(self, mode: str = "kinematic", reference: Any = None, tracker: str = DEFAULT_TRACKER) -> None:
        if tracker not in TRACKERS:
            raise ValueError(f"tracker must be one of {tuple(TRACKERS)}, got {tracker!r}")
        self.mode = mode
        self.robot: Any = None
        self.note = ""
        self.error: str | None = None
        self._acc: tuple[float, float, float, float] | None = None
        self.reference = reference
        self.tracker = tracker
        self.physics_ok = True
        self.robot = self._start(mode)

    def _controller(self, tracker: str) -> tuple[Any, bool] | None:
        """(policy, harness) for ``tracker``; None (and ``note`` says why) when it cannot load."""
        try:
            return make_controller(tracker)
        except Exception as e:  # noqa: BLE001 - Twist2Error, ImportError: fall back, keep dancing
            self.note = (f"The learned G1 controller could not be loaded ({type(e).__name__}: {e}); "
                         "physics falls back to kinematic playback.")
            return None

    def _start(self, mode: str) -> Any:
        ctl = self._controller(self.tracker)
        self.physics_ok = ctl is not None
        policy, harness = ctl if ctl is not None else (None, True)
        run_mode = "kinematic" if mode == "physics" and not self.physics_ok else mode
        if self.reference is not None:
            try:
                from robot.reference import ReferencePlayer

                robot = ReferencePlayer(self.reference, mode=run_mode, policy=policy, harness=harness).start()
                self.note = " ".join([self.note, "The G1 plays the clip's own 50 Hz reference (no retargeting)."]).strip()
                return robot
            except Exception as e:
                self.note = f"The robot reference could not be played ({type(e).__name__}: {e}); the G1 stands in its rest pose."
                return None
        try:
            from robot.run import LiveRobot
        except ImportError as e:
            self.note = f"The robot simulation is not available ({e}); the G1 stands in its rest pose."
            return None
        try:
            return LiveRobot(mode=run_mode, policy=policy, harness=harness).start()
        except Exception as e:
            self.note = f"The robot failed to start ({type(e).__name__}: {e}); the G1 stands in its rest pose."
            return None

    @property
    def available(self) -> bool:
        return self.robot is not None

    def set_mode(self, mode: str) -> None:
        self.mode = mode
        if self.robot is not None:
            self.robot.set_mode("kinematic" if mode == "physics" and not self.physics_ok else mode)

    def set_tracker(self, tracker: str) -> None:
        """Switch the physics tracker (``TRACKERS``): a fresh simulated G1 with that controller
        takes over from the next frame (the old one's thread is stopped)."""
        if tracker not in TRACKERS:
            raise ValueError(f"tracker must be one of {tuple(TRACKERS)}, got {tracker!r}")
        if tracker == self.tracker and self.robot is not None:
            return
        old, self.tracker, self.note, self._acc = self.robot, tracker, "", None
        self.robot = self._start(self.mode)
        if old is not None:
            old.stop()

    def push(self, frame: Any) -> None:
        if self.robot is None or self.mode == "off":
            return
        try:
            if self.reference is not None:
                self.robot.push_index(int(frame.index))
                return
            self.robot.push_frame(frame.joints, frame.rotations, frame.root, frame.offsets)
        except Exception as e:
            self.error = f"robot: {type(e).__name__}: {e}"

    def poses(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Newest body poses (positions (B,3), wxyz (B,4)), y-up world; None when off or none yet."""
        if self.robot is None or self.mode == "off":
            return None
        return self.robot.latest_body_poses()

    def metrics(self) -> dict[str, float]:
        """The robot's numeric live figures (timings, counters, run means)."""
        if self.robot is None:
            return {}
        try:
            m = self.robot.metrics()
        except Exception as e:
            self.error = f"robot metrics: {type(e).__name__}: {e}"
            return {}
        out = {k: float(v) for k, v in m.items() if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)}
        sim = getattr(self.robot, "sim", None)
        out["physics"] = float(getattr(sim, "mode", "") == "physics")  # the readout shows falls etc. only then
        return out

    def window_metrics(self) -> tuple[float, float]:
        """(torque saturation fraction, mean harness force N) since the previous call."""
        sim = getattr(self.robot, "sim", None)
        acc = getattr(sim, "metrics", None)
        if acc is None:
            return 0.0, 0.0
        now = (float(acc.sat_count), float(acc.sat_total), float(acc.harness_force_sum), float(acc.harness_steps))
        prev, self._acc = self._acc, now
        if prev is None:
            return 0.0, 0.0
        d = [a - b for a, b in zip(now, prev)]
        sat = d[0] / d[1] if d[1] > 0 else 0.0
        force = d[2] / d[3] if d[3] > 0 else 0.0
        return max(0.0, sat), max(0.0, force)

    def last_error(self) -> str | None:
        e = getattr(self.robot, "last_error", None) if self.robot is not None else None
        return f"robot: {e}" if e else self.error

    def close(self) -> None:
        if self.robot is not None:
            self.robot.stop()


def robot_trajectory(motion: Any, mode: str, tracker: str = DEFAULT_TRACKER) -> dict[str, Any]:
    """The G1's 50 Hz trajectory for a recorded take (``robot.run.run_robot``, deterministic):
    ``{"qpos": (N, 36), "joint_names": [...], "fps": 50, "controller": "twist2, no harness"}``
    (``controller`` "kinematic" outside physics). Physics uses ``tracker`` (``TRACKERS``), as
    the live G1 did; a learned controller that cannot load gives a kinematic trajectory."""
    from robot.run import run_robot

    physics = mode == "physics"
    policy, harness, label = None, True, "kinematic"
    if physics:
        try:
            policy, harness = make_controller(tracker)
            label = f"{tracker}, {'harness' if harness else 'no harness'}"
        except Exception:  # noqa: BLE001 - as the live G1: no learned controller, kinematic
            physics = False
    res = run_robot(motion, mode="physics" if physics else "kinematic", harness=harness, policy=policy)
    return {"qpos": res.qpos, "joint_names": list(res.joint_names), "fps": int(res.fps), "controller": label}


def reference_for(motion_path: Any) -> Any:
    """The G1 reference imported beside a body clip (``robot.reference.reference_beside``), or None."""
    if motion_path is None:
        return None
    from robot.reference import reference_beside

    return reference_beside(motion_path)
