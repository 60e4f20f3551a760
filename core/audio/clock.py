"""Clocks: the audio playhead as an absolute sample index at ``SR`` — the master time.

Three implementations of one protocol: ``MonotonicClock`` (wall time, for live runs without
a trustworthy device), ``VirtualClock`` (advanced by the caller: offline runs go as fast as
the CPU allows through the same engine code), ``DeviceClock`` (advanced by a playback
callback). NOTES.md: an ALSA null device "plays" faster than real time, so a DeviceClock is
only trustworthy on a real card; ``DeviceClock.plausible()`` checks for that.
"""
from __future__ import annotations

import threading
import time
from typing import Callable, Protocol, runtime_checkable

from core.audio.io import HOP, SR


@runtime_checkable
class AudioClock(Protocol):
    """Anything that says where the playhead is, in samples at SR."""

    def now_samples(self) -> int: ...


def frame_of(sample: int) -> int:
    """Index of the last *complete* music frame at a playhead ``sample`` (-1 before the first)."""
    return int(sample) // HOP - 1


class MonotonicClock:
    """Playhead driven by ``time.monotonic()``; can pause, resume and seek."""

    def __init__(self, sr: int = SR, start_paused: bool = False,
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        self.sr = sr
        self._time = time_fn
        self._lock = threading.Lock()
        self._offset = 0.0  # samples accumulated while running before the last resume
        self._t0: float | None = None if start_paused else self._time()

    @property
    def running(self) -> bool:
        return self._t0 is not None

    def now_samples(self) -> int:
        with self._lock:
            extra = 0.0 if self._t0 is None else (self._time() - self._t0) * self.sr
            return int(self._offset + extra)

    def pause(self) -> None:
        with self._lock:
            if self._t0 is not None:
                self._offset += (self._time() - self._t0) * self.sr
                self._t0 = None

    def resume(self) -> None:
        with self._lock:
            if self._t0 is None:
                self._t0 = self._time()

    def seek(self, sample: int) -> None:
        with self._lock:
            self._offset = float(sample)
            if self._t0 is not None:
                self._t0 = self._time()


class VirtualClock:
    """Playhead advanced explicitly (offline generation, tests)."""

    def __init__(self, start: int = 0) -> None:
        self._now = int(start)
        self._lock = threading.Lock()

    def now_samples(self) -> int:
        return self._now

    def advance(self, n: int) -> int:
        """Move forward by ``n`` samples; returns the new playhead."""
        if n < 0:
            raise ValueError("VirtualClock cannot go backwards")
        with self._lock:
            self._now += int(n)
            return self._now

    def advance_frames(self, frames: int = 1) -> int:
        return self.advance(frames * HOP)

    def set(self, sample: int) -> None:
        with self._lock:
            self._now = int(sample)


class DeviceClock:
    """Playhead counted from what an output callback has handed to the device.

    The studio calls ``advance(frames)`` from its sounddevice output callback (at SR). Between
    callbacks ``now_samples`` interpolates with the monotonic clock, at most one block ahead,
    so the playhead moves smoothly instead of in callback-sized steps.
    """

    def __init__(self, sr: int = SR, latency_samples: int = 0,
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        self.sr = sr
        self.latency_samples = int(latency_samples)  # device output latency, subtracted
        self._time = time_fn
        self._lock = threading.Lock()
        self._count = 0
        self._last_block = 0
        self._last_t: float | None = None
        self._first_t: float | None = None

    def advance(self, frames: int) -> None:
        """Called by the output callback after it wrote ``frames`` samples."""
        with self._lock:
            t = self._time()
            if self._first_t is None:
                self._first_t = t
            self._count += int(frames)
            self._last_block = int(frames)
            self._last_t = t

    def now_samples(self) -> int:
        with self._lock:
            if self._last_t is None:
                return 0
            ahead = min((self._time() - self._last_t) * self.sr, self._last_block)
            return max(0, int(self._count - self._last_block + ahead) - self.latency_samples)

    def plausible(self, tolerance: float = 0.2) -> bool:
        """Does the device consume samples at about real time? (False on an ALSA null sink.)"""
        with self._lock:
            if self._first_t is None or self._last_t is None or self._last_t - self._first_t < 0.5:
                return True  # too early to tell
            rate = (self._count - self._last_block) / (self._last_t - self._first_t)
            return abs(rate / self.sr - 1.0) < tolerance
