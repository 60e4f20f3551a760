"""Dancing energy over stream time: free-running, teacher-forced history, and the ground truth.

A diagnostic for the calm-dancing problem (the model dances at a fraction of the corpus's
speed after the first seconds of a track). Per test clip the live engine streams the clip's
own music from ``offset_s`` on, twice per seed:

- **free**: as in the studio, the history is the model's own output;
- **teacher-forced**: before every tick, the clean tokens of the sampler's buffer (the history)
  are overwritten with the VAE latents of the clip's ground-truth motion at the same frames,
  so each emitted token is the model's continuation of real history.

Mean joint speed (m/s, ``core.motion.speed.mean_joint_speed``) per block of ``block_s``
seconds, for both and for the ground truth. If teacher-forced matches the ground truth while
free-running falls behind, the energy is lost by feeding the model its own history (exposure
bias), not by the music conditioning or the decoder. Teacher-forced speed also counts any
disagreement between consecutive emitted tokens (each continues real history, not the one
before it), so well above the ground truth means jitter, not energy.

The same blocks also describe the emitted latents against the clip's own (``latent_spread``:
the per-dimension standard deviation over the block, averaged over dimensions, as a share of
the ground truth latents'; ``latent_roughness``: mean |second difference| over mean |first
difference| of the latent sequence, about 0.35-0.65 for the corpus's smooth latents and 1.73
for independent noise per frame). A spread that shrinks block after block is the stream
collapsing towards the mean latent; a roughness near white noise's is per-token jitter that
the decoder and the smoothing filter have to hide.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from core.audio import HOP
from core.engine import Controls
from core.timebase import FPS


def gt_latents(bundle, clip) -> torch.Tensor:
    """The sampler-space (normalized) VAE latents of a corpus clip's motion, (T, Dz)."""
    from core.data.dataset import encode_latents
    from core.motion.io import load_motion

    with torch.no_grad():
        mu = torch.from_numpy(encode_latents(bundle.vae, [load_motion(clip.motion)], bundle.normalizer)[0])
    return ((mu - torch.as_tensor(bundle.latent_mean)) / torch.as_tensor(bundle.latent_std)).float()


def _stream(bundle, audio: np.ndarray, n: int, controls: Controls, latents: torch.Tensor | None,
            offset: int) -> tuple[np.ndarray, np.ndarray]:
    """(mean joint speed (n,), emitted normalized latents (n, Dz)) of one stream."""
    from core.audio.sources import ArraySource
    from core.eval.engines import make_engine
    from core.motion.speed import mean_joint_speed

    eng = make_engine(bundle, controls)
    eng.program.set_source(ArraySource(audio, name="clip"))
    frames = []
    while len(frames) < n:
        if latents is not None:
            eng.sampler.force_history(latents, offset)
        # Music frames 0..n-1 only: the start-up window's poses (negative index) would shift
        # every curve by the latency against the clip's own frames.
        frames.extend(f for f in eng.tick() if 0 <= f.index < n)
    joints = np.stack([f.joints for f in frames[:n]]).astype(np.float64)
    return mean_joint_speed(joints), np.stack([f.latent for f in frames[:n]]).astype(np.float64)


def _blocks(speed: np.ndarray, w: int) -> list[float]:
    return [float(speed[i:i + w].mean()) for i in range(0, len(speed) - w + 1, w)]


def latent_spread(z: np.ndarray) -> float:
    """Per-dimension standard deviation of a latent sequence (T, Dz) over time, averaged over
    dimensions."""
    return float(np.asarray(z, np.float64).std(0).mean())


def latent_roughness(z: np.ndarray) -> float:
    """Mean norm of the second difference over mean norm of the first difference of (T, Dz):
    ~1.73 (sqrt 3) for independent noise per frame, small for a smooth sequence; NaN for a
    constant one."""
    z = np.asarray(z, np.float64)
    d1 = np.linalg.norm(np.diff(z, axis=0), axis=-1).mean()
    d2 = np.linalg.norm(np.diff(z, 2, axis=0), axis=-1).mean()
    return float(d2 / d1) if d1 > 0 else float("nan")


def _latent_blocks(z: np.ndarray, w: int) -> tuple[list[float], list[float]]:
    starts = range(0, len(z) - w + 1, w)
    return [latent_spread(z[i:i + w]) for i in starts], [latent_roughness(z[i:i + w]) for i in starts]


def energy_profile(checkpoint, corpus_dir: str | Path, split: str = "test", seconds: float = 40.0,
                   block_s: float = 5.0, seeds: Sequence[int] = (0, 1), max_clips: int | None = 4,
                   offset_s: float = 0.0, controls: Controls = Controls(), verbose: bool = False) -> dict[str, Any]:
    """Mean joint speed per ``block_s`` block over the first ``seconds`` of each test clip's
    music (from ``offset_s``; cut to the clip), free-running and teacher-forced, against the
    ground truth. Returns the mean curves (block b averaged over the clips that reach it),
    per-clip curves, the late/GT ratios (blocks after the first 10 s) and, per block, the
    emitted latents' spread as a share of the clip's own (``latent_spread_over_gt``) and their
    roughness next to the clip's (``latent_roughness``)."""
    from core.data.index import corpus_clips
    from core.eval.engines import check_controls, resolve_bundle
    from core.eval.tracks import load_track
    from core.motion.speed import mean_joint_speed

    if block_s <= 0 or seconds < block_s:
        raise ValueError(f"need 0 < block_s <= seconds, got block_s={block_s}, seconds={seconds}")
    bundle = resolve_bundle(checkpoint)
    check_controls(bundle, controls)
    clips = corpus_clips(corpus_dir, split)[:max_clips]
    w = int(round(block_s * FPS))
    off = int(round(offset_s * FPS))
    per_clip, warns = [], []
    for c in clips:
        tr = load_track(c)
        z = gt_latents(bundle, c)
        T = min(len(z), len(tr.audio) // HOP, len(tr.joints))
        n = min(int(round(seconds * FPS)), T - off)
        if n < w:
            warns.append(f"clip {c.id}: {T / FPS:.1f} s is too short for offset {offset_s} s + one block; skipped")
            continue
        audio = tr.audio[off * HOP:(off + n) * HOP]
        gt = _blocks(mean_joint_speed(np.asarray(tr.joints[off:off + n], np.float64)), w)
        gt_spread, gt_rough = _latent_blocks(z[off:off + n].numpy(), w)
        runs: dict[str, list] = {"free": [], "teacher_forced": []}
        for seed in seeds:
            ctl = dataclasses.replace(controls, seed=int(seed))
            for name, lat in (("free", None), ("teacher_forced", z)):
                sp, zz = _stream(bundle, audio, n, ctl, lat, off)
                spread, rough = _latent_blocks(zz, w)
                # spread as a share of the clip's own in the same block (a still block: NaN)
                share = [a / g if g > 0 else float("nan") for a, g in zip(spread, gt_spread)]
                runs[name].append((_blocks(sp, w), share, rough))
        entry = {"clip": c.id, "gt": gt, "gt_latent_roughness": gt_rough}
        for name, rs in runs.items():
            entry[name] = np.mean([r[0] for r in rs], 0).tolist()
            entry[name + "_latent_spread"] = np.mean([r[1] for r in rs], 0).tolist()
            entry[name + "_latent_roughness"] = np.mean([r[2] for r in rs], 0).tolist()
        per_clip.append(entry)
        if verbose:
            print(f"energy: {c.id} gt {np.mean(gt):.3f} free {np.mean(entry['free']):.3f} "
                  f"forced {np.mean(entry['teacher_forced']):.3f} m/s", flush=True)
    if not per_clip:
        raise ValueError(f"no {split} clip is long enough for offset {offset_s} s and blocks of {block_s} s")
    nb = max(len(p["gt"]) for p in per_clip)  # block b: the mean over the clips that reach it
    n_per_block = [sum(len(p["gt"]) > b for p in per_clip) for b in range(nb)]
    keys = ("gt", "free", "teacher_forced", "free_latent_spread", "teacher_forced_latent_spread",
            "gt_latent_roughness", "free_latent_roughness", "teacher_forced_latent_roughness")
    curve = {k: np.array([np.nanmean([p[k][b] for p in per_clip if len(p[k]) > b]) for b in range(nb)])
             for k in keys}
    late = slice(min(int(np.ceil(10.0 / block_s)), nb - 1), nb)  # after the first 10 s (or the last block)

    def ratio(k: str) -> float:
        g = float(curve["gt"][late].mean())
        return float(curve[k][late].mean() / g) if g > 0 else float("nan")

    return {"seconds": seconds, "block_s": block_s, "offset_s": offset_s, "seeds": list(map(int, seeds)),
            "controls": dataclasses.asdict(controls), "clips": len(per_clip),
            "block_start_s": [i * block_s for i in range(nb)], "clips_per_block": n_per_block,
            "gt_mps": curve["gt"].round(4).tolist(), "free_mps": curve["free"].round(4).tolist(),
            "teacher_forced_mps": curve["teacher_forced"].round(4).tolist(),
            "free_late_over_gt": ratio("free"), "teacher_forced_late_over_gt": ratio("teacher_forced"),
            "latent_spread_over_gt": {k: curve[k + "_latent_spread"].round(3).tolist() for k in ("free", "teacher_forced")},
            "latent_roughness": {k: curve[k + "_latent_roughness"].round(3).tolist()
                                 for k in ("gt", "free", "teacher_forced")},
            "per_clip": per_clip, "warnings": warns}
