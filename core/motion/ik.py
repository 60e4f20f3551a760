"""Analytic two-bone IK that puts the legs of a pose onto given foot positions.

Generated 272-D frames carry joint positions AND rotations; the two can disagree a little,
and the error grows down each leg, so a body driven by the rotations alone floats above or
sinks into the floor while the position channels stand on it. Like an animation rig's foot
IK, ``fit_legs`` re-aims hip, knee and ankle so FK of the rotations lands the ankle and toe
on the positions; it is closed-form (no solver) and costs well under a millisecond a frame.
"""
from __future__ import annotations

import math

import numpy as np

from core.motion.fk import _fk_pose
from core.motion.skeleton import PARENTS

LEGS = ((1, 4, 7, 10), (2, 5, 8, 11))  # (hip, knee, ankle, toe), left then right


# Small 3-vector helpers: numpy's cross/norm carry ~10 us of generality per call, and a
# frame makes dozens of these calls (the engine runs this on every emitted frame).
def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _norm(a: np.ndarray) -> float:
    return math.sqrt(float(a[0]) ** 2 + float(a[1]) ** 2 + float(a[2]) ** 2)


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0]) * float(b[0]) + float(a[1]) * float(b[1]) + float(a[2]) * float(b[2])


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = float(axis[0]), float(axis[1]), float(axis[2])
    s, c = math.sin(angle), math.cos(angle)
    t = 1.0 - c
    return np.array([[c + t * x * x, t * x * y - s * z, t * x * z + s * y],
                     [t * x * y + s * z, c + t * y * y, t * y * z - s * x],
                     [t * x * z - s * y, t * y * z + s * x, c + t * z * z]])


def rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction u to direction v."""
    # Plain floats until the one matrix is built: called several times per emitted frame.
    ux, uy, uz = float(u[0]), float(u[1]), float(u[2])
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    nu = max(math.sqrt(ux * ux + uy * uy + uz * uz), 1e-12)
    nv = max(math.sqrt(vx * vx + vy * vy + vz * vz), 1e-12)
    ux, uy, uz, vx, vy, vz = ux / nu, uy / nu, uz / nu, vx / nv, vy / nv, vz / nv
    ax, ay, az = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    s = math.sqrt(ax * ax + ay * ay + az * az)
    c = ux * vx + uy * vy + uz * vz
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        uu = np.array([ux, uy, uz])
        perp = _cross(uu, np.array([1.0, 0, 0])) if abs(ux) < 0.9 else _cross(uu, np.array([0, 1.0, 0]))
        return _rodrigues(perp / _norm(perp), math.pi)
    return _rodrigues((ax / s, ay / s, az / s), math.atan2(s, c))


def fit_legs(rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Parent-relative rotations (22, 3, 3) of one pose with each leg re-aimed so that FK puts
    the ankle on ``targets[ankle]`` (when the leg can reach it) and points the foot at
    ``targets[toe]``. Only hips, knees and ankles change; the knee keeps its bending plane."""
    return _fit_legs(rotations, root, offsets, targets)[0]


def _fit_legs(rotations, root, offsets, targets, fk: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``fit_legs`` and FK's joint positions of the result (only the legs' joints move, so
    they are updated along the chain instead of running FK again). ``fk``: FK's (positions,
    world rotations) of ``rotations`` at ``root`` when the caller has them already."""
    R = np.array(rotations, dtype=np.float64)
    off = np.asarray(offsets, dtype=np.float64)
    if fk is None:
        P, G = _fk_pose(R, np.asarray(root, dtype=np.float64), off, PARENTS)  # positions and world rotations at once
    else:
        P, G = fk[0].copy(), fk[1].copy()
    for hip, knee, ankle, toe in LEGS:
        A, B, C, T = P[hip], P[knee], P[ankle], np.asarray(targets[ankle], dtype=np.float64)
        l1, l2 = _norm(off[knee]), _norm(off[ankle])
        d = min(max(_norm(T - A), abs(l1 - l2) + 1e-4), l1 + l2 - 1e-4)
        u, w = A - B, C - B
        n = _cross(u, w)
        if _norm(n) < 1e-9:  # straight leg: bend about the knee's own x axis
            n = G[knee][:, 0]
        n = n / _norm(n)
        phi = math.acos(min(max(_dot(u, w) / (_norm(u) * _norm(w)), -1.0), 1.0))
        phi_star = math.acos(min(max((l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2), -1.0), 1.0))
        K = _rodrigues(n, phi_star - phi)  # opens/closes the knee about its bending axis
        Gk = K @ G[knee]
        C1 = B + K @ w
        Q = rotation_between(C1 - A, T - A)  # swing the whole leg from the hip
        Gh = Q @ G[hip]
        Gk = Q @ Gk
        Ga = Q @ K @ G[ankle]
        aim = np.asarray(targets[toe], dtype=np.float64) - np.asarray(targets[ankle], dtype=np.float64)
        if _norm(aim) > 1e-6:
            Ga = rotation_between(Ga @ off[toe], aim) @ Ga
        R[hip] = G[PARENTS[hip]].T @ Gh
        R[knee] = Gh.T @ Gk
        R[ankle] = Gk.T @ Ga
        G[hip], G[knee], G[ankle] = Gh, Gk, Ga
        P[knee] = A + Gh @ off[knee]
        P[ankle] = P[knee] + Gk @ off[ankle]
        P[toe] = P[ankle] + Ga @ off[toe]
    return R, P


FEET = (7, 8, 10, 11)


def _fitted_feet_y(P: np.ndarray, offsets: np.ndarray, targets: np.ndarray) -> float | None:
    """The lowest FEET height that ``_fit_legs`` will produce from FK positions ``P``, without
    fitting: the fit puts each ankle at A + d * unit(T - A) (d: the reach, clamped to what the
    leg can span) and the toe |toe bone| along the target foot direction. None where that
    closed form does not hold exactly (a straight leg, a degenerate foot direction)."""
    low = math.inf
    for hip, knee, ankle, toe in LEGS:
        A, B, C = P[hip], P[knee], P[ankle]
        T = np.asarray(targets[ankle], dtype=np.float64)
        l1, l2 = _norm(offsets[knee]), _norm(offsets[ankle])
        if _norm(_cross(A - B, C - B)) < 1e-9:
            return None
        r = _norm(T - A)
        d = min(max(r, abs(l1 - l2) + 1e-4), l1 + l2 - 1e-4)
        aim = np.asarray(targets[toe], dtype=np.float64) - T
        na = _norm(aim)
        if na <= 1e-6 or r < 1e-9:
            return None
        ay = float(A[1]) + d * (float(T[1]) - float(A[1])) / r
        low = min(low, ay, ay + _norm(offsets[toe]) * float(aim[1]) / na)
    return low


def ground_pose(rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray, targets: np.ndarray,
                with_joints: bool = False) -> tuple[np.ndarray, ...]:
    """``fit_legs``, then, if a leg still cannot reach, move the pelvis vertically so FK's
    lowest foot joint sits where the targets' lowest foot joint is (on the floor when the
    targets stand on it), and fit the legs from there (where the fitted feet would land is found
    in closed form, so the legs are fitted once). Returns (rotations, root), and FK's joint
    positions of that pose as a third item with ``with_joints``."""
    root = np.array(root, dtype=np.float64)
    rotations = np.asarray(rotations, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    P0, G0 = _fk_pose(rotations, root, offsets, PARENTS)
    target_low = float(np.min(np.asarray(targets)[list(FEET), 1]))
    fit = None
    low = _fitted_feet_y(P0, offsets, targets)  # the closed form saves a first, trial fit
    if low is None:  # no closed form: fit once to see where the feet land
        fit = _fit_legs(rotations, root, offsets, targets, fk=(P0, G0))
        low = float(fit[1][list(FEET), 1].min())
    dy = target_low - low
    if abs(dy) > 1e-3:
        root[1] += dy
        P0[:, 1] += dy  # a raised pelvis moves every joint by the same amount: no second FK
        fit = None  # the legs must reach from where the pelvis now is
    R, J = fit if fit is not None else _fit_legs(rotations, root, offsets, targets, fk=(P0, G0))
    return (R, root, J) if with_joints else (R, root)
