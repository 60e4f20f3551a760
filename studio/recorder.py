"""Record a take from the frame stream and export it: motion ``.npz``, ``.bvh``, robot ``.npz``;
``wire_take`` connects the page's Record and download buttons to a ``Recorder``."""
from __future__ import annotations

import io
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable

import numpy as np

from core.motion.io import Motion, save_motion
from core.timebase import FPS


class Recorder:
    """Collects frames between ``start`` and ``stop`` (``add`` is called from the engine thread)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.recording = False
        self._frames: list[Any] = []
        self.meta: dict[str, Any] = {}

    def start(self, meta: dict[str, Any] | None = None) -> None:
        with self._lock:
            self._frames = []
            self.meta = dict(meta or {})
            self.recording = True

    def stop(self) -> int:
        with self._lock:
            self.recording = False
            return len(self._frames)

    def add(self, frame: Any) -> None:
        if self.recording:
            with self._lock:
                if self.recording:
                    self._frames.append(frame)

    def __len__(self) -> int:
        return len(self._frames)

    def motion(self) -> Motion:
        with self._lock:
            frames = list(self._frames)
        if not frames:
            raise ValueError("nothing recorded yet: press Record, let it dance, then Stop")
        meta = dict(self.meta)
        meta["events"] = [list(map(_plain, e)) if isinstance(e, (tuple, list)) else _plain(e) for f in frames for e in f.events]
        meta["music_time_s"] = [float(frames[0].music_time_s), float(frames[-1].music_time_s)]
        return Motion(
            rotations=np.stack([f.rotations for f in frames]).astype(np.float32),
            root=np.stack([f.root for f in frames]).astype(np.float32),
            offsets=np.asarray(frames[0].offsets, np.float32),
            joints=np.stack([f.joints for f in frames]).astype(np.float32),
            features=np.stack([f.features for f in frames]).astype(np.float32),
            meta=meta,
        )


def _plain(x: Any) -> Any:
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    return x if isinstance(x, (int, float, str, bool)) or x is None else str(x)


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
    np.savez(buf, qpos=qpos, joint_names=names, fps=np.asarray(50))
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
