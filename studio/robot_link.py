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


class RobotLink:
    """``reference``: a 50 Hz G1 reference file (an imported real dance, ``robot/<id>.npz`` of
    ``data import-g1moves``; ``reference_for(motion_path)`` finds it beside the body clip). The
    G1 then plays it directly (``robot.reference.ReferencePlayer``, no retargeting), following the
    frames' music index, instead of retargeting the avatar."""

    def __init__(self, mode: str = "kinematic", reference: Any = None) -> None:
        self.mode = mode
        self.robot: Any = None
        self.note = ""
        self.error: str | None = None
        self._acc: tuple[float, float, float, float] | None = None
        self.reference = reference
        if reference is not None:
            try:
                from robot.reference import ReferencePlayer

                self.robot = ReferencePlayer(reference, mode=mode).start()
                self.note = "The G1 plays the clip's own 50 Hz reference (no retargeting)."
            except Exception as e:
                self.robot = None
                self.note = f"The robot reference could not be played ({type(e).__name__}: {e}); the G1 stands in its rest pose."
            return
        try:
            from robot.run import LiveRobot
        except ImportError as e:
            self.note = f"The robot simulation is not available ({e}); the G1 stands in its rest pose."
            return
        try:
            self.robot = LiveRobot(mode=mode).start()
        except Exception as e:
            self.robot = None
            self.note = f"The robot failed to start ({type(e).__name__}: {e}); the G1 stands in its rest pose."

    @property
    def available(self) -> bool:
        return self.robot is not None

    def set_mode(self, mode: str) -> None:
        self.mode = mode
        if self.robot is not None:
            self.robot.set_mode(mode)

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
        return {k: float(v) for k, v in m.items() if isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)}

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


def robot_trajectory(motion: Any, mode: str) -> dict[str, Any]:
    """The G1's 50 Hz trajectory for a recorded take (``robot.run.run_robot``, deterministic):
    ``{"qpos": (N, 36), "joint_names": [...], "fps": 50}``."""
    from robot.run import run_robot

    res = run_robot(motion, mode="physics" if mode == "physics" else "kinematic")
    return {"qpos": res.qpos, "joint_names": list(res.joint_names), "fps": int(res.fps)}


def reference_for(motion_path: Any) -> Any:
    """The G1 reference imported beside a body clip (``robot.reference.reference_beside``), or None."""
    if motion_path is None:
        return None
    from robot.reference import reference_beside

    return reference_beside(motion_path)
