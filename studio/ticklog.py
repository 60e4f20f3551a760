"""The engine's ticks as the benchmark and the soak measure them, and the /proc readers behind them.

Per tick (``TickLog``, subscribed to the engine, so taken on the engine thread): wall time
(``tick_ms``, what the frame budget is about), the engine thread's CPU time (``cpu_ms``), and
its run-queue wait since the previous tick (``wait_ms``, from ``/proc/thread-self/schedstat``);
wall minus CPU minus wait is time blocked inside our own process (the GIL, locks). A tick that
is long because other processes held the cores shows that wait; one that is long for our own
reasons does not (``tick_summary`` splits them).
"""
from __future__ import annotations

import os
import threading
import time

import numpy as np

from studio.readouts import BUDGET_MS


def thread_schedstat() -> tuple[float, float]:
    """(CPU ms, run-queue wait ms) of the calling thread since it started (Linux schedstat);
    (nan, nan) where the kernel does not provide it."""
    try:
        with open("/proc/thread-self/schedstat") as f:
            run_ns, wait_ns, _ = f.read().split()
        return int(run_ns) / 1e6, int(wait_ns) / 1e6
    except (OSError, ValueError):
        return float("nan"), float("nan")


def rss_mb(pid: int | str = "self") -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def descendants(pid: int) -> list[int]:
    """Process ids below ``pid`` (the Playwright driver and the Chromium it starts)."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def loadavg() -> float:
    try:
        with open("/proc/loadavg") as f:
            return float(f.read().split()[0])
    except OSError:
        return float("nan")


class TickLog:
    """Subscribed to the engine: one row per frame, taken on the engine thread itself, into a
    preallocated array (the log must not grow the memory it helps to measure)."""

    COLS = ("t", "index", "tick_ms", "cpu_ms", "wait_ms", "music_s")

    def __init__(self, capacity: int = 30 * 60 * 130) -> None:
        self._a = np.full((int(capacity), 6), np.nan)
        self.n = 0
        self._last_wait: float | None = None
        self.tid: int | None = None

    def __len__(self) -> int:
        return self.n

    def __call__(self, f) -> None:
        _, wait = thread_schedstat()
        if self.tid is None:
            self.tid = threading.get_native_id()
        d_wait = wait - self._last_wait if self._last_wait is not None else 0.0
        self._last_wait = wait
        if self.n < len(self._a):
            self._a[self.n] = (time.monotonic(), f.index, f.tick_ms, f.timings.get("cpu_ms", np.nan), d_wait, f.music_time_s)
            self.n += 1

    def array(self, t0: float = 0.0) -> np.ndarray:
        a = self._a[: self.n]
        return a[a[:, 0] >= t0]


def tick_summary(a: np.ndarray) -> dict:
    """Tick statistics of TickLog rows; ticks over two frames split by who held the core."""
    if not len(a):
        return {"ticks": 0}
    tick, cpu, wait = a[:, 2], a[:, 3], a[:, 4]
    over2 = np.flatnonzero(tick > 2 * BUDGET_MS)
    # A long tick is another process's doing when, without the time the engine thread spent
    # waiting for a core (run-queue wait, which no thread of ours causes at real-time
    # priority), it would have fitted in two frames.
    blocked = np.minimum(wait, np.maximum(tick - np.nan_to_num(cpu, nan=0.0), 0.0))
    others = [int(i) for i in over2 if tick[i] - blocked[i] <= 2 * BUDGET_MS]
    ours = [int(i) for i in over2 if i not in set(others)]
    idx = a[:, 1].astype(np.int64)
    gaps = np.diff(idx)
    return {
        "ticks": int(len(a)),
        "tick_ms_p50": float(np.median(tick)), "tick_ms_p99": float(np.percentile(tick, 99)),
        "tick_ms_max": float(tick.max()),
        "cpu_ms_p50": float(np.nanmedian(cpu)) if np.isfinite(cpu).any() else None,
        "wait_ms_p50": float(np.median(wait)), "wait_ms_p99": float(np.percentile(wait, 99)),
        "over_budget": int((tick > BUDGET_MS).sum()), "over_budget_share": float((tick > BUDGET_MS).mean()),
        "over_2x_budget": int(len(over2)),
        "over_2x_caused_by_other_processes": len(others),
        "over_2x_not_explained_by_waiting": len(ours),
        "over_2x_ticks": [{"t_s": round(float(a[i, 0] - a[0, 0]), 2), "tick_ms": round(float(tick[i]), 1),
                           "cpu_ms": round(float(cpu[i]), 1), "wait_ms": round(float(wait[i]), 1),
                           "cause": "other processes" if i in others else "unexplained"} for i in over2[:200]],
        "frames_skipped": int(np.clip(gaps - 1, 0, None).sum()) if len(gaps) else 0,
        "frames_per_s": float(len(a) / max(1e-9, a[-1, 0] - a[0, 0])) if len(a) > 1 else 0.0,
    }
