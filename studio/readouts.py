"""The page's readouts: the numbers under Readouts, the status line and the error list, as text.

Pure functions of what the app measured, so the words and units the page shows live in one
place: ``TickStats`` (the engine's ticks as the page reports them), ``loudness_db`` (how loud
the music the model hears is), ``readout_lines``, ``status_line`` and ``error_text``.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from core.timebase import FPS
from studio.gui import md_text

BUDGET_MS = 1000.0 / FPS  # one frame: the engine's tick budget
TICK_WINDOW = 900  # ticks behind the tick readouts (30 s)
SILENCE_DB = -60.0  # quieter than this (dB below full scale) is silence: nothing musical is shown


def loudness_db(x: np.ndarray) -> float:
    """RMS level of ``x`` in dB below full scale (a full-scale sine is -3 dB); -120 for digital silence."""
    x = np.asarray(x, np.float32)
    rms = float(np.sqrt(np.mean(np.square(x, dtype=np.float64)))) if x.size else 0.0
    return 20.0 * float(np.log10(rms)) if rms > 1e-6 else -120.0


@dataclass
class TickStats:
    """Engine ticks as the page reports them: a window for p50/p99 and counts since the start."""

    recent: collections.deque = None  # type: ignore[assignment]
    n: int = 0
    over: int = 0  # ticks longer than the 33.3 ms frame
    over2: int = 0  # ticks longer than two frames
    skipped: int = 0  # music frames the engine skipped (frame indices that never arrived)
    last_index: int | None = None

    def __post_init__(self) -> None:
        self.recent = collections.deque(maxlen=TICK_WINDOW)

    def add(self, index: int, tick_ms: float) -> None:
        self.recent.append(float(tick_ms))
        self.n += 1
        self.over += tick_ms > BUDGET_MS
        self.over2 += tick_ms > 2 * BUDGET_MS
        if self.last_index is not None and index > self.last_index + 1:
            self.skipped += index - self.last_index - 1
        self.last_index = int(index)

    def summary(self) -> dict[str, float]:
        r = np.asarray(self.recent, np.float64)
        if not len(r):
            return {"p50": 0.0, "p99": 0.0, "window": 0, "window_over": 0}
        return {"p50": float(np.median(r)), "p99": float(np.percentile(r, 99)), "window": int(len(r)),
                "window_over": int((r > BUDGET_MS).sum())}


def _music_line(frame: Any, music_time_s: float, level_db: float, muted: bool) -> str:
    if muted:
        music = "muted: the model hears silence"
    elif level_db < SILENCE_DB:
        music = "silence"
    else:
        word = "loud" if level_db > -12 else ("medium" if level_db > -24 else "quiet")
        bpm = f" · about {frame.tempo_bpm:.0f} beats per minute" if frame.tempo_bpm > 0 else ""
        music = f"{word} ({level_db:.0f} dB; 0 dB is full scale){bpm}"
    return f"**Music** {music_time_s:.1f} s · {music}"


def _robot_line(metrics: dict[str, float]) -> str | None:
    bits = []
    if "ik_ms_p50" in metrics:
        bits.append(f"retarget {metrics['ik_ms_p50']:.1f} ms per frame")
    if metrics.get("sim_rtf"):
        bits.append(f"simulation {metrics['sim_rtf']:.1f}× real time")
    if "sim_delay_s" in metrics:
        bits.append(f"{metrics['sim_delay_s'] * 1e3:.0f} ms behind the avatar")
    if metrics.get("frames_dropped"):
        bits.append(f"{metrics['frames_dropped']:.0f} frames dropped")
    return "**G1** " + " · ".join(bits) if bits else None


def readout_lines(frame: Any, *, fps: float, metrics: dict[str, float], ticks: TickStats, latency_s: float,
                  latency_frames: int, sound_delay_s: float | None, priority: str, muted: bool, level_db: float,
                  music_time_s: float, events: Iterable[tuple[float, str]]) -> list[str]:
    """The numbers under Readouts, in plain words with units.

    ``frame`` is the newest engine frame (None before the first); ``sound_delay_s`` is None
    where there is no sound output; ``priority`` is the engine thread's scheduling as the
    engine reports it ("" where unknown); ``events`` are (music time s, label), oldest first.
    """
    t = ticks.summary()
    share = 100.0 * ticks.over / ticks.n if ticks.n else 0.0
    lines = [
        f"**Engine latency** {latency_s * 1e3:.0f} ms ({latency_frames} frames; set by Window l)",
        (f"**Sound delayed by** {sound_delay_s * 1e3:.0f} ms, so what you hear matches what you see"
         if sound_delay_s is not None else "**Sound** none on this machine (no sound device)"),
        f"**Engine tick** median {t['p50']:.1f} ms · 99th percentile {t['p99']:.1f} ms "
        f"(last {t['window'] / FPS:.0f} s; the frame is {BUDGET_MS:.1f} ms)",
        f"**Ticks over the frame** {t['window_over']} of the last {t['window']} · "
        f"{ticks.over} of {ticks.n} since the start ({share:.1f} %) · "
        f"{ticks.skipped} music frames skipped",
        f"**Frames shown** {fps:.0f} per second",
    ]
    if priority:
        lines.append("**Engine thread** " + ("real-time priority (audio-style scheduling)" if priority.startswith("real-time")
                                             else "normal priority (" + md_text(priority.partition("(")[2].rstrip(")") or priority) + ")"))
    if frame is not None:
        lines.append(_music_line(frame, music_time_s, level_db, muted))
    robot = _robot_line(metrics) if metrics else None
    if robot:
        lines.append(robot)
    evs = list(events)[-4:]
    if evs:
        lines.append("**Events** " + " · ".join(f"{t:.1f} s {md_text(lab)}" for t, lab in evs))
    return lines


def status_line(kind: str, music: str, paused: bool, muted: bool, recording: bool) -> str:
    """The line at the top of the panel; ``music`` is already page text (markdown-escaped)."""
    what = "live engine" if kind == "engine" else "recorded take"
    state = "⏸ paused" if paused else ("🔇 muted" if muted else "▶ playing")
    rec = " · ⏺ recording" if recording else ""
    return f"**DiscoForcing Studio** · {what} · {state} **{music}**{rec}"


def error_text(errors: list[str]) -> str:
    """The Errors panel: the last eight, one line each, at most 300 characters."""
    if not errors:
        return "No errors."
    return "\n".join(f"- {md_text(' | '.join(x.strip() for x in e.splitlines() if x.strip())[:300])}" for e in errors[-8:])


def plot_series(hist: list[tuple], events: Iterable[tuple[float, str]], fps: float,
                points: int) -> tuple[np.ndarray, tuple, tuple] | None:
    """The Music and Engine plots over the kept history, thinned to ``points``.

    ``hist`` rows are (music time s, level dB, beat phase, tick ms). Returns (x, the music
    plot's data with a 1 at each event, the engine plot's data with the frame budget and the
    frames shown per second), or None with under two rows."""
    if len(hist) < 2:
        return None
    h = np.asarray(hist, np.float64)
    h = h[np.linspace(0, len(h) - 1, min(points, len(h))).astype(int)]
    x = h[:, 0]
    ev = np.zeros(len(x))
    for t, _ in events:
        if x[0] <= t <= x[-1] + 0.1:
            ev[int(np.argmin(np.abs(x - t)))] = 1.0
    return x, (x, h[:, 1], h[:, 2], ev), (x, h[:, 3], np.full(len(x), BUDGET_MS), np.full(len(x), fps))
