"""Where the beat is lost: the denoiser continuing real motion from each noise level.

A diagnostic for the low BAS (README, "Why BAS is low"). Per test clip, the clip's own VAE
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
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from core.engine import FPS


@torch.no_grad()
def noise_level_sweep(checkpoint, corpus_dir: str | Path, levels: Sequence[float] = (0.0, 0.3, 0.5, 0.7, 1.0),
                      split: str = "test", seconds: float = 20.0, max_clips: int = 6, encoder: str = "vqpae",
                      steps_per_unit: int = 20, seed: int = 0) -> dict[str, Any]:
    """Scores per noise level (see the module doc): ``{"levels": [{"k", "hit_depth", "bas",
    "stop_depth", "stop_on_beat", "stop_offset_sd"}, ...], "clips", "window", "history"}``."""
    from core.audio import make_encoder
    from core.eval import metrics as M
    from core.eval.energy import gt_latents
    from core.eval.protocol import corpus_clips, load_track, resolve_bundle
    from core.motion.rep272 import decode_272

    ks = [float(k) for k in levels]
    if not ks or min(ks) < 0.0 or max(ks) > 1.0:
        raise ValueError(f"noise levels must lie in [0, 1], got {list(levels)}")
    if steps_per_unit < 1:
        raise ValueError(f"steps_per_unit must be >= 1, got {steps_per_unit}")
    b = resolve_bundle(checkpoint)
    if encoder not in b.denoisers:
        raise ValueError(f"the checkpoint has no df_{encoder} (it has {sorted(b.denoisers)})")
    den = b.denoisers[encoder].eval()
    if int(den.cfg.frames_per_token) != 1:
        raise ValueError("noise_level_sweep works with one token per frame only")
    enc = make_encoder(encoder, b.music_checkpoint_dir)
    W = int(den.cfg.window)
    Hn = int(den.cfg.max_tokens) - W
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

    def joints(z: torch.Tensor) -> np.ndarray:
        f = b.decode_latent(z[None])[0].numpy().astype(np.float64)
        return decode_272(b.normalizer.denormalize(f))["joints"].astype(np.float64)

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
            j = joints(out)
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
