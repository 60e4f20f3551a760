"""``MotionPlayback``: play a recorded take (a motion ``.npz``) on the music clock.

It speaks the engine's interface (``start/stop/latest/subscribe/set_controls/reset/program/
clock/controls/control_ranges/latency_s/errors``), so the studio shows a recorded take the
same way it shows live generation: one ``Frame`` per 30 Hz music frame, the take advancing
only while music plays (muted: the body holds still; paused: nothing is emitted). Energy is
measured from the audio the program plays; the beat phase comes from the take's beats.
"""
from __future__ import annotations

import dataclasses
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from core.motion.io import Motion, load_motion
from core.motion.skeleton import REST_OFFSETS, rest_joints
from studio.audio import HOP, SR, is_paused, make_clock, make_program

from core.engine import CONTROL_RANGES, Controls, Frame, clamp_controls


class MotionPlayback:
    """A recorded take as a motion source (see the module docstring)."""

    latency_frames = 0
    latency_s = 0.0

    def __init__(self, motion: Motion | str | Path, clock: Any = None, program: Any = None,
                 controls: Controls | None = None, name: str | None = None) -> None:
        if not isinstance(motion, Motion):
            name = name or Path(motion).name
            motion = load_motion(motion)
        self.motion = motion
        self.name = name or "take"
        self.clock = clock if clock is not None else make_clock()
        self.program = program if program is not None else make_program(self.clock)
        self.controls = controls or Controls()
        self.control_ranges = dict(CONTROL_RANGES)
        self.errors: list[str] = []
        self._subs: list[Callable[[Any], None]] = []
        self._latest: Any = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pos = 0  # frame of the take shown
        self._index = 0
        beats = motion.beats if motion.beats is not None else np.arange(0, len(motion), 15)
        self._beats = np.asarray(beats, dtype=np.int64)
        if len(self._beats) >= 2:
            self._tempo = float(60.0 * motion.fps / np.median(np.diff(self._beats)))
        else:
            self._tempo = 120.0

    # ------------------------------------------------------------------ engine interface
    def start(self) -> None:
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="motion-playback", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
            self._thread = None

    def latest(self) -> Any:
        return self._latest

    def subscribe(self, fn: Callable[[Any], None]) -> None:
        with self._lock:
            self._subs.append(fn)

    def set_controls(self, **changes: Any) -> tuple[Controls, list[str]]:
        with self._lock:
            self.controls, warnings = clamp_controls(self.controls, changes, self.control_ranges)
        if "muted" in changes and hasattr(self.program, "set_muted"):
            self.program.set_muted(bool(self.controls.muted))
        return self.controls, warnings

    def reset(self) -> None:
        with self._lock:
            self._pos = int(np.random.default_rng(self.controls.seed).integers(0, max(1, len(self.motion))))

    # ------------------------------------------------------------------ the loop
    def _run(self) -> None:
        last_music_frame = self.clock.now_samples() // HOP
        while not self._stop.is_set():
            try:
                now = self.clock.now_samples() // HOP
                if is_paused(self.clock) or now <= last_music_frame:
                    time.sleep(0.004)
                    continue
                # Catch up at most a few frames (never spin after a long stall).
                last_music_frame = max(last_music_frame, now - 3)
                while last_music_frame < now:
                    last_music_frame += 1
                    self._tick(last_music_frame)
            except Exception as e:  # the loop keeps running
                self.errors = (self.errors + [f"playback: {type(e).__name__}: {e}"])[-20:]
                time.sleep(0.1)

    def _tick(self, music_frame: int) -> None:
        t0 = time.perf_counter()
        end = (music_frame + 1) * HOP
        audio = np.asarray(self.program.window(end, 2 * HOP), dtype=np.float32)
        energy = float(np.sqrt(np.mean(audio**2))) if audio.size else 0.0
        m = self.motion
        with self._lock:
            muted = self.controls.muted or bool(getattr(self.program, "muted", False))
            if not muted:
                self._pos = (self._pos + 1) % len(m)
            pos = self._pos
            subs = list(self._subs)
        b = self._beats
        k = int(np.searchsorted(b, pos, side="right")) - 1
        if 0 <= k < len(b) - 1:
            phase = (pos - b[k]) / max(1, b[k + 1] - b[k])
        else:
            phase = (pos % 15) / 15.0
        tick_ms = (time.perf_counter() - t0) * 1e3
        f = Frame(index=self._index, music_time_s=music_frame * HOP / SR, joints=m.joints[pos],
                  rotations=m.rotations[pos], root=m.root[pos], offsets=m.offsets, features=m.features[pos],
                  energy=energy, beat_phase=float(phase), tempo_bpm=self._tempo, tick_ms=tick_ms,
                  timings={"music_ms": tick_ms, "sampler_ms": 0.0, "decode_ms": 0.0}, events=())
        self._index += 1
        self._latest = f
        for fn in subs:
            try:
                fn(f)
            except Exception as e:
                self.errors = (self.errors + [f"subscriber: {type(e).__name__}: {e}"])[-20:]


def procedural_take(seconds: float = 8.0, bpm: float = 120.0, fps: int = 30) -> Motion:
    """A simple looping dance (bounce, sway, arm waves), for when no take or checkpoint exists."""
    from core.motion.rotations import axis_angle_to_matrix
    from core.motion.skeleton import pelvis_height

    T = int(seconds * fps)
    t = np.arange(T) / fps
    w = 2 * np.pi * bpm / 60.0
    aa = np.zeros((T, 22, 3))
    aa[:, 0, 1] = 0.35 * np.sin(w * t / 4)            # pelvis yaw
    aa[:, 0, 2] = 0.08 * np.sin(w * t / 2)            # hip sway
    aa[:, 3, 0] = 0.15 + 0.1 * np.sin(w * t)          # spine bob
    aa[:, 6, 2] = -0.1 * np.sin(w * t / 2)
    aa[:, 15, 0] = 0.15 * np.sin(w * t)               # head nod
    for side, sgn in ((1, 1.0), (2, -1.0)):
        aa[:, side, 0] = -0.25 - 0.2 * np.maximum(0, np.sin(w * t / 2 * sgn))
    for knee in (4, 5):
        aa[:, knee, 0] = 0.35 + 0.25 * (0.5 + 0.5 * np.cos(w * t))
    for ankle in (7, 8):
        aa[:, ankle, 0] = -0.1 - 0.12 * (0.5 + 0.5 * np.cos(w * t))
    aa[:, 16, 2] = -1.0 + 0.6 * np.sin(w * t / 2)      # left shoulder: arm down/up
    aa[:, 17, 2] = 1.0 + 0.6 * np.sin(w * t / 2 + np.pi)
    aa[:, 18, 1] = 0.9 + 0.5 * np.sin(w * t)           # elbows pump
    aa[:, 19, 1] = -0.9 - 0.5 * np.sin(w * t + np.pi / 2)
    rot = np.asarray(axis_angle_to_matrix(aa), np.float32)
    off = REST_OFFSETS.copy()
    h = pelvis_height(off)
    root = np.stack([0.12 * np.sin(w * t / 4), h - 0.07 * (0.5 + 0.5 * np.cos(w * t)) - 0.05, 0.06 * np.sin(w * t / 2)], 1)
    beats = np.arange(0, T, int(round(fps * 60 / bpm)))
    return Motion(rotations=rot, root=root.astype(np.float32), offsets=off, meta={"source": "studio procedural"}, beats=beats)


def rest_pose_joints() -> np.ndarray:
    return rest_joints(REST_OFFSETS)
