"""Benchmarks of the streaming engine (the numbers behind the speed claims).

All timings are wall-clock medians/p99 of real ticks on the shipped checkpoint, on a
virtual clock (as fast as possible), so they measure compute, not waiting.
"""
from __future__ import annotations

import os
import platform
import time

import numpy as np
import torch

from core.engine import FPS, Controls, Engine


def _bench_music(seconds: float, seed: int = 0) -> np.ndarray:
    """A synthesized track with tempo and style changes, long enough for ``seconds``."""
    from core.data.synth import synthesize_track

    track = synthesize_track(seed, seconds + 2)
    return np.asarray(track.audio, dtype=np.float32)


def _pcts(x, name: str) -> dict[str, float]:
    x = np.asarray(x, dtype=np.float64)
    return {f"{name}_p50": float(np.median(x)), f"{name}_p99": float(np.percentile(x, 99))}


def bench_engine(seconds: float = 60.0, checkpoint=None, controls: Controls | None = None,
                 long_minutes: float = 0.0, batches: tuple[int, ...] = (1, 4, 16), threads: int | None = None) -> dict:
    """Per-tick cost of the engine split into music, sampler and decode; optional long-stream
    drift of the tick cost and batched concurrent streams."""
    from core.audio.clock import VirtualClock
    from core.audio.sources import ArraySource

    if threads:
        torch.set_num_threads(threads)
    total_s = max(seconds, long_minutes * 60.0)
    audio = _bench_music(total_s)
    # no controls: the checkpoint's own streaming defaults (what the studio starts with)
    engine = Engine.from_checkpoint(checkpoint, clock=VirtualClock(), controls=controls)
    engine.program.set_source(ArraySource(audio, name="bench"))
    n = int(total_s * FPS)
    warm = min(60, n // 10)
    tick, music, samp, dec = [], [], [], []
    for i in range(n + warm):
        fs = engine.tick()
        if i >= warm and fs:
            f = fs[-1]
            tick.append(f.tick_ms)
            music.append(f.timings["music_ms"])
            samp.append(f.timings["sampler_ms"])
            dec.append(f.timings["decode_ms"])
    first = tick[: int(seconds * FPS)]
    out: dict = {
        **_pcts(first, "tick_ms"),
        "rtf": float(np.median(first)) / (1000.0 / FPS),
        # both guidance branches, batched in one forward
        "nfe_per_tick": 2.0 * engine.controls.steps,
        "forward_passes_per_tick": float(engine.controls.steps),
        "music_ms_p50": float(np.median(music[: len(first)])),
        "sampler_ms_p50": float(np.median(samp[: len(first)])),
        "decode_ms_p50": float(np.median(dec[: len(first)])),
        "seconds": seconds,
        "window": engine.controls.window,
        "sampler": engine.controls.sampler,
        "encoder": engine.controls.encoder,
        "latency_frames": engine.latency_frames,
        "threads": torch.get_num_threads(),
        "device": "cpu",
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "errors": len(engine.errors),
    }
    if long_minutes > 1:
        one = np.asarray(tick[int(60 * FPS) - 1800: int(60 * FPS)])
        last = np.asarray(tick[-1800:])
        out["tick_ms_p50_at_1min"] = float(np.median(one))
        out["tick_ms_p50_at_end"] = float(np.median(last))
        out["long_minutes"] = long_minutes
        out["tick_growth"] = float(np.median(last) / np.median(one) - 1.0)
    if batches:
        out["batched"] = bench_batched(engine, batches)
    return out


def bench_batched(engine: Engine, batches=(1, 4, 16), ticks: int = 150) -> dict:
    """Sampler cost per tick for B concurrent streams batched in one forward pass."""
    from core.sampling.fifo import StreamingSampler

    den = engine.sampler.model
    res = {}
    for B in batches:
        s = StreamingSampler(den, engine.sampler.dz, engine.sampler.dc, engine.max_tokens, engine.sampler.params, batch=B, seed=0)
        c = torch.zeros(B, engine.sampler.dc)
        ts = []
        for i in range(ticks):
            t0 = time.perf_counter()
            s.step(c)
            ts.append((time.perf_counter() - t0) * 1e3)
        med = float(np.median(ts[20:]))
        res[str(B)] = {"sampler_ms_p50": med, "per_stream_ms": med / B}
    return res
