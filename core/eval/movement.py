"""How much a dance moves: speed, foot speed, pose spread and hand height range of each clip.

Measured on root-relative joints (joint minus pelvis, world axes) at 30 fps, so that travel across
the floor does not count as dancing:

- ``joint_speed``: mean over frames and the 22 joints of |d(joint - pelvis)/dt|, m/s;
- ``foot_speed``: the same over the ankles and toes;
- ``pose_spread``: the standard deviation over time of each root-relative joint coordinate, averaged
  (how far the body moves away from its mean pose), m;
- ``hand_range``: the 5th to 95th percentile range of both wrists' height over the floor, m.

A set's figure is the median over its clips (clips of real takes and of generated dance differ in
length; the median keeps one long clip from deciding it).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from core.timebase import FPS

FEET = (7, 8, 10, 11)
WRISTS = (20, 21)
KEYS = ("joint_speed", "foot_speed", "pose_spread", "hand_range")


def movement_stats(joints: np.ndarray, fps: int = FPS) -> dict[str, float]:
    """The four figures (module doc) of one clip's world joints (T, >=22, 3)."""
    j = np.asarray(joints, dtype=np.float64)[:, :22]
    if len(j) < 3:
        raise ValueError(f"a clip of {len(j)} frames is too short to measure its movement")
    rel = j - j[:, :1]
    step = np.linalg.norm(np.diff(rel, axis=0), axis=-1) * fps  # (T-1, 22)
    h = j[:, list(WRISTS), 1].ravel()
    return {"joint_speed": float(step.mean()), "foot_speed": float(step[:, list(FEET)].mean()),
            "pose_spread": float(rel.std(axis=0).mean()),
            "hand_range": float(np.percentile(h, 95) - np.percentile(h, 5))}


def movement_table(sets: dict[str, list[Path]]) -> dict[str, dict[str, Any]]:
    """Per set (name -> motion files): the median of each figure over its clips, and the clip count."""
    from core.eval.evaluate import load_joints

    out: dict[str, dict[str, Any]] = {}
    for name, files in sets.items():
        rows = [movement_stats(load_joints(f)[0]) for f in files]
        if not rows:
            raise ValueError(f"{name}: no clips to measure")
        out[name] = {k: float(np.median([r[k] for r in rows])) for k in KEYS}
        out[name]["clips"] = len(rows)
    return out


def relative_to(table: dict[str, dict[str, Any]], ref: str) -> dict[str, dict[str, float]]:
    """Each set's figures as a fraction of ``ref``'s, minus one (-0.25: a quarter below)."""
    base = table[ref]
    return {name: {k: float(row[k] / base[k] - 1.0) for k in KEYS} for name, row in table.items()}
