"""Mean joint speed: how fast a body moves, frame by frame, in metres per second.

The one curve that the training data (dance intensity), the streaming measurements (reaction
time, drift) and the energy profile all read, so it lives below all of them.
"""
from __future__ import annotations

import numpy as np

from core.timebase import FPS


def joint_positions(joints: np.ndarray) -> np.ndarray:
    """``joints`` as float64 (T, J, 3), with a clear error unless T >= 2 and J >= 22."""
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] < 22 or p.shape[0] < 2:
        raise ValueError(f"joints must be (T>=2, J>=22, 3), got {p.shape}")
    return p


def mean_joint_speed(joints: np.ndarray, fps: int = FPS) -> np.ndarray:
    """(T,) mean over joints of |p[t] − p[t−1]| · fps, in m/s (backward difference; frame 0
    repeats frame 1's value so the curve has one value per frame)."""
    p = joint_positions(joints)
    s = np.linalg.norm(p[1:] - p[:-1], axis=-1).mean(axis=1) * fps
    return np.concatenate([s[:1], s])
