"""Offline generation: the real-time engine on a virtual clock, with scripted music events.

``generate`` plays a list of tracks with switch times and mute intervals through the same
``Engine.tick`` the studio uses, and returns a motion clip whose frame i belongs to music
frame i (the start-up frames of the FIFO window are dropped), plus the program audio.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from core.audio import HOP, SR
from core.engine import Controls, Engine, Frame
from core.timebase import FPS


@dataclass(frozen=True)
class MusicEvent:
    frame: int
    kind: str  # "switch" | "mute" | "unmute"
    detail: str = ""


def schedule_events(n_tracks: int, switch_at: Sequence[float], mutes: Sequence[tuple[float, float]]) -> list[MusicEvent]:
    """Turn CLI-style switch times (s) and mute intervals (s) into frame-indexed events."""
    if len(switch_at) > max(0, n_tracks - 1):
        raise ValueError(f"{len(switch_at)} --switch-at times need {len(switch_at) + 1} tracks, got {n_tracks}")
    if list(switch_at) != sorted(switch_at):
        raise ValueError(f"--switch-at times must increase: {list(switch_at)}")
    ev = [MusicEvent(int(round(s * FPS)), "switch", str(i + 1)) for i, s in enumerate(switch_at)]
    for a, b in mutes:
        if not (0 <= a < b):
            raise ValueError(f"mute interval {a}:{b} must satisfy 0 <= start < end")
        ev += [MusicEvent(int(round(a * FPS)), "mute"), MusicEvent(int(round(b * FPS)), "unmute")]
    return sorted(ev, key=lambda e: (e.frame, e.kind))


def generate(engine: Engine, sources: Sequence, seconds: float, events: Sequence[MusicEvent] = (),
             progress: bool = False) -> tuple[list[Frame], np.ndarray]:
    """Run ``engine`` over ``seconds`` of music from ``sources`` (AudioSource objects; the
    first plays from the start, ``switch`` events move to the next). Returns the frames of
    music frames 0..T-1 and the program audio that the model heard (T*HOP samples)."""
    if not sources:
        raise ValueError("no music given")
    n = int(round(seconds * FPS))
    if n <= 0:
        raise ValueError(f"--seconds must be positive, got {seconds}")
    engine.program.set_source(sources[0])
    pending = sorted(events, key=lambda e: e.frame)
    frames: list[Frame] = []
    it = range(n + engine.latency_frames - 1)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="generate", unit="frame")
    for tau in it:
        while pending and pending[0].frame <= tau:
            e = pending.pop(0)
            if e.kind == "switch":
                engine.program.set_source(sources[int(e.detail)])
            elif e.kind in ("mute", "unmute"):
                engine.set_controls(muted=e.kind == "mute")
        frames += [f for f in engine.tick() if 0 <= f.index < n]
    # A window knob turned mid-run may leave the last few frames unemitted: finish them.
    while len(frames) < n and frames and engine.tau < n + 40 + engine.latency_frames:
        frames += [f for f in engine.tick() if 0 <= f.index < n]
    audio = engine.program.read(0, n * HOP)
    return frames, np.asarray(audio, dtype=np.float32)


def generate_to_file(music: Sequence[str | Path], out: str | Path, seconds: float, switch_at: Sequence[float] = (),
                     mutes: Sequence[tuple[float, float]] = (), controls: Controls | None = None,
                     checkpoint: str | Path | None = None, bvh: str | Path | None = None, progress: bool = True) -> dict:
    """The ``discoforcing generate`` command as a function: writes OUT.npz (+ OUT.wav, + BVH)."""
    import soundfile as sf

    from core.audio.clock import VirtualClock
    from core.audio.sources import FileSource
    from core.motion.io import motion_from_frames, save_motion

    out = Path(out)
    sources = [FileSource(p) for p in music]
    events = schedule_events(len(sources), switch_at, mutes)
    engine = Engine.from_checkpoint(checkpoint, clock=VirtualClock(), controls=controls)
    frames, audio = generate(engine, sources, seconds, events, progress=progress)
    meta = {
        "checkpoint": str(checkpoint or "default"),
        "controls": dataclasses.asdict(engine.controls),
        "music": [str(p) for p in music],
        "events": [dataclasses.asdict(e) for e in events],
        "latency_frames": engine.latency_frames,
        "smoothing": {"enabled": engine.smoothing, **engine.smoother.config()},
        "seconds": seconds,
        "errors": engine.errors[-10:],
    }
    motion = motion_from_frames(frames, meta)
    wav = out.with_suffix(".wav")
    out.parent.mkdir(parents=True, exist_ok=True)
    sf.write(wav, audio, SR)
    motion.audio = wav.name
    silence = _silent_intervals(events, len(frames))
    if len(silence):
        motion.silence = silence
    save_motion(out, motion)
    if bvh is not None:
        from core.motion.bvh import write_bvh

        write_bvh(bvh, motion)
    return {"out": str(out), "frames": len(frames), "seconds": len(frames) / FPS, "audio": str(wav),
            "self_consistency_m": motion.meta["self_consistency_m"], "latency_frames": engine.latency_frames}


def _silent_intervals(events: Sequence[MusicEvent], n: int) -> np.ndarray:
    out, start = [], None
    for e in events:
        if e.kind == "mute" and start is None:
            start = e.frame
        elif e.kind == "unmute" and start is not None:
            out.append((start, min(e.frame, n)))
            start = None
    if start is not None:
        out.append((start, n))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)
