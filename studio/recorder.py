"""Record a take from the frame stream and export it: motion ``.npz``, ``.bvh``, robot ``.npz``;
``wire_take`` connects the page's Record and download buttons to a ``Recorder``.

A take starts at the origin facing +z, whatever the studio's dancer did before (after an hour it
may stand metres from where it began, turned any way): ``at_origin`` moves and turns the whole
take about y so that its first pelvis stands over (0, 0) and faces +z, and ``meta["world_start"]``
keeps where and which way it was in the studio's world. The BVH and the robot's file are made
from the same moved take, so the three exports agree.

``meta`` records what made the take: the checkpoint (its folder and a fingerprint of its weights),
the seed, every control, the G1 mode, the track playing, the latency and the music events
(switches, mutes) during the take, timed from its first frame.
"""
from __future__ import annotations

import hashlib
import io
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable

import numpy as np

from core.motion.io import Motion, save_motion
from core.timebase import FPS


def at_origin(rotations: np.ndarray, root: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """The take moved and turned about y so that frame 0's pelvis stands over the origin and
    faces +z (its height kept). Rotations (T, 22, 3, 3) parent-relative with the root's global,
    root (T, 3), joints (T, 22, 3). Returns the three moved, and where the take was in the world
    (``root_xz_m``, ``heading_deg``: frame 0's facing, degrees from +z toward +x), what undoes it."""
    rotations, root, joints = (np.asarray(a, np.float64) for a in (rotations, root, joints))
    if len(root) == 0:
        raise ValueError("an empty take has no first frame to start from")
    f = rotations[0, 0] @ np.array([0.0, 0.0, 1.0])
    yaw = float(np.arctan2(f[0], f[2]))  # frame 0's facing, level
    c, s = np.cos(yaw), np.sin(yaw)
    undo = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # a turn by -yaw about y
    shift = np.array([root[0, 0], 0.0, root[0, 2]])
    rot = rotations.copy()
    rot[:, 0] = undo @ rotations[:, 0]
    new_root = (root - shift) @ undo.T
    new_joints = (joints - shift) @ undo.T
    return rot, new_root, new_joints, {"root_xz_m": [float(root[0, 0]), float(root[0, 2])],
                                       "heading_deg": float(np.degrees(yaw))}


class Recorder:
    """Collects frames between ``start`` and ``stop`` (``add`` is called from the engine thread).

    ``music_events``, where given, returns the timeline's events (``core.audio.program``'s
    ``ProgramEvent``: kind, seconds, name, detail); the take keeps those within it."""

    def __init__(self, music_events: Callable[[], list[Any]] | None = None) -> None:
        self._lock = threading.Lock()
        self.recording = False
        self._frames: list[Any] = []
        self._times: list[float] = []  # each frame's music time on the timeline (s)
        self.meta: dict[str, Any] = {}
        self._music_events = music_events

    def start(self, meta: dict[str, Any] | None = None) -> None:
        with self._lock:
            self._frames = []
            self._times = []
            self.meta = dict(meta or {})
            self.recording = True

    def stop(self) -> int:
        with self._lock:
            self.recording = False
            return len(self._frames)

    def add(self, frame: Any, music_time_s: float | None = None) -> None:
        """Keep ``frame`` while recording; ``music_time_s`` is the timeline's music time it
        dances to (default its own ``music_time_s``), which times the music events."""
        if self.recording:
            with self._lock:
                if self.recording:
                    self._frames.append(frame)
                    self._times.append(float(frame.music_time_s if music_time_s is None else music_time_s))

    def __len__(self) -> int:
        return len(self._frames)

    def motion(self) -> Motion:
        with self._lock:
            frames = list(self._frames)
            times = list(self._times)
        if not frames:
            raise ValueError("nothing recorded yet: press Record, let it dance, then Stop")
        meta = dict(self.meta)
        meta["music_time_s"] = [times[0], times[-1]]
        meta["music_events"] = self._events_within(times[0], times[-1])
        rot, root, joints, where = at_origin(np.stack([f.rotations for f in frames]), np.stack([f.root for f in frames]),
                                             np.stack([f.joints for f in frames]))
        meta["world_start"] = where
        return Motion(
            rotations=rot.astype(np.float32),
            root=root.astype(np.float32),
            offsets=np.asarray(frames[0].offsets, np.float32),
            joints=joints.astype(np.float32),
            features=np.stack([f.features for f in frames]).astype(np.float32),
            meta=meta,
        )

    def _events_within(self, t0: float, t1: float) -> list[dict[str, Any]]:
        """The timeline's music events from ``t0`` to ``t1`` (s), each timed from the take's first
        frame (``t_s``), with the one in effect when the take began (``t_s`` <= 0) first."""
        if self._music_events is None:
            return []
        evs = sorted(self._music_events(), key=lambda e: e.seconds)
        before = [e for e in evs if e.seconds <= t0]
        keep = ([before[-1]] if before else []) + [e for e in evs if t0 < e.seconds <= t1 + 1.0 / FPS]
        if before:  # a mute in effect at the start is as much the take's as the track playing
            mutes = [e for e in before if e.kind in ("mute", "unmute")]
            if mutes and mutes[-1] is not before[-1]:
                keep.insert(0, mutes[-1])
        return [{"t_s": round(float(e.seconds) - t0, 4), "kind": str(e.kind), "name": str(e.name), "detail": str(e.detail)}
                for e in sorted(keep, key=lambda e: e.seconds)]


_FINGERPRINTS: dict[tuple[str, float], str] = {}


def checkpoint_record(checkpoint_dir: Any, encoder: str | None = None) -> dict[str, Any] | None:
    """Which weights made a take: the checkpoint folder (relative to the working folder where it
    lies under it) and the first 16 hex digits of the SHA-256 of the denoiser that ran
    (``df_<encoder>.safetensors``), so two folders with the same name tell apart. None for no
    checkpoint (a recorded take played back)."""
    if checkpoint_dir is None:
        return None
    d = Path(checkpoint_dir)
    try:
        name = str(d.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        name = str(d)
    out: dict[str, Any] = {"dir": name}
    weights = d / f"df_{encoder}.safetensors" if encoder else None
    if weights is not None and weights.is_file():
        key = (str(weights.resolve()), weights.stat().st_mtime)
        if key not in _FINGERPRINTS:  # a few MB: hashed once per file, not once per take
            _FINGERPRINTS[key] = hashlib.sha256(weights.read_bytes()).hexdigest()[:16]
        out.update(weights=weights.name, sha256_16=_FINGERPRINTS[key])
    return out


def take_meta(source: Any, kind: str, g1_mode: str, track: str | None) -> dict[str, Any]:
    """What a take records about itself when it starts: ``source`` is the studio's motion source
    (the engine, or a playback), ``kind`` its kind, ``g1_mode`` how the G1 follows ("off",
    "kinematic", "physics"), ``track`` what plays."""
    c = source.controls
    controls = {k: getattr(c, k) for k in c.__dataclass_fields__}
    bundle = getattr(source, "bundle", None)
    return {"source": kind,
            "checkpoint": checkpoint_record(getattr(bundle, "checkpoint_dir", None), controls.get("encoder")),
            "seed": int(controls.get("seed", 0)), "controls": controls, "g1_mode": str(g1_mode),
            "track": track, "latency_s": float(source.latency_s),
            "latency_frames": int(getattr(source, "latency_frames", round(float(source.latency_s) * FPS)))}


def motion_npz_bytes(motion: Motion) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        p = save_motion(Path(d) / "take.npz", motion)
        return p.read_bytes()


def bvh_bytes(motion: Motion) -> bytes:
    """BVH text of ``motion`` via ``core.motion.bvh.write_bvh`` (ImportError while it is missing)."""
    from core.motion.bvh import write_bvh  # type: ignore

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "take.bvh"
        try:
            write_bvh(p, motion)
        except (TypeError, AttributeError):
            write_bvh(motion, p)
        return p.read_bytes()


def robot_npz_bytes(traj: dict[str, Any]) -> bytes:
    """The robot's 50 Hz trajectory as ``.npz`` with ``qpos`` (N, 36), ``joint_names``, ``fps`` = 50."""
    qpos = np.asarray(traj["qpos"], np.float32)
    if qpos.ndim != 2 or len(qpos) == 0:
        raise ValueError("the robot recorded no trajectory (is the robot mode off?)")
    names = np.asarray([str(n) for n in traj.get("joint_names", [])])
    buf = io.BytesIO()
    extra = {"controller": np.asarray(str(traj["controller"]))} if "controller" in traj else {}  # who made it
    np.savez(buf, qpos=qpos, joint_names=names, fps=np.asarray(50), **extra)
    return buf.getvalue()


def wire_take(g: Any, recorder: Recorder, meta: Callable[[], dict[str, Any]], *, robot_take: Callable[[Motion], bytes],
              robot_available: bool, on_error: Callable[[str, BaseException], None]) -> None:
    """The page's Record button and the three downloads (``g``: ``studio.gui.GuiHandles``).

    ``meta()`` is what the take records about itself when it starts; ``robot_take`` turns the
    take into the robot's .npz; ``on_error(where, exception)`` reports a failed export."""

    @g.record.on_click
    def _(_e) -> None:
        if not recorder.recording:
            recorder.start(meta())
            g.record.label = "Stop recording"
            g.record_note.content = "Recording…"
            for b in (g.download_npz, g.download_bvh, g.download_robot):
                b.disabled = True
        else:
            n = recorder.stop()
            g.record.label = "Record"
            g.record_note.content = f"Recorded {n} frames ({n / FPS:.1f} s)."
            g.download_npz.disabled = n == 0
            g.download_bvh.disabled = n == 0
            g.download_robot.disabled = n == 0 or not robot_available

    def download(e: Any, name: str, make: Callable[[Motion], bytes]) -> None:
        try:
            data = make(recorder.motion())
        except Exception as ex:
            on_error(f"export {name}", ex)
            g.record_note.content = f"**Export failed:** {ex}"
            return
        if e.client is not None:
            e.client.send_file_download(name, data, save_immediately=True)

    g.download_npz.on_click(lambda e: download(e, "take.npz", motion_npz_bytes))
    g.download_bvh.on_click(lambda e: download(e, "take.bvh", bvh_bytes))
    g.download_robot.on_click(lambda e: download(e, "take_g1_50hz.npz", robot_take))
