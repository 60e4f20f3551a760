"""The long session: one continuous stream over many minutes of switching tracks, measured per
block (drift, freezing, explosion, BAS, tick times): ``long_horizon``."""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np

from core.data.index import corpus_clips
from core.engine import Controls
from core.eval.engines import StreamFactory, check_controls, log, make_engine, resolve_bundle, tick_percentiles
from core.eval.tracks import load_track
from core.timebase import FPS


EXPLOSION_M = 1.5  # a joint farther than this from the pelvis: the body has come apart


def long_horizon(checkpoint, corpus_dir: str | Path, minutes: float = 30.0, block_minutes: float = 5.0,
                 switch_s: float = 40.0, controls: Controls = Controls(), seed: int = 0, split: str = "test",
                 return_joints: bool = False, stream_factory: StreamFactory | None = None,
                 verbose: bool = False) -> dict[str, Any]:
    """One continuous session of ``minutes``: the split's tracks in turn, each from its start for
    ``switch_s`` seconds (or its length), abrupt switches in between. Per block of
    ``block_minutes``: mean root height, joint speed mean/p95, foot skating, % frames within the
    body limits and within the joints' ranges of motion, travel from the start
    (``core.eval.streaming.drift_blocks``), floor penetration (share of frames with a
    joint > 2 cm under the floor, lowest joint), BAS against the played beats, the "frozen"
    share (frames with music whose mean joint speed is under 10% of block 1's median), the largest
    joint distance from the pelvis (``exploded`` above 1.5 m) and tick_ms p50/p99."""
    from core.audio.sources import ArraySource
    from core.eval.metrics import PROTOCOLS, clip_bas
    from core.eval.streaming import drift_blocks
    from core.motion.speed import mean_joint_speed

    if minutes <= 0 or block_minutes <= 0:
        raise ValueError(f"minutes and block_minutes must be positive, got {minutes}, {block_minutes}")
    bundle = resolve_bundle(checkpoint)
    if stream_factory is None:
        check_controls(bundle, controls)
    tracks = [load_track(c) for c in corpus_clips(corpus_dir, split)]
    n = int(round(minutes * 60 * FPS))
    seg_max = max(1, int(round(switch_s * FPS)))
    # playlist: (start frame, track, length)
    plan, t, i = [], 0, 0
    while t < n:
        tr = tracks[i % len(tracks)]
        L = min(seg_max, tr.audio_frames, n - t)
        if L <= 0:
            raise ValueError(f"track {tr.clip.id!r} has no audio")
        plan.append((t, i % len(tracks), L))
        t += L
        i += 1
    beats, playing = [], np.zeros(n, dtype=bool)
    for start, j, L in plan:
        tr = tracks[j]
        b = tr.beats[(tr.beats >= 0) & (tr.beats < L)]
        beats.append(b + start)
        playing[start:start + L] = ~tr.silent_mask(L)
    beats = np.concatenate(beats) if beats else np.zeros(0, np.int64)
    ctl = dataclasses.replace(controls, seed=int(seed))
    eng = stream_factory(bundle, ctl) if stream_factory is not None else make_engine(bundle, ctl)
    joints = np.zeros((n, 22, 3), np.float32)
    rotations = np.zeros((n, 22, 3, 3), np.float32)
    tick_ms = np.full(n, np.nan)
    got = np.zeros(n, dtype=bool)
    pending = list(plan)
    t0 = time.perf_counter()
    tau = 0
    limit = n + eng.latency_frames + 40
    while not got.all() and tau < limit:
        if pending and pending[0][0] <= tau:
            _, j, _ = pending.pop(0)
            eng.program.set_source(ArraySource(tracks[j].audio, name=tracks[j].clip.id))
        elif tau == n:
            from core.audio.sources import SilenceSource

            eng.program.set_source(SilenceSource())
        for f in eng.tick():
            if 0 <= f.index < n:
                joints[f.index] = f.joints
                rotations[f.index] = f.rotations
                tick_ms[f.index] = f.tick_ms
                got[f.index] = True
        tau += 1
        if verbose and tau % (60 * FPS) == 0:
            log(True, f"long horizon: {tau / FPS / 60:.0f}/{minutes:g} min of music, "
                       f"{time.perf_counter() - t0:.0f} s wall")
    if not got.all():
        raise RuntimeError(f"the stream emitted {int(got.sum())} of {n} frames")
    wall = time.perf_counter() - t0
    block_s = block_minutes * 60.0
    blocks = drift_blocks(joints, block_s=block_s, rotations=rotations)
    speed = mean_joint_speed(joints)
    nb = max(1, int(round(block_s * FPS)))
    p1 = speed[:nb][playing[:nb]]
    level1 = float(np.median(p1)) if p1.size else float(np.median(speed[:nb]))
    proto = PROTOCOLS["bailando"]
    lowest = joints[:, :, 1].min(axis=1)
    reach = np.linalg.norm(joints - joints[:, :1], axis=-1).max(axis=1)
    for bi, blk in enumerate(blocks):
        a, b = bi * nb, min(n, (bi + 1) * nb)
        play = playing[a:b]
        bb = beats[(beats >= a) & (beats < b)] - a
        try:
            blk["bas"] = clip_bas(joints[a:b].astype(np.float64), bb, proto)
        except ValueError:
            blk["bas"] = None
        blk["frozen_pct"] = float(100.0 * np.mean(speed[a:b][play] < 0.1 * level1)) if play.any() and level1 > 0 else None
        blk["music_pct"] = float(100.0 * play.mean())
        blk["floor_penetration_pct"] = float(100.0 * np.mean(lowest[a:b] < -0.02))
        blk["max_joint_from_root_m"] = float(reach[a:b].max())
        blk["exploded"] = bool(reach[a:b].max() > EXPLOSION_M or not np.isfinite(joints[a:b]).all())
        blk["block"] = bi + 1
        blk.update(tick_percentiles(tick_ms[a:b]))
    out: dict[str, Any] = {
        "minutes": minutes, "block_minutes": block_minutes, "switch_s": switch_s, "n_frames": n,
        "n_switches": len(plan) - 1, "tracks": [tracks[j].clip.id for _, j, _ in plan[: len(tracks)]],
        "controls": dataclasses.asdict(eng.controls), "seed": ctl.seed, "latency_frames": int(eng.latency_frames),
        "block1_speed_level": level1, "blocks": blocks, **tick_percentiles(tick_ms), "wall_s": wall,
        "rtf": float(np.nanmedian(tick_ms)) / (1000.0 / FPS), "n_errors": len(eng.errors),
        "errors": list(eng.errors[-5:]),
        "speed_per_s": np.round(speed[: len(speed) // FPS * FPS].reshape(-1, FPS).mean(1), 4).tolist(),
    }
    if return_joints:
        out["joints"] = joints
    return out
