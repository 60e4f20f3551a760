"""Where the beat is lost: the denoiser continuing real motion from each noise level.

A diagnostic for the low BAS (docs/experiments/bas.md). Per test clip, the clip's own VAE
latents are cut into blocks of the denoiser's window; each block is noised to level k
(x^k = (1 - k) x0 + k eps, every token of the block alike), put behind the clip's real clean
history (the rest of the buffer), and integrated back to k = 0 with the conditional velocity
in ``round(k * steps_per_unit)`` Euler steps. The blocks are decoded as one motion and scored
against the clip's beats: ``hit_depth`` (the speed folded on the beat) and
``metrics.stop_timing_summary`` (per beat interval, how deep the speed's minimum is and
whether it lies on the beat). Level 0 is the VAE's reconstruction; level 1 is the model
generating each block from pure noise, with real history (teacher-forced, chunked).

It tells three causes apart: the decoder (level 0 already shallow), the solver (the level-1
numbers change with ``steps_per_unit``), and the network's continuation (they grow with k at
any step count). Per-interval depth near the ground truth's with a low ``stop_on_beat``
means the body stops, but off the beat.

``stop_after_silence`` asks the same of the mute stop: at each silence of the corpus's own
tracks, how soon the body comes to rest, four ways: the corpus dancer, the VAE's
reconstruction, the FIFO stream continuing the clip's real history up to the silence
(teacher-forced) and the free stream. The gap between the last two is exposure bias; the gap
between the reconstruction and the teacher-forced stream is the denoiser's own reaction.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from core.engine import Controls
from core.timebase import FPS


@torch.no_grad()
def decoded_joints(bundle, z: torch.Tensor) -> np.ndarray:
    """Sampler-space latents (T, Dz) -> joints (T, 22, 3) through the bundle's VAE decoder."""
    from core.motion.rep272 import decode_272

    f = bundle.decode_latent(z[None])[0].numpy().astype(np.float64)
    return decode_272(bundle.normalizer.denormalize(f))["joints"].astype(np.float64)


@torch.no_grad()
def noise_level_sweep(checkpoint, corpus_dir: str | Path, levels: Sequence[float] = (0.0, 0.3, 0.5, 0.7, 1.0),
                      split: str = "test", seconds: float = 20.0, max_clips: int = 6, encoder: str = "vqpae",
                      steps_per_unit: int = 20, seed: int = 0) -> dict[str, Any]:
    """Scores per noise level (see the module doc): ``{"levels": [{"k", "hit_depth", "bas",
    "stop_depth", "stop_on_beat", "stop_offset_sd"}, ...], "clips", "window", "history"}``."""
    from core.audio import make_encoder
    from core.eval import metrics as M
    from core.eval.energy import gt_latents
    from core.data.index import corpus_clips
    from core.eval.engines import resolve_bundle
    from core.eval.tracks import load_track

    ks = [float(k) for k in levels]
    if not ks or min(ks) < 0.0 or max(ks) > 1.0:
        raise ValueError(f"noise levels must lie in [0, 1], got {list(levels)}")
    if steps_per_unit < 1:
        raise ValueError(f"steps_per_unit must be >= 1, got {steps_per_unit}")
    b = resolve_bundle(checkpoint)
    if encoder not in b.denoisers:
        raise ValueError(f"the checkpoint has no df_{encoder} (it has {sorted(b.denoisers)})")
    den = b.denoisers[encoder].eval()
    enc = make_encoder(encoder, b.music_checkpoint_dir)
    W = int(den.cfg.window)  # the paper's l: tokens of one block
    Hn = int(den.cfg.max_tokens) - W  # T - l: clean history tokens before the block
    n_max = int(round(seconds * FPS))
    clips = []
    for c in corpus_clips(corpus_dir, split)[:max_clips]:
        tr = load_track(c)
        z = gt_latents(b, c)[:n_max]
        cm = torch.from_numpy(np.asarray(enc.encode_offline(tr.audio), np.float32))
        n = min(len(z), len(cm))
        if n >= Hn + W:
            clips.append((tr, z[:n], cm[:n]))
    if not clips:
        raise ValueError(f"{corpus_dir}: no {split} clip is longer than the buffer ({Hn + W} frames)")

    g = torch.Generator().manual_seed(int(seed))
    rows = []
    for k in ks:
        prof, n_prof, bas, offs, deps = np.zeros(10), 0, [], [], []
        for tr, z, cm in clips:
            out = z.clone()
            if k > 0:
                steps = max(1, int(round(k * steps_per_unit)))
                for s in range(Hn, len(z) - W + 1, W):
                    x = z[s - Hn: s + W].clone()  # real clean history, then the block
                    eps = torch.randn(W, z.shape[1], generator=g)
                    x[Hn:] = (1.0 - k) * z[s: s + W] + k * eps
                    kk = torch.zeros(Hn + W)
                    kk[Hn:] = k
                    for _ in range(steps):
                        v = den.velocity(x[None], kk[None], cm[s - Hn: s + W][None])[0]
                        x[Hn:] -= v[Hn:] * (k / steps)
                        kk[Hn:] -= k / steps
                    out[s: s + W] = x[Hn:]
            j = decoded_joints(b, out)
            beats = tr.beats[(tr.beats >= 0) & (tr.beats < len(j))]
            p, c = M.beat_speed_profile(j, beats)
            prof, n_prof = prof + p, n_prof + c
            o, d = M.beat_stop_timing(j, beats)
            offs.append(o)
            deps.append(d)
            try:
                bas.append(M.clip_bas(j, beats, M.PROTOCOLS["bailando"]))
            except ValueError:
                pass
        rows.append({"k": k, "hit_depth": M.hit_depth(prof / n_prof) if n_prof else None,
                     "bas": float(np.mean(bas)) if bas else None,
                     **M.stop_timing_summary(np.concatenate(offs), np.concatenate(deps))})
    return {"levels": rows, "clips": len(clips), "window": W, "history": Hn, "steps_per_unit": int(steps_per_unit),
            "seconds": float(seconds), "encoder": encoder}


STOP_MODES = ("gt", "vae", "teacher_forced", "free")


def stop_after_silence(checkpoint, corpus_dir: str | Path, split: str | Sequence[str] = ("test", "val"),
                       controls: Controls | None = None, min_silence_s: float = 1.5, min_music_s: float = 3.0,
                       history_s: float = 6.0, after_s: float = 2.0, max_events: int | None = None) -> dict[str, Any]:
    """Seconds until the body rests after each silence of ``split``'s tracks (see the module doc).

    Silences of at least ``min_silence_s`` with ``min_music_s`` of music before them (and no
    other silence there) are used. Each stream plays the clip's audio from ``history_s`` before
    the silence to ``after_s`` into it (or its end); "teacher_forced" overwrites every clean
    buffer token before the silence with the clip's own latents. The stop is
    ``core.eval.streaming.reaction_time``: speed below 10 % of the median over the 1.5 s before
    the silence, held 0.25 s, each curve against its own level (None: not within the part).
    Returns per-event values, ``within_1s`` (count per mode) and ``median_s`` (None counts as
    never, so a median that is None means more than half never stopped)."""
    from core.eval.energy import _stream, gt_latents
    from core.audio import HOP
    from core.data.index import corpus_clips
    from core.eval.engines import check_controls, resolve_bundle
    from core.eval.tracks import load_track
    from core.eval.streaming import reaction_time
    from core.motion.speed import mean_joint_speed
    from core.engine import default_controls

    if min_silence_s <= 0 or min_music_s < 1.5 or history_s < min_music_s or after_s <= 0:
        raise ValueError(f"need min_silence_s > 0, min_music_s >= 1.5 (the level's window) and history_s >= "
                         f"min_music_s, after_s > 0; got {min_silence_s}, {min_music_s}, {history_s}, {after_s}")
    b = resolve_bundle(checkpoint)
    ctl = controls if controls is not None else default_controls(b)
    check_controls(b, ctl)
    pre, need, music, lvl_n = (int(round(x * FPS)) for x in (history_s, min_silence_s, min_music_s, 1.5))
    events = []
    for clip in corpus_clips(corpus_dir, split):
        tr = load_track(clip)
        T = min(len(tr.joints), len(tr.audio) // HOP)
        for s0, s1 in tr.silence:
            s0, s1 = int(s0), int(min(s1, T))
            quiet_before = any(q0 < s0 and q1 > s0 - music for q0, q1 in tr.silence)
            if s1 - s0 < need or s0 < music or quiet_before:
                continue
            events.append((clip, tr, s0, min(s1, s0 + int(round(after_s * FPS)))))
    if max_events is not None:
        events = events[:max_events]
    if not events:
        raise ValueError(f"{corpus_dir}: no silence of >= {min_silence_s} s after >= {min_music_s} s of music "
                         f"in split {split}")

    def stop(speed: np.ndarray, e: int) -> float | None:
        level = float(np.median(speed[max(0, e - lvl_n):e]))
        if not level > 0:
            return None
        f = reaction_time(speed, e, "stop", level=level)
        return None if f is None else f / FPS

    rows, per_clip = [], {}
    for clip, tr, s0, end in events:
        start = max(0, s0 - pre)
        n, e = end - start, s0 - start
        if clip.id not in per_clip:  # a clip's latents and their decoding, once (the decoder is causal)
            z = gt_latents(b, clip)
            per_clip[clip.id] = (z, decoded_joints(b, z))
        z, vae_joints = per_clip[clip.id]
        audio = tr.audio[start * HOP:end * HOP]
        row: dict[str, Any] = {"clip": clip.id, "silence_frame": s0}
        row["gt"] = stop(mean_joint_speed(np.asarray(tr.joints[start:end], np.float64)), e)
        row["vae"] = stop(mean_joint_speed(vae_joints[start:end]), e)
        row["teacher_forced"] = stop(_stream(b, audio, n, ctl, z[:s0], start)[0], e)
        row["free"] = stop(_stream(b, audio, n, ctl, None, 0)[0], e)
        rows.append(row)
    within = {m: sum(1 for r in rows if r[m] is not None and r[m] <= 1.0) for m in STOP_MODES}
    med = {}
    for m in STOP_MODES:
        v = float(np.median([np.inf if r[m] is None else r[m] for r in rows]))
        med[m] = v if np.isfinite(v) else None
    return {"events": rows, "n": len(rows), "within_1s": within, "median_s": med, "split": split,
            "controls": dataclasses.asdict(ctl)}
