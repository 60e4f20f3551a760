"""Dance metrics as the papers compute them: FID_k / FID_g and diversity (Bailando), beat
alignment score BAS (Bailando), foot skating ratio FSR (Lodge) and physical foot contact PFC
(EDGE). Inputs are world joint positions ``(T, J, 3)``, y up, metres, SMPL joint order, 30 fps.

Protocols (``PROTOCOLS``), applied to each clip before its kinetic / manual features:

- ``bailando`` (Bailando ``utils/metrics_new.py: calc_and_save_feats``): the first 1200 frames;
  every joint minus the FIRST frame's root (the root trajectory stays in); features of all J
  joints (72-D kinetic for 24, 66-D for 22).
- ``lodge`` (Lodge ``metric/metrics_finedance.py``, FineDance): the first 1024 frames; the first
  22 joints only; every joint minus the first frame's root, and then joints 1..21 minus the
  CURRENT frame's root (joint 0 keeps the trajectory, the others are body-local, unrotated).
  The manual features see the same root-relative array, so their "root"-based tests and
  ``y_min`` mix the trajectory with body-local joints — reproduced as is.
  BAS: Lodge tracks music beats on the whole wav without cutting them to the motion's length
  (its ``librosa.load(...)[:length]`` slices the (audio, sr) tuple, not the audio), where
  Bailando keeps only beats before frame T-1. FSR and PFC are the same in both protocols.

Feature statistics (``quantized_metrics``): pred and GT features are both z-scored with the GT's
mean and (population, ddof=0) std + 1e-10; FID uses ``np.cov`` (ddof=1) and ``scipy.linalg.sqrtm``;
diversity is the mean Euclidean distance over all pairs.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg
from scipy.ndimage import gaussian_filter
from scipy.signal import argrelextrema

from core.eval.features import kinetic_features, manual_features
from core.timebase import FPS

L_ANKLE, R_ANKLE, L_TOE, R_TOE = 7, 8, 10, 11  # SMPL "foot" = toe


@dataclass(frozen=True)
class Protocol:
    name: str
    max_frames: int  # features use clip[:max_frames]
    joints: int | None  # fixed joint count, or None: all joints the clips share (22 or 24)
    body_local: bool  # joints 1.. relative to the current root (Lodge)
    truncate_music_beats: bool  # keep only music beats < T-1 (Bailando's get_mb(key, length))


PROTOCOLS = {
    "bailando": Protocol("bailando", max_frames=1200, joints=None, body_local=False, truncate_music_beats=True),
    "lodge": Protocol("lodge", max_frames=1024, joints=22, body_local=True, truncate_music_beats=False),
}


def get_protocol(name: str) -> Protocol:
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise ValueError(f"unknown protocol {name!r}; choose one of {sorted(PROTOCOLS)}") from None


def common_joint_count(clips: list[np.ndarray], protocol: Protocol) -> int:
    """Joint count used for every clip: the protocol's, else 24 when all clips have 24, else 22
    (24-joint clips are cut to the first 22, which are the same SMPL joints)."""
    if protocol.joints is not None:
        return protocol.joints
    return 24 if all(c.shape[1] == 24 for c in clips) else 22


def prepare_positions(joints: np.ndarray, protocol: Protocol, n_joints: int) -> np.ndarray:
    """Cut, root-relative positions that the protocol extracts features from."""
    p = np.asarray(joints, dtype=np.float64)[: protocol.max_frames, :n_joints].copy()
    p = p - p[:1, :1, :]  # minus the first frame's root, every joint (both papers)
    if protocol.body_local:
        p[:, 1:] = p[:, 1:] - p[:, :1]
    return p


def clip_features(joints: np.ndarray, protocol: Protocol, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """(kinetic, manual) features of one clip under ``protocol``."""
    p = prepare_positions(joints, protocol, n_joints)
    return kinetic_features(p), manual_features(p)


# ------------------------------------------------------------------------------ FID / diversity
def normalize_by_gt(gt: np.ndarray, pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both z-scored with the GT's mean and population std (+1e-10), as Bailando's ``normalize``.
    A GT column with zero spread maps to 0 (for pred: (x - mean) * 1e10 — as the reference)."""
    gt = np.asarray(gt, dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64)
    mean = gt.mean(axis=0)
    std = gt.std(axis=0)
    return (gt - mean) / (std + 1e-10), (pred - mean) / (std + 1e-10)


def frechet_distance(feats_a: np.ndarray, feats_b: np.ndarray) -> float:
    """‖μa − μb‖² + tr(Σa + Σb − 2 (Σa Σb)^½) with sample covariances (ddof=1).

    As the reference ``calc_fid``: ``scipy.linalg.sqrtm`` of the product; if that is not finite,
    1e-5 is added to both diagonals and it is retried. QUIRK: the reference drops the imaginary
    part only when it is large (its ``.real`` sits inside the "not close to 0" branch), so it can
    return a complex number with a tiny imaginary part; we return the real part, which is the
    same real value.
    """
    a = np.asarray(feats_a, dtype=np.float64)
    b = np.asarray(feats_b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"feature arrays must be (N, D) with the same D, got {a.shape} and {b.shape}")
    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"FID needs at least two clips on each side (got {len(a)} and {len(b)})")
    mu1, mu2 = a.mean(axis=0), b.mean(axis=0)
    s1 = np.atleast_2d(np.cov(a, rowvar=False))
    s2 = np.atleast_2d(np.cov(b, rowvar=False))
    diff = mu1 - mu2
    covmean = _sqrtm(s1 @ s2)
    if not np.all(np.isfinite(covmean)):
        off = np.eye(s1.shape[0]) * 1e-5
        covmean = _sqrtm((s1 + off) @ (s2 + off))
    return float(np.real(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean)))


def _sqrtm(m: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # singular-matrix warnings: the result is checked instead
        out = linalg.sqrtm(m)
    return out[0] if isinstance(out, tuple) else out


def average_pairwise_distance(feats: np.ndarray) -> float:
    """Mean Euclidean distance over all unordered pairs (Bailando ``calculate_avg_distance``)."""
    f = np.asarray(feats, dtype=np.float64)
    n = len(f)
    if n < 2:
        raise ValueError(f"diversity needs at least two clips, got {n}")
    d = np.linalg.norm(f[:, None, :] - f[None, :, :], axis=-1)
    iu = np.triu_indices(n, k=1)
    return float(d[iu].sum() / ((n * n - n) / 2))


def quantized_metrics(pred_k, pred_m, gt_k, gt_m) -> dict[str, float]:
    """FID and diversity of kinetic ("k") and manual/geometric ("g") features, Bailando style.
    Raises ValueError when a side has fewer than two clips."""
    gk, pk = normalize_by_gt(gt_k, pred_k)
    gm, pm = normalize_by_gt(gt_m, pred_m)
    return {
        "fid_k": frechet_distance(pk, gk),
        "fid_g": frechet_distance(pm, gm),
        "div_k": average_pairwise_distance(pk),
        "div_g": average_pairwise_distance(pm),
        "div_k_gt": average_pairwise_distance(gk),
        "div_g_gt": average_pairwise_distance(gm),
    }


# ------------------------------------------------------------------------------ beat alignment
def _mean_joint_step(p: np.ndarray) -> np.ndarray:
    """``mean_j |p[t+1] - p[t]|`` (T-1,), metres per frame: the speed curve of BAS's motion beats."""
    return np.mean(np.sqrt(np.sum((p[1:] - p[:-1]) ** 2, axis=2)), axis=1)


def motion_beats(joints: np.ndarray, sigma: float = 5.0) -> tuple[np.ndarray, int]:
    """Motion beats as Bailando ``calc_db``: the strict local minima (``argrelextrema(np.less)``,
    never the end points) of the mean joint speed ``mean_j |p[t+1] - p[t]|`` (metres per frame)
    after ``gaussian_filter(sigma=5)`` (mode "reflect", truncate 4σ). Returns the beat indices and
    the curve's length T-1.

    QUIRK: index t stands for the step t → t+1 and is compared with music frame indices as is
    (no half-frame or one-frame shift)."""
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim != 3 or p.shape[0] < 2:
        raise ValueError(f"motion beats need (T>=2, J, 3) joints, got {p.shape}")
    vel = _mean_joint_step(p)
    vel = gaussian_filter(vel, sigma)
    return argrelextrema(vel, np.less)[0], len(vel)


def beat_align_score(music_beats: np.ndarray, motion_beats_: np.ndarray, sigma: float = 3.0) -> float:
    """Bailando BA: mean over MUSIC beats of exp(−min_m (m − b)² / (2σ²)), σ = 3 frames
    (``/ 2 / 9``). σ is in frames, so at 30 fps it is 0.1 s. Raises ValueError without beats."""
    mb = np.asarray(music_beats, dtype=np.float64).reshape(-1)
    db = np.asarray(motion_beats_, dtype=np.float64).reshape(-1)
    if mb.size == 0:
        raise ValueError("no music beats")
    if db.size == 0:
        raise ValueError("no motion beats (the speed curve has no strict local minimum)")
    d2 = np.min((db[None, :] - mb[:, None]) ** 2, axis=1)
    return float(np.mean(np.exp(-d2 / 2.0 / sigma**2)))


def clip_bas(joints: np.ndarray, music_beats: np.ndarray, protocol: Protocol) -> float:
    """BAS of one clip under ``protocol`` (Bailando drops music beats at or after T-1)."""
    db, length = motion_beats(joints)
    mb = np.asarray(music_beats).reshape(-1)
    if protocol.truncate_music_beats:
        mb = mb[(mb >= 0) & (mb < length)]
    if mb.size == 0:
        raise ValueError(f"no music beats inside the clip's {length + 1} frames")
    return beat_align_score(mb, db)


def _beat_segments(joints: np.ndarray, music_beats: np.ndarray, what: str) -> list[np.ndarray]:
    """The speed curve ``mean_j |p[t+1] - p[t]|`` cut at consecutive music beats: one piece per
    interval of at least 5 frames (shorter ones say nothing about where in the beat it stops)."""
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim != 3 or p.shape[0] < 2:
        raise ValueError(f"{what} needs (T>=2, J, 3) joints, got {p.shape}")
    vel = _mean_joint_step(p)
    b = np.asarray(music_beats, dtype=np.int64).reshape(-1)
    b = np.unique(b[(b >= 0) & (b <= len(vel))])
    return [vel[a:e] for a, e in zip(b[:-1], b[1:]) if e - a >= 5]


def beat_speed_profile(joints: np.ndarray, music_beats: np.ndarray, bins: int = 10) -> tuple[np.ndarray, int]:
    """Mean joint speed folded on the beat: for every interval between consecutive music beats
    (at least 5 frames long), the speed curve ``mean_j |p[t+1] - p[t]|`` resampled to ``bins``
    phases in [0, 1) and divided by the interval's own mean. Returns the sum of those profiles
    (bins,) and their count, so several clips pool by adding both.

    Not a paper metric: it says why BAS is what it is. A dancer who hits the beat nearly stops
    on it (profile near 0 at phase 0); BAS's motion beats are minima of the speed smoothed with
    sigma = 5 frames, which leaves a shallow dip at a fast tempo without a minimum at all."""
    total, n = np.zeros(bins), 0
    grid = np.arange(bins) / bins
    for seg in _beat_segments(joints, music_beats, "a beat speed profile"):
        if seg.mean() <= 0:
            continue
        total += np.interp(grid, np.arange(len(seg)) / len(seg), seg) / seg.mean()
        n += 1
    return total, n


def hit_depth(profile: np.ndarray) -> float:
    """Min over max of a beat speed profile: ~0.1 for the corpus's dancers, 1 for no beat at all."""
    pr = np.asarray(profile, dtype=np.float64)
    return float(pr.min() / pr.max()) if pr.size and pr.max() > 0 else 1.0


def beat_stop_timing(joints: np.ndarray, music_beats: np.ndarray, min_speed: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
    """Where and how deeply the body stops in each interval between consecutive music beats
    (at least 5 frames long, peak speed above ``min_speed`` m/frame): the offset of the speed
    minimum from the nearer beat, in beats (-0.5 .. 0.5, negative = before the beat), and the
    interval's own min over max. Returns (offsets, depths), one entry per interval, so clips
    pool by concatenation.

    Not a paper metric: it splits ``hit_depth`` into "does it stop" (the depth, unfolded) and
    "when" (the offset). A shallow folded profile with deep per-interval stops means the stops
    are there but off the beat."""
    offsets, depths = [], []
    for seg in _beat_segments(joints, music_beats, "beat stop timing"):
        if seg.max() <= min_speed:
            continue
        ph = seg.argmin() / len(seg)
        offsets.append(ph if ph < 0.5 else ph - 1.0)
        depths.append(seg.min() / seg.max())
    return np.asarray(offsets), np.asarray(depths)


def stop_timing_summary(offsets: np.ndarray, depths: np.ndarray, on_beat: float = 0.1) -> dict[str, float | None]:
    """``beat_stop_timing`` pooled: ``stop_depth`` (median per-interval min over max),
    ``stop_on_beat`` (share of intervals whose minimum lies within ``on_beat`` beats of a beat)
    and ``stop_offset_sd`` (beats)."""
    o, d = np.asarray(offsets, np.float64), np.asarray(depths, np.float64)
    if o.size == 0:
        return {"stop_depth": None, "stop_on_beat": None, "stop_offset_sd": None}
    return {"stop_depth": float(np.median(d)), "stop_on_beat": float(np.mean(np.abs(o) <= on_beat)),
            "stop_offset_sd": float(np.std(o))}


# ------------------------------------------------------------------------------ foot metrics
def foot_skating_ratio(joints: np.ndarray, ground_height: float = 0.0) -> tuple[float | None, float | None]:
    """Lodge FSR of one clip: per foot, the share of its contact frames in which it slides.

    As Lodge ``metric/foot_skating.py``: the clip is first shifted vertically so that the first
    frame's toes are on the ground (their mean height if within 2 cm of each other, else the lower
    one). A foot is in contact in frame t when its ankle is at most 8 cm and its toe at most 5 cm
    above the ground; it slides when, for the ankle or the toe, |mean(v_x, v_z)| > 0.01 m per
    frame, v being the forward difference p[t+1] − p[t] (0 in the last frame).
    QUIRK: the horizontal speed is the absolute value of the MEAN of the signed x and z velocity
    components, not their norm (v_x = −v_z reads as no slide); thresholds are per frame (30 fps).
    Returns (left, right); a foot with no contact frame gives None (the reference divides 0/0).
    """
    p = np.asarray(joints, dtype=np.float64)
    l_toe_h, r_toe_h = p[0, L_TOE, 1], p[0, R_TOE, 1]
    height = (l_toe_h + r_toe_h) / 2 if abs(l_toe_h - r_toe_h) < 0.02 else min(l_toe_h, r_toe_h)
    y = p[..., 1] - (height - ground_height)
    vel = np.zeros_like(p[:, [L_ANKLE, R_ANKLE, L_TOE, R_TOE]])
    vel[:-1] = p[1:, [L_ANKLE, R_ANKLE, L_TOE, R_TOE]] - p[:-1, [L_ANKLE, R_ANKLE, L_TOE, R_TOE]]
    tangent = np.abs(np.mean(vel[..., [0, 2]], axis=-1)) > 0.01  # (T, 4)
    out: list[float | None] = []
    for ankle, toe, cols in ((L_ANKLE, L_TOE, [0, 2]), (R_ANKLE, R_TOE, [1, 3])):
        contact = (y[:, ankle] <= ground_height + 0.08) & (y[:, toe] <= ground_height + 0.05)
        n_contact = int(contact.sum())
        if n_contact == 0:
            out.append(None)
            continue
        slide = np.any(tangent[:, cols], axis=1) & contact
        out.append(float(slide.sum() / n_contact))
    return out[0], out[1]


def physical_foot_contact(joints: np.ndarray) -> float:
    """EDGE PFC of one clip (before EDGE's ×10000 of the mean over clips), y up.

    mean_t [ min(v_lankle, v_ltoe) · min(v_rankle, v_rtoe) · a_root(t) / max a_root ], t over the
    T-2 second differences. v are horizontal (x, z) foot speeds in metres per frame, taken as
    |p[t+2] − p[t+1]| (QUIRK: not divided by DT, and one frame later than the root velocity, so
    that they line up with the root acceleration a_root(t), which belongs to frames t..t+2);
    a_root is the norm of the root's second difference / DT² with its vertical component clamped
    at ≥ 0 (only upward acceleration counts). DT = 1/30 s cancels in the max-normalisation.
    A clip whose root never accelerates (max a_root = 0) gives 0/0 in EDGE; it scores 0 here and
    ``evaluate_dirs`` reports it.
    """
    p = np.asarray(joints, dtype=np.float64)
    if p.shape[0] < 3:
        raise ValueError(f"PFC needs at least 3 frames, got {p.shape[0]}")
    dt = 1.0 / FPS
    root_v = (p[1:, 0] - p[:-1, 0]) / dt
    root_a = (root_v[1:] - root_v[:-1]) / dt
    root_a[:, 1] = np.maximum(root_a[:, 1], 0.0)
    root_a = np.linalg.norm(root_a, axis=-1)
    scale = root_a.max()
    if not scale > 0:
        return 0.0
    root_a = root_a / scale
    feet = p[:, [L_ANKLE, L_TOE, R_ANKLE, R_TOE]][..., [0, 2]]
    foot_v = np.linalg.norm(feet[2:] - feet[1:-1], axis=-1)  # (T-2, 4)
    left = np.minimum(foot_v[:, 0], foot_v[:, 1])
    right = np.minimum(foot_v[:, 2], foot_v[:, 3])
    return float(np.mean(left * right * root_a))


PFC_SCALE = 10000.0
