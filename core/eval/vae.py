"""How well the motion VAE reconstructs held-out clips (the ceiling of everything generated).

Reconstruction goes through the same path the engine uses: normalized 272-D -> encoder mean
-> streaming causal decoder -> denormalize -> 272-D decoding (heading integration) -> joints.
"""
from __future__ import annotations

import numpy as np
import torch

from core.data.index import corpus_clips
from core.motion.io import load_motion
from core.motion.rep272 import SL_POS, decode_272


def vae_reconstruction(checkpoint_dir, corpus_dir, split: str = "test", max_clips: int | None = None) -> dict:
    """Mean joint position error (world, and root-relative), and mean joint acceleration of the
    reconstruction relative to the ground truth's (1.0 = no added jitter or smoothing)."""
    from core.model.bundle import load_bundle

    b = load_bundle(checkpoint_dir)
    clips = corpus_clips(corpus_dir, split, require_audio=False)[:max_clips]
    err_w, err_l, err_fk, acc_gt, acc_rec, acc_fk, frames = [], [], [], [], [], [], 0
    for c in clips:
        m = load_motion(c.motion)
        feats = m.features.astype(np.float64)
        x = torch.from_numpy(b.normalizer.normalize(feats)).float()[None]
        with torch.no_grad():
            mu, _ = b.vae.encode(x)
            state = b.vae.init_decode_state(1)
            rec = []
            for t in range(mu.shape[1]):
                y, state = b.vae.decode_step(mu[:, t], state)
                rec.append(y[0])
            rec = torch.stack(rec).numpy()
        rec_f = b.normalizer.denormalize(rec.astype(np.float64))
        j_gt = decode_272(feats)["joints"].astype(np.float64)
        j_rec = decode_272(rec_f)["joints"].astype(np.float64)
        err_w.append(np.linalg.norm(j_rec - j_gt, axis=-1).mean())
        d = decode_272(rec_f, m.offsets)
        j_fk = d["joints_fk"].astype(np.float64)
        err_fk.append(np.linalg.norm(j_fk - j_gt, axis=-1).mean())
        acc_fk.append(np.linalg.norm(np.diff(j_fk, 2, axis=0), axis=-1).mean())
        T = len(feats)
        loc_gt = feats[:, SL_POS].reshape(T, -1, 3)
        loc_rec = rec_f[:, SL_POS].reshape(T, -1, 3)
        err_l.append(np.linalg.norm(loc_rec - loc_gt, axis=-1).mean())
        acc_gt.append(np.linalg.norm(np.diff(j_gt, 2, axis=0), axis=-1).mean())
        acc_rec.append(np.linalg.norm(np.diff(j_rec, 2, axis=0), axis=-1).mean())
        frames += T
    return {
        "split": split, "clips": len(clips), "frames": frames,
        "joint_error_m": float(np.mean(err_w)),
        "local_joint_error_m": float(np.mean(err_l)),
        "accel_ratio": float(np.mean(acc_rec) / np.mean(acc_gt)),
        # What the avatar shows: FK of the decoded rotations and root.
        "fk_joint_error_m": float(np.mean(err_fk)),
        "fk_accel_ratio": float(np.mean(acc_fk) / np.mean(acc_gt)),
        "accel_gt_m_per_frame2": float(np.mean(acc_gt)),
    }
