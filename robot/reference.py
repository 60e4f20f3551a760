"""A robot reference file: the G1's qpos at 50 Hz, and playing it on the simulated G1.

The file (``save_reference`` / ``load_reference``) is an ``.npz`` with the keys
``discoforcing robot --out`` writes: ``qpos`` and ``reference`` (N, 36: free root x y z,
qw qx qy qz, then the 29 joints in ``robot.model.JOINT_NAMES`` order), ``joint_names``,
``fps`` (``REF_FPS``, the simulator's reference rate) and ``meta`` (JSON). The G1 Moves import
(``robot.g1moves``) writes one per take as ``<corpus>/robot/<id>.npz`` beside the body clip
``<corpus>/motion/<id>.npz`` (``reference_beside`` finds it).

A reference plays with no retargeting: ``play_reference`` runs a whole file kinematic or in
physics (``discoforcing robot --reference``); ``ReferencePlayer`` steps the live simulated G1
through it following a body-rate playhead (the studio's playback of an imported clip).
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from core.motion.io import read_npz
from core.timebase import FPS
from robot.model import JOINT_NAMES, NQ
from robot.sim import REF_HZ

REF_FPS = REF_HZ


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
    data = read_npz(path)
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


def reference_beside(motion_path: str | Path) -> Path | None:
    """The robot reference that ``import_g1moves`` wrote beside an imported body clip
    (``<corpus>/robot/<id>.npz`` for ``<corpus>/motion/<id>.npz``), or None."""
    p = Path(motion_path)
    cand = p.parent.parent / "robot" / p.name
    return cand if p.parent.name == "motion" and cand.is_file() else None


# --------------------------------------------------------------------------- playing it


def play_reference(path: str | Path, mode: str = "physics", *, harness: bool = True, policy=None):
    """Play a 50 Hz reference file on the simulated G1 (no retargeting): a ``robot.run.RobotResult``."""
    from robot.run import RobotResult, simulate_reference

    if mode not in ("kinematic", "physics"):
        raise ValueError(f"mode must be 'kinematic' or 'physics', got {mode!r}")
    ref, _ = load_reference(path)
    out, metrics, log, _ = simulate_reference(ref, mode, harness=harness, policy=policy)
    return RobotResult(qpos=out, reference=ref, joint_names=JOINT_NAMES, fps=REF_HZ,
                       metrics={"reference": str(path), **metrics}, log=log)


class ReferencePlayer:
    """A 50 Hz reference on the live simulated G1, following a playhead at the body rate
    (``core.timebase.FPS``; the studio's motion playback of an imported clip): ``push_index(i)``
    asks for music frame ``i``; a
    background thread steps the simulator through every reference sample up to that time
    (``set_mode`` kinematic / physics / off; a jump back re-seats the robot). The same
    consumer methods as ``robot.run.LiveRobot`` (``latest_body_poses``, ``latest_qpos``,
    ``metrics``, ``last_error``, ``sim``)."""

    def __init__(self, reference: str | Path | np.ndarray, mode: str = "kinematic", *, harness: bool = True,
                 policy=None, fps_in: int = FPS):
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
        from robot.model import load_model
        from robot.visual import G1Poser, body_poses_yup

        # a policy with its own model (robot.twist2): pose the viewer's G1 from the qpos
        poser = None if self.sim.model.nbody == load_model().nbody else G1Poser()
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
                poses = body_poses_yup(self.sim.data) if poser is None else poser.poses_yup(self.sim.data.qpos)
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
