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

from core.audio.io import AudioClipWarning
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


@dataclass(frozen=True)
class TempoReading:
    """What the tempo readout says: ``bpm`` (steadied), whether it is ``sure``, and the range
    of what the tracker read over the window (``low``, ``high``) for when it is not."""

    bpm: float
    sure: bool
    low: float
    high: float


class TempoReadout:
    """The tempo the page shows: the causal beat tracker's running tempo, the one beat lock
    times the dance on (``core.audio.beat_tracker.BeatState.bpm``), steadied, and marked unsure
    when the tracker has not held one tempo.

    The tracker reads a tempo on a grid of whole frames (92 bpm falls between 90 and 94.7) and
    now and then moves to another metrical level for seconds (120 to 82 and back on a steady
    house track): shown as it comes, the number jumps. Here the value is the mean, over the last
    ``steady_s``, of the readings near their median (so a grid flicker averages out, a level
    jump does not mix in), and it is *sure* only while at least ``share`` of the readings of the
    last ``window_s`` lie within ``tol`` of it. The first ``settle_s`` of a song (the tracker
    starts from its 120-bpm prior) never count. ``add`` is cheap (called from the engine thread
    with each frame); ``read`` does the work (the panel, a few times a second)."""

    def __init__(self, steady_s: float = 2.0, window_s: float = 20.0, settle_s: float = 3.0, share: float = 0.9,
                 tol: float = 0.05) -> None:
        self.steady = max(1, int(round(steady_s * FPS)))
        self.window = max(self.steady, int(round(window_s * FPS)))
        self.settle = int(round(settle_s * FPS))
        self.share, self.tol = float(share), float(tol)
        self._bpm: collections.deque[float] = collections.deque(maxlen=self.window)
        self._song: Any = object()
        self._heard = 0  # frames of the song now playing

    def add(self, bpm: float, song_start: int | None = None) -> None:
        """One frame's tracker tempo; ``song_start`` (the tracker's own) changing means a new song."""
        if song_start != self._song:
            self._song = song_start
            self._bpm.clear()
            self._heard = 0
        self._heard += 1
        if self._heard > self.settle and bpm > 0:
            self._bpm.append(float(bpm))

    def read(self) -> TempoReading | None:
        """The reading now, or None while too little of the song has been heard."""
        v = np.asarray(self._bpm, np.float64)
        if len(v) < self.steady:
            return None
        recent = v[-self.steady:]
        centre = float(np.median(recent))
        near = np.abs(recent / centre - 1.0) <= 0.06
        if not near.any():  # the median fell between two levels: the newest reading's level
            near = np.abs(recent / recent[-1] - 1.0) <= 0.06
        bpm = float(recent[near].mean())
        sure = bool(np.mean(np.abs(v / bpm - 1.0) <= self.tol) >= self.share)
        return TempoReading(bpm, sure, float(np.percentile(v, 5)), float(np.percentile(v, 95)))


def tempo_text(reading: TempoReading | None) -> str:
    """The tempo in words, in a text of one length whatever it says (the panel must not jump)."""
    if reading is None:
        return "listening…"
    if reading.sure:
        return f"about {reading.bpm:3.0f} beats per minute"
    return f"unsure ({reading.low:3.0f}–{reading.high:3.0f} bpm)"


def song_position(music_time_s: float, events: Iterable[Any], length_s: float | None) -> float | None:
    """Where in the song now playing the music time ``music_time_s`` (s, on the timeline) is:
    seconds since the last switch (``core.audio.program.ProgramEvent`` of kind "switch") at or
    before it, wrapped by the song's ``length_s`` (tracks loop); None before any switch."""
    start = None
    for e in events:
        if e.kind == "switch" and e.seconds <= music_time_s + 1e-9:
            start = e.seconds if start is None or e.seconds >= start else start
    if start is None:
        return None
    pos = max(0.0, music_time_s - start)
    return pos % length_s if length_s else pos


def clock_text(seconds: float | None) -> str:
    """m:ss, as a player shows a position ("–:––" when unknown)."""
    if seconds is None or not np.isfinite(seconds):
        return "–:––"
    s = int(seconds)
    return f"{s // 60}:{s % 60:02d}"


def _robot_lines(metrics: dict[str, float]) -> list[str]:
    """Two lines, always: how the G1 keeps up, and (in physics) how it tracks."""
    bits = []
    if "ik_ms_p50" in metrics:
        bits.append(f"IK {metrics['ik_ms_p50']:4.1f} ms")
    if metrics.get("sim_rtf"):
        bits.append(f"{metrics['sim_rtf']:3.0f}× real time")
    if "sim_delay_s" in metrics:
        bits.append(f"{metrics['sim_delay_s'] * 1e3:3.0f} ms late")
    first = "**G1** " + (" · ".join(bits) if bits else "off")
    dropped = f"{metrics['frames_dropped']:.0f} frames dropped" if metrics.get("frames_dropped") else ""
    if metrics.get("physics"):
        second = (f"**G1 physics** {metrics.get('falls', 0):.0f} falls · {metrics.get('tracking_error_rad', 0.0):.3f} rad · "
                  + (dropped or f"{metrics.get('root_distance_m_mean', 0.0):.2f} m off path"))
    else:
        second = "**G1 physics** not running" + (f" · {dropped}" if dropped else " (kinematic or off)")
    return [first, second]


def _event_text(t: float, label: str, width: int = 12) -> str:
    label = str(label)
    return f"{clock_text(t)} {md_text(label if len(label) <= width else label[:width - 1] + '…')}"


READOUT_LINES = 11  # the panel's Readouts always shows this many lines, so it never changes height


def readout_lines(frame: Any, *, fps: float, metrics: dict[str, float], ticks: TickStats, latency_s: float,
                  latency_frames: int, sound_delay_s: float | None, priority: str, muted: bool, level_db: float,
                  music_time_s: float, events: Iterable[tuple[float, str]], song_s: float | None = None,
                  song_len_s: float | None = None, tempo: TempoReading | None = None) -> list[str]:
    """The numbers under Readouts, in plain words with units: always ``READOUT_LINES`` lines,
    each short enough not to wrap in the panel, with its numbers in fixed widths, so the panel
    below does not move while the numbers change (what is missing reads "—").

    ``frame`` is the newest engine frame (None before the first); ``sound_delay_s`` is None
    where there is no sound output; ``priority`` is the engine thread's scheduling as the
    engine reports it ("" where unknown); ``events`` are (music time s, label), oldest first;
    ``song_s`` is the position in the song playing (``song_position``; None: the timeline's
    ``music_time_s`` is shown), ``song_len_s`` its length, ``tempo`` the ``TempoReadout``'s reading.
    """
    t = ticks.summary()
    share = 100.0 * ticks.over / ticks.n if ticks.n else 0.0
    if not priority:
        thread = "—"
    elif priority.startswith("real-time"):
        thread = "real-time priority"
    else:
        thread = "normal priority (no real-time)"
    where = clock_text(music_time_s if song_s is None else song_s) + (f" of {clock_text(song_len_s)}" if song_len_s else "")
    if frame is None:
        music, beat = "—", "—"
    elif muted:
        music, beat = f"{where} · muted: the model hears silence", "—"
    elif level_db < SILENCE_DB:
        music, beat = f"{where} · silence", "—"
    else:
        word = "loud" if level_db > -12 else ("medium" if level_db > -24 else "quiet")
        music, beat = f"{where} · {word} ({level_db:3.0f} dB)", tempo_text(tempo)
    evs = list(events)[-2:]
    lines = [
        f"**Engine latency** {latency_s * 1e3:3.0f} ms ({latency_frames:2d} frames; Window l)",
        (f"**Sound** delayed {sound_delay_s * 1e3:3.0f} ms to match the picture"
         if sound_delay_s is not None else "**Sound** none on this machine (no sound device)"),
        f"**Engine tick** median {t['p50']:4.1f} · p99 {t['p99']:4.1f} ms (frame {BUDGET_MS:.1f})",
        f"**Over the frame** {t['window_over']} of the last {t['window']} · {share:.1f} % in all",
        f"**Frames** {fps:2.0f} shown per second · {ticks.skipped} music frames skipped",
        f"**Engine thread** {thread}",
        f"**Music** {music}",
        f"**Tempo** {beat}",
        *_robot_lines(metrics or {}),
        "**Events** " + (" · ".join(_event_text(t, lab) for t, lab in evs) if evs else "—"),
    ]
    return lines


def status_line(kind: str, music: str, paused: bool, muted: bool, recording: bool, width: int = 24) -> str:
    """The line at the top of the panel; ``music`` is already page text (markdown-escaped). A long
    track name is cut to ``width`` characters, so the line keeps to one line and the panel under
    it does not move when the track changes."""
    what = "live engine" if kind == "engine" else "recorded take"
    state = "⏸ paused" if paused else ("🔇 muted" if muted else "▶ playing")
    rec = " · ⏺ recording" if recording else ""
    if len(music) > width:
        music = music[:width - 1].rstrip("\\") + "…"
    return f"**DiscoForcing Studio** · {what} · {state} **{music}**{rec}"


def audio_notes(warned: Iterable[Any]) -> str:
    """What the page says, as a note and not an error, about warnings raised while decoding a
    file (``core.audio.io.AudioClipWarning``: the file plays as it is); "" for none."""
    if any(isinstance(w, AudioClipWarning) for w in warned):
        return ("Note: this file is clipped (samples at full scale, as in a loud master); it plays as it is, "
                "and the dance follows it.")
    return ""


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
