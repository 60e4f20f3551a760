"""Analytic two-bone IK that puts the legs of a pose onto given foot positions.

Generated 272-D frames carry joint positions AND rotations; the two can disagree a little,
and the error grows down each leg, so a body driven by the rotations alone floats above or
sinks into the floor while the position channels stand on it. Like an animation rig's foot
IK, ``fit_legs`` re-aims hip, knee and ankle so FK of the rotations lands the ankle and toe
on the positions; it is closed-form (no solver) and costs well under a millisecond a frame.
"""
from __future__ import annotations

import numpy as np

from core.motion.fk import forward_kinematics, global_rotations
from core.motion.skeleton import PARENTS

LEGS = ((1, 4, 7, 10), (2, 5, 8, 11))  # (hip, knee, ankle, toe), left then right


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction u to direction v."""
    u = u / max(np.linalg.norm(u), 1e-12)
    v = v / max(np.linalg.norm(v), 1e-12)
    axis = np.cross(u, v)
    s = np.linalg.norm(axis)
    c = float(np.dot(u, v))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, [1.0, 0, 0]) if abs(u[0]) < 0.9 else np.cross(u, [0, 1.0, 0])
        return _rodrigues(perp / np.linalg.norm(perp), np.pi)
    return _rodrigues(axis / s, float(np.arctan2(s, c)))


def fit_legs(rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Parent-relative rotations (22, 3, 3) of one pose with each leg re-aimed so that FK puts
    the ankle on ``targets[ankle]`` (when the leg can reach it) and points the foot at
    ``targets[toe]``. Only hips, knees and ankles change; the knee keeps its bending plane."""
    R = np.array(rotations, dtype=np.float64)
    off = np.asarray(offsets, dtype=np.float64)
    G = global_rotations(R)
    P = forward_kinematics(R, np.asarray(root, dtype=np.float64), off)
    for hip, knee, ankle, toe in LEGS:
        A, B, C, T = P[hip], P[knee], P[ankle], np.asarray(targets[ankle], dtype=np.float64)
        l1, l2 = np.linalg.norm(off[knee]), np.linalg.norm(off[ankle])
        d = np.clip(np.linalg.norm(T - A), abs(l1 - l2) + 1e-4, l1 + l2 - 1e-4)
        u, w = A - B, C - B
        n = np.cross(u, w)
        if np.linalg.norm(n) < 1e-9:  # straight leg: bend about the knee's own x axis
            n = G[knee][:, 0]
        n = n / np.linalg.norm(n)
        phi = np.arccos(np.clip(np.dot(u, w) / (np.linalg.norm(u) * np.linalg.norm(w)), -1, 1))
        phi_star = np.arccos(np.clip((l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2), -1, 1))
        K = _rodrigues(n, phi_star - phi)  # opens/closes the knee about its bending axis
        Gk = K @ G[knee]
        C1 = B + K @ w
        Q = rotation_between(C1 - A, T - A)  # swing the whole leg from the hip
        Gh = Q @ G[hip]
        Gk = Q @ Gk
        C2 = A + Q @ (C1 - A)
        Ga = Q @ K @ G[ankle]
        aim = np.asarray(targets[toe], dtype=np.float64) - np.asarray(targets[ankle], dtype=np.float64)
        if np.linalg.norm(aim) > 1e-6:
            Ga = rotation_between(Ga @ off[toe], aim) @ Ga
        R[hip] = G[PARENTS[hip]].T @ Gh
        R[knee] = Gh.T @ Gk
        R[ankle] = Gk.T @ Ga
        G[hip], G[knee], G[ankle] = Gh, Gk, Ga
        del C2
    return R


FEET = (7, 8, 10, 11)


def ground_pose(rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``fit_legs``, then, if a leg still cannot reach, move the pelvis vertically so FK's
    lowest foot joint sits where the targets' lowest foot joint is (on the floor when the
    targets stand on it), and fit the legs again. Returns (rotations, root)."""
    root = np.array(root, dtype=np.float64)
    R = fit_legs(rotations, root, offsets, targets)
    J = forward_kinematics(R, root, np.asarray(offsets, dtype=np.float64))
    dy = float(np.min(np.asarray(targets)[list(FEET), 1]) - J[list(FEET), 1].min())
    if abs(dy) > 1e-3:
        root[1] += dy
        R = fit_legs(rotations, root, offsets, targets)
    return R, root
