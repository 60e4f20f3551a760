"""Distances between two sets of feature vectors that stay sound at a hundred samples.

FID fits a Gaussian to each set; with ~100 windows of 66 kinetic features its covariance is
barely determined and the figure is biased upwards by an amount that depends on the sample size,
so two recipes measured on different numbers of windows cannot be compared by it. Two remedies,
both here:

- :func:`kid`: the kernel inception distance (Binkowski et al., 2018): the unbiased estimate of
  the squared MMD with the cubic polynomial kernel k(x, y) = (x.y / d + 1)^3. It is unbiased at any
  sample size (so it can be slightly negative for two sets from one distribution).
- :func:`bootstrap`: a percentile interval of any such statistic, resampling the *clips* of the
  measured set with replacement (windows of one clip are not independent samples).
"""
from __future__ import annotations

from typing import Callable

import numpy as np


def kid(pred: np.ndarray, ref: np.ndarray) -> float:
    """Unbiased squared MMD, cubic polynomial kernel, between rows of ``pred`` (n, d) and ``ref`` (m, d)."""
    x = np.asarray(pred, dtype=np.float64)
    y = np.asarray(ref, dtype=np.float64)
    n, m = len(x), len(y)
    if n < 2 or m < 2:
        raise ValueError(f"KID needs at least two samples on each side (got {n} and {m})")
    d = x.shape[1]
    kxx = (x @ x.T / d + 1.0) ** 3
    kyy = (y @ y.T / d + 1.0) ** 3
    kxy = (x @ y.T / d + 1.0) ** 3
    return float((kxx.sum() - np.trace(kxx)) / (n * (n - 1)) + (kyy.sum() - np.trace(kyy)) / (m * (m - 1))
                 - 2.0 * kxy.mean())


def bootstrap(stat: Callable[[np.ndarray], float | None], feats: np.ndarray, groups: np.ndarray,
              n_boot: int = 200, seed: int = 0, level: float = 0.9) -> dict[str, float] | None:
    """``stat`` of ``feats`` resampled by group (clip) with replacement, ``n_boot`` times: the
    ``level`` percentile interval and the median. None where there are fewer than two groups."""
    groups = np.asarray(groups)
    ids = np.unique(groups)
    if len(ids) < 2:
        return None
    rows = [np.where(groups == g)[0] for g in ids]
    rng = np.random.default_rng(seed)
    vals = []
    for _ in range(n_boot):
        pick = np.concatenate([rows[i] for i in rng.integers(0, len(ids), len(ids))])
        v = stat(feats[pick])
        if v is not None and np.isfinite(v):
            vals.append(float(v))
    if not vals:
        return None
    lo, hi = np.percentile(vals, [50 * (1 - level), 50 * (1 + level)])
    return {"lo": float(lo), "hi": float(hi), "median": float(np.median(vals)), "n_boot": len(vals)}
