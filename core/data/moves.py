"""A library of dance moves defined over beat phase.

A move maps the local beat phase ``ph`` (float beats since the move started; beat k is
at ``ph == k``) to *channels*: joint Euler angles (deviations from a relaxed base pose),
a pelvis offset, foot targets with contact flags, and a heading change. Everything is
keyed at beat instants (and sometimes half beats) and interpolated with an ease-in/out
curve whose tangent is zero at the keys, so every part of the body comes to rest on the
beat: the kinematic beats (minima of joint speed) land on the musical beats.

Angles follow the body's axes (y up, facing +z, SMPL left = +x). A joint's Euler triple
(a, b, c) is the rotation ``Ry(b) @ Rx(a) @ Rz(c)``; for the LEFT shoulder, ``c`` raises
the arm sideways (-72 deg hangs it), ``a = -fwd`` swings it forward, ``b`` swings it
horizontally (negative: across the body) and the left elbow bends with ``b = -flex``.
Moves are written for the left side; the right side and mirrored moves use the
reflection x -> -x, under which (a, b, c) -> (a, -b, -c).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from core.motion.skeleton import MIRROR_PAIRS

D = np.pi / 180.0
# joint indices
PELVIS, SPINE1, SPINE2, SPINE3, NECK, HEAD = 0, 3, 6, 9, 12, 15
L_COLLAR, R_COLLAR, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST = 13, 14, 16, 17, 18, 19, 20, 21
# relaxed base arm (degrees): hanging, slightly forward, elbow a little bent
BASE_ARM = {"elev": -72.0, "fwd": 8.0, "swing": 0.0, "elbow": 18.0}
_SWAP = np.arange(22)
for _a, _b in MIRROR_PAIRS:
    _SWAP[_a], _SWAP[_b] = _b, _a


def ease(u: np.ndarray, sharp: float = 2.0) -> np.ndarray:
    """0 -> 1 with zero slope at both ends; ``sharp`` > 1 lingers longer at the keys."""
    u = np.clip(u, 0.0, 1.0)
    a = u ** sharp
    return a / (a + (1.0 - u) ** sharp)


def _keyed(ph: np.ndarray, sharp, sub: int):
    """Key index k (in 1/sub beats), fraction u and eased fraction s. ``sharp`` is a float or
    a pair (on-beat exponent, off-beat exponent): keys on a beat are eased with the first
    (the body lingers there), keys between beats with the second (passed through quickly),
    so the speed minima that matter fall on the beats."""
    on, off = (sharp, sharp) if np.isscalar(sharp) else sharp
    x = ph * sub
    k = np.floor(x).astype(np.int64)
    u = np.clip(x - k, 0.0, 1.0)
    pa = np.where(k % sub == 0, on, off)
    pb = np.where((k + 1) % sub == 0, on, off)
    a, b = u ** pa, (1.0 - u) ** pb
    return k, u, a / (a + b)


def kf(ph: np.ndarray, keys, sharp=2.0, sub: int = 1) -> np.ndarray:
    """Cyclic key-frame curve: ``keys[i]`` at ``ph == i / sub``, eased in between."""
    keys = np.asarray(keys, dtype=np.float64)
    k, _, s = _keyed(ph, sharp, sub)
    s = s.reshape((-1,) + (1,) * (keys.ndim - 1))
    a, b = keys[k % len(keys)], keys[(k + 1) % len(keys)]
    return a + (b - a) * s


def ramp(ph: np.ndarray, per_beat: float, sharp=2.0) -> np.ndarray:
    """Monotone staircase: ``per_beat * (k + ease(u))`` (used for turning)."""
    k = np.floor(ph)
    return per_beat * (k + ease(ph - k, sharp if np.isscalar(sharp) else sharp[0]))


class Ch:
    """Channels of one move over T frames (deviations from the base pose)."""

    def __init__(self, T: int):
        self.eul = np.zeros((T, 22, 3))
        self.pelvis = np.zeros((T, 3))  # x lateral, y up, z forward, in the dancer's home frame
        self.feet = np.zeros((T, 2, 3))  # ankle target offsets (x, lift, z) from the home stance, [left, right]
        self.contact = np.ones((T, 2))  # 1 = planted
        self.yaw = np.zeros(T)  # heading change (radians), not scaled by amplitude

    def arm(self, side: str, elev=None, fwd=None, swing=None, elbow=None, wrist=None) -> "Ch":
        """Set a LEFT-defined arm pose (absolute degrees; stored as deviation from BASE_ARM)."""
        sh, el, wr, sgn = (L_SHOULDER, L_ELBOW, L_WRIST, 1.0) if side == "L" else (R_SHOULDER, R_ELBOW, R_WRIST, -1.0)
        if elev is not None:
            self.eul[:, sh, 2] += sgn * (np.asarray(elev) - BASE_ARM["elev"]) * D
        if fwd is not None:
            self.eul[:, sh, 0] += -(np.asarray(fwd) - BASE_ARM["fwd"]) * D
        if swing is not None:
            self.eul[:, sh, 1] += sgn * (np.asarray(swing) - BASE_ARM["swing"]) * D
        if elbow is not None:
            self.eul[:, el, 1] += -sgn * (np.asarray(elbow) - BASE_ARM["elbow"]) * D
        if wrist is not None:
            self.eul[:, wr, 2] += sgn * np.asarray(wrist) * D
        return self

    def rot(self, joint: int, a=0.0, b=0.0, c=0.0, side: str = "L") -> "Ch":
        """Add Euler degrees to a joint (``side="R"`` mirrors b, c for right-side joints)."""
        sgn = 1.0 if side == "L" else -1.0
        self.eul[:, joint, 0] += np.asarray(a) * D
        self.eul[:, joint, 1] += sgn * np.asarray(b) * D
        self.eul[:, joint, 2] += sgn * np.asarray(c) * D
        return self

    def steps(self, ph: np.ndarray, keys, sharp, sub: int = 1, arc: float = 0.09) -> "Ch":
        """Footwork from keys (P, 2, 3) of (x, lift, z) per foot at ``ph == i / sub``; a foot
        that moves between keys swings (lifted by a sin^2 arc, zero speed at both ends)."""
        keys = np.asarray(keys, dtype=np.float64)
        k, u, s = _keyed(ph, sharp, sub)
        a, b = keys[k % len(keys)], keys[(k + 1) % len(keys)]
        moving = np.linalg.norm((b - a)[..., [0, 2]], axis=-1) > 1e-6
        lifted = (a[..., 1] > 1e-6) | (b[..., 1] > 1e-6)
        # a stepping foot lifts first, travels while up and sets down vertically
        s_xz = ease(np.clip((u - 0.2) / 0.6, 0.0, 1.0), 2.0)
        s_all = np.where(moving[..., None] & ~lifted[..., None] & (arc > 0), s_xz[:, None, None], s[:, None, None])
        pos = a + (b - a) * s_all
        pos[..., 1] += arc * np.sin(np.pi * u)[:, None] ** 1.5 * moving
        self.feet += pos
        self.contact = np.minimum(self.contact, (~(moving | lifted)).astype(np.float64))
        return self

    def mirrored(self) -> "Ch":
        m = Ch(len(self.yaw))
        m.eul = self.eul[:, _SWAP] * np.array([1.0, -1.0, -1.0])
        m.pelvis = self.pelvis * np.array([-1.0, 1.0, 1.0])
        m.feet = self.feet[:, ::-1] * np.array([-1.0, 1.0, 1.0])
        m.contact = self.contact[:, ::-1].copy()
        m.yaw = -self.yaw
        return m


@dataclass(frozen=True)
class Move:
    name: str
    period: int  # beats until the move is back at its start (feet at home)
    meters: tuple[int, ...]  # meters it fits (feet-at-home moves fit any)
    tier: int  # 0 calm, 1 medium, 2 energetic
    fn: Callable[[np.ndarray, float, int], Ch]
    anylen: bool = True  # feet at home and heading unchanged on every beat: may stop on any beat

    def period_for(self, meter: int) -> int:
        return 2 * meter if self.name == "turn" else self.period

    def __call__(self, ph: np.ndarray, sharp=2.0, meter: int = 4) -> Ch:
        return self.fn(np.asarray(ph, dtype=np.float64), sharp, meter)


MOVES: dict[str, Move] = {}


def move(name: str, period: int, tier: int, meters: tuple[int, ...] = (2, 3, 4), anylen: bool = True):
    def deco(fn):
        MOVES[name] = Move(name, period, meters, tier, fn, anylen)
        return fn
    return deco


def _bounce(c: Ch, ph, sharp, depth=0.03, nod=6.0):
    c.pelvis[:, 1] += kf(ph, [-depth, 0.0], sharp, 2)
    c.rot(SPINE3, a=kf(ph, [3.0, 0.0], sharp, 2))
    c.rot(HEAD, a=kf(ph, [nod, -1.0], sharp, 2))
    return c


# ---------------------------------------------------------------- feet at home (any meter)

@move("bounce", 2, 1)
def bounce(ph, sharp, meter):
    c = _bounce(Ch(len(ph)), ph, sharp, 0.035, 8)
    c.arm("L", fwd=kf(ph, [25, 8], sharp), elbow=kf(ph, [45, 25], sharp))
    c.arm("R", fwd=kf(ph, [8, 25], sharp), elbow=kf(ph, [25, 45], sharp))
    c.rot(SPINE2, b=kf(ph, [-5, 5], sharp))
    return c


@move("head_nod", 1, 0)
def head_nod(ph, sharp, meter):
    c = Ch(len(ph))
    c.pelvis[:, 1] += kf(ph, [-0.02, 0.0], sharp, 2)
    c.rot(NECK, a=kf(ph, [6, -2], sharp, 2))
    c.rot(HEAD, a=kf(ph, [16, -4], sharp, 2))
    c.rot(L_COLLAR, c=kf(ph, [0, 4], sharp, 2)).rot(R_COLLAR, c=kf(ph, [0, 4], sharp, 2), side="R")
    c.arm("L", elbow=30).arm("R", elbow=30)
    return c


@move("hip_sway", 2, 0)
def hip_sway(ph, sharp, meter):
    c = Ch(len(ph))
    c.pelvis[:, 0] += kf(ph, [0.06, -0.06], sharp)
    c.pelvis[:, 1] += kf(ph, [-0.03, -0.01], sharp, 2)
    c.rot(PELVIS, c=kf(ph, [-7, 7], sharp))
    c.rot(SPINE2, c=kf(ph, [5, -5], sharp)).rot(SPINE3, c=kf(ph, [4, -4], sharp))
    c.rot(HEAD, c=kf(ph, [-4, 4], sharp))
    c.arm("L", elev=kf(ph, [-55, -70], sharp), elbow=kf(ph, [50, 30], sharp), fwd=20)
    c.arm("R", elev=kf(ph, [-70, -55], sharp), elbow=kf(ph, [30, 50], sharp), fwd=20)
    return c


@move("arm_wave", 2, 1)
def arm_wave(ph, sharp, meter):
    c = _bounce(Ch(len(ph)), ph, sharp, 0.025, 4)
    c.arm("L", elev=kf(ph, [35, 0], sharp), elbow=kf(ph, [10, 55], sharp), wrist=kf(ph, [25, -30], sharp), fwd=10)
    c.arm("R", elev=kf(ph, [0, 35], sharp), elbow=kf(ph, [55, 10], sharp), wrist=kf(ph, [-30, 25], sharp), fwd=10)
    c.rot(SPINE3, c=kf(ph, [-6, 6], sharp))
    c.pelvis[:, 0] += kf(ph, [-0.03, 0.03], sharp)
    return c


@move("pump", 2, 2)
def pump(ph, sharp, meter):
    c = _bounce(Ch(len(ph)), ph, sharp, 0.035, 10)
    c.arm("L", elev=kf(ph, [65, 35], sharp, 2), fwd=kf(ph, [20, 40], sharp, 2), elbow=kf(ph, [5, 110], sharp, 2))
    c.arm("R", elev=-60, fwd=20, elbow=kf(ph, [60, 80], sharp, 2))
    c.rot(SPINE3, a=kf(ph, [-4, 4], sharp, 2), c=-5)
    return c


@move("clap", 1, 1)
def clap(ph, sharp, meter):
    c = _bounce(Ch(len(ph)), ph, sharp, 0.03, 6)
    for s in "LR":
        c.arm(s, elev=kf(ph, [-70, -55], sharp, 2), fwd=kf(ph, [50, 40], sharp, 2),
              swing=kf(ph, [-45, 10], sharp, 2), elbow=kf(ph, [45, 70], sharp, 2))
    return c


@move("body_roll", 2, 1)
def body_roll(ph, sharp, meter):
    c = Ch(len(ph))
    c.rot(SPINE3, a=kf(ph, [14, 0, -8, 0], sharp, 2))
    c.rot(SPINE2, a=kf(ph, [0, 10, 0, -6], sharp, 2))
    c.rot(SPINE1, a=kf(ph, [-6, 0, 8, 0], sharp, 2))
    c.rot(HEAD, a=kf(ph, [-6, 4, 8, 0], sharp, 2))
    c.pelvis[:, 2] += kf(ph, [-0.03, 0.0, 0.035, 0.0], sharp, 2)
    c.pelvis[:, 1] += kf(ph, [-0.02, -0.05, -0.03, 0.0], sharp, 2)
    c.rot(PELVIS, a=kf(ph, [6, 0, -8, 0], sharp, 2))
    c.arm("L", elev=-60, fwd=kf(ph, [35, 20, 10, 20], sharp, 2), elbow=kf(ph, [70, 50, 40, 50], sharp, 2))
    c.arm("R", elev=-60, fwd=kf(ph, [35, 20, 10, 20], sharp, 2), elbow=kf(ph, [70, 50, 40, 50], sharp, 2))
    return c


@move("shimmy", 1, 0)
def shimmy(ph, sharp, meter):
    c = _bounce(Ch(len(ph)), ph, sharp, 0.02, 3)
    c.rot(SPINE3, b=kf(ph, [10, -10], sharp, 2)).rot(SPINE2, b=kf(ph, [5, -5], sharp, 2))
    c.rot(L_COLLAR, b=kf(ph, [-8, 8], sharp, 2)).rot(R_COLLAR, b=kf(ph, [8, -8], sharp, 2), side="R")
    c.arm("L", elev=-55, fwd=30, elbow=85).arm("R", elev=-55, fwd=30, elbow=85)
    c.rot(PELVIS, b=kf(ph, [-3, 3], sharp, 2))
    return c


@move("cross_arm", 2, 1)
def cross_arm(ph, sharp, meter):
    c = _bounce(Ch(len(ph)), ph, sharp, 0.04, 5)
    for s in "LR":
        c.arm(s, elev=kf(ph, [-50, -15], sharp), fwd=kf(ph, [75, 15], sharp),
              swing=kf(ph, [-55, 20], sharp), elbow=kf(ph, [30, 10], sharp))
    c.rot(SPINE3, a=kf(ph, [6, -3], sharp))
    return c


@move("point", 4, 1)
def point(ph, sharp, meter):
    c = Ch(len(ph))
    c.pelvis[:, 0] += kf(ph, [0.05, -0.05], sharp)
    c.pelvis[:, 1] += kf(ph, [-0.04, -0.02], sharp, 2)
    c.rot(PELVIS, c=kf(ph, [-6, 6], sharp))
    c.arm("L", elev=kf(ph, [55, -65], sharp), fwd=kf(ph, [25, 40], sharp), swing=kf(ph, [10, -45], sharp),
          elbow=kf(ph, [0, 20], sharp))
    c.arm("R", elev=-45, fwd=-20, elbow=95)
    c.rot(HEAD, c=kf(ph, [8, -4], sharp), a=kf(ph, [-10, 8], sharp))
    c.rot(SPINE3, c=kf(ph, [-6, 4], sharp))
    return c


@move("twist", 2, 1)
def twist(ph, sharp, meter):
    c = Ch(len(ph))
    c.rot(PELVIS, b=kf(ph, [25, -25], sharp))
    c.rot(SPINE2, b=kf(ph, [-12, 12], sharp)).rot(SPINE3, b=kf(ph, [-10, 10], sharp))
    c.pelvis[:, 1] += kf(ph, [-0.05, -0.03], sharp, 2)
    c.arm("L", elev=-35, fwd=kf(ph, [10, 45], sharp), elbow=70)
    c.arm("R", elev=-35, fwd=kf(ph, [45, 10], sharp), elbow=70)
    return c


@move("punch", 2, 2)
def punch(ph, sharp, meter):
    c = _bounce(Ch(len(ph)), ph, sharp, 0.04, 4)
    c.arm("L", elev=-85, fwd=kf(ph, [88, 40, 35, 40], sharp, 2), elbow=kf(ph, [3, 110, 120, 110], sharp, 2),
          swing=kf(ph, [-8, 0, 0, 0], sharp, 2))
    c.arm("R", elev=-85, fwd=kf(ph, [35, 40, 88, 40], sharp, 2), elbow=kf(ph, [120, 110, 3, 110], sharp, 2),
          swing=kf(ph, [0, 0, -8, 0], sharp, 2))
    c.rot(SPINE3, b=kf(ph, [-14, 0, 14, 0], sharp, 2))
    c.rot(SPINE2, b=kf(ph, [-6, 0, 6, 0], sharp, 2))
    return c


@move("sway_arms", 2, 0)
def sway_arms(ph, sharp, meter):
    c = Ch(len(ph))
    c.pelvis[:, 0] += kf(ph, [0.03, -0.03], sharp)
    c.pelvis[:, 1] += kf(ph, [-0.02, -0.01], sharp, 2)
    c.rot(SPINE3, c=kf(ph, [-8, 8], sharp)).rot(SPINE2, c=kf(ph, [-4, 4], sharp))
    c.arm("L", elev=kf(ph, [55, 75], sharp), fwd=15, elbow=15)
    c.arm("R", elev=kf(ph, [75, 55], sharp), fwd=15, elbow=15)
    c.rot(HEAD, a=-8)
    return c


# ---------------------------------------------------------------- footwork

def _center(c: Ch, ph, keys, sharp, sub=1, share=0.5):
    """Shift the pelvis over the feet (weight follows the steps)."""
    k = np.asarray(keys, dtype=np.float64)
    mid = 0.5 * (k[:, 0] + k[:, 1])
    c.pelvis[:, 0] += share * kf(ph, mid[:, 0], sharp, sub)
    c.pelvis[:, 2] += share * kf(ph, mid[:, 2], sharp, sub)


def _f(lx=0.0, lz=0.0, rx=0.0, rz=0.0, ly=0.0, ry=0.0):
    return [[lx, ly, lz], [rx, ry, rz]]


@move("step_touch", 4, 1, (2, 4), anylen=False)
def step_touch(ph, sharp, meter):
    s = 0.22
    keys = [_f(), _f(rx=-s), _f(lx=-s, rx=-s), _f(rx=-s)]
    c = Ch(len(ph)).steps(ph, keys, sharp)
    _center(c, ph, keys, sharp, share=1.0)
    c.pelvis[:, 1] += kf(ph, [-0.04, -0.015], sharp, 2)
    for side in "LR":
        c.arm(side, elev=-55, fwd=kf(ph, [60, 30], sharp), swing=kf(ph, [-30, 0], sharp), elbow=kf(ph, [60, 40], sharp))
    c.rot(SPINE3, c=kf(ph, [0, -5, 0, 5], sharp))
    c.rot(HEAD, a=kf(ph, [6, 0], sharp, 2))
    return c


@move("grapevine", 8, 1, (4,), anylen=False)
def grapevine(ph, sharp, meter):
    s = 0.2
    keys = [_f(), _f(rx=-s), _f(lx=-s - 0.13, lz=-0.1, rx=-s), _f(lx=-s - 0.13, lz=-0.1, rx=-2 * s),
            _f(lx=-2 * s, rx=-2 * s), _f(lx=-s, rx=-2 * s), _f(lx=-s, rx=-s + 0.13, rz=-0.1), _f(rx=-s + 0.13, rz=-0.1)]
    c = Ch(len(ph)).steps(ph, keys, sharp)
    _center(c, ph, keys, sharp, share=1.0)
    c.pelvis[:, 1] += kf(ph, [-0.04, -0.02], sharp, 2)
    c.rot(PELVIS, b=kf(ph, [0, 0, 12, 0, 0, 0, -12, 0], sharp))
    c.arm("L", elev=kf(ph, [-40, -20], sharp), fwd=25, elbow=40)
    c.arm("R", elev=kf(ph, [-20, -40], sharp), fwd=25, elbow=40)
    c.rot(HEAD, a=kf(ph, [6, 0], sharp, 2))
    return c


@move("side_to_side", 4, 1, (2, 4), anylen=False)
def side_to_side(ph, sharp, meter):
    keys = [_f(), _f(lx=0.17), _f(), _f(rx=-0.17)]
    c = Ch(len(ph)).steps(ph, keys, sharp)
    _center(c, ph, keys, sharp, share=0.8)
    c.pelvis[:, 1] += kf(ph, [-0.02, -0.05], sharp)
    c.arm("L", elev=kf(ph, [-70, -25, -70, -60], sharp), elbow=kf(ph, [40, 15, 40, 60], sharp), fwd=15)
    c.arm("R", elev=kf(ph, [-70, -60, -70, -25], sharp), elbow=kf(ph, [40, 60, 40, 15], sharp), fwd=15)
    c.rot(SPINE3, c=kf(ph, [0, 6, 0, -6], sharp))
    return c


@move("toe_tap", 4, 0, (2, 4), anylen=False)
def toe_tap(ph, sharp, meter):
    keys = [_f(), _f(lx=0.09, ly=0.04), _f(lx=0.2, lz=0.05), _f(lx=0.09, ly=0.04),
            _f(), _f(rx=-0.09, ry=0.04), _f(rx=-0.2, rz=0.05), _f(rx=-0.09, ry=0.04)]
    c = Ch(len(ph)).steps(ph, keys, sharp, sub=2, arc=0.0)
    c.pelvis[:, 0] += kf(ph, [0.0, -0.035, 0.0, 0.035], sharp)
    c.pelvis[:, 1] += kf(ph, [-0.03, -0.01], sharp, 2)
    c.arm("L", elev=-60, fwd=kf(ph, [30, 55, 30, 30], sharp), elbow=kf(ph, [70, 95, 70, 70], sharp))
    c.arm("R", elev=-60, fwd=kf(ph, [30, 30, 30, 55], sharp), elbow=kf(ph, [70, 70, 70, 95], sharp))
    c.rot(HEAD, c=kf(ph, [0, 6, 0, -6], sharp))
    return c


@move("kick", 4, 2, (2, 4))
def kick(ph, sharp, meter):
    keys = [_f(), _f(lz=0.32, ly=0.28), _f(), _f(), _f(), _f(rz=0.32, ry=0.28), _f(), _f()]
    c = Ch(len(ph)).steps(ph, keys, sharp, sub=2, arc=0.0)
    c.pelvis[:, 0] += kf(ph, [0.0, -0.04, 0.0, 0.0, 0.0, 0.04, 0.0, 0.0], sharp, 2)
    c.pelvis[:, 2] += kf(ph, [0.0, -0.04, 0.0, 0.0, 0.0, -0.04, 0.0, 0.0], sharp, 2)
    c.pelvis[:, 1] += kf(ph, [-0.05, 0.0], sharp, 2)
    c.rot(SPINE3, a=kf(ph, [0, -6, 0, 0, 0, -6, 0, 0], sharp, 2))
    c.arm("L", elev=-45, fwd=kf(ph, [20, -10, 20, 20, 20, 60, 20, 20], sharp, 2), elbow=60)
    c.arm("R", elev=-45, fwd=kf(ph, [20, 60, 20, 20, 20, -10, 20, 20], sharp, 2), elbow=60)
    return c


@move("march", 2, 1, (2, 4))
def march(ph, sharp, meter):
    keys = [_f(), _f(ly=0.2, lz=0.08), _f(), _f(ry=0.2, rz=0.08)]
    c = Ch(len(ph)).steps(ph, keys, sharp, sub=2, arc=0.0)
    c.pelvis[:, 0] += kf(ph, [0.0, -0.03, 0.0, 0.03], sharp, 2)
    c.pelvis[:, 1] += kf(ph, [-0.03, 0.0], sharp, 2)
    c.arm("L", fwd=kf(ph, [8, -20, 8, 45], sharp, 2), elbow=kf(ph, [30, 20, 30, 70], sharp, 2))
    c.arm("R", fwd=kf(ph, [8, 45, 8, -20], sharp, 2), elbow=kf(ph, [30, 70, 30, 20], sharp, 2))
    c.rot(SPINE3, b=kf(ph, [0, 6, 0, -6], sharp, 2))
    return c


@move("jump", 2, 2, (2, 4))
def jump(ph, sharp, meter):
    keys = [_f(), _f(ly=0.1, ry=0.1), _f(), _f()]
    c = Ch(len(ph)).steps(ph, keys, sharp, sub=2, arc=0.0)
    c.pelvis[:, 1] += kf(ph, [-0.09, 0.09, -0.09, -0.02], sharp, 2)
    c.rot(SPINE3, a=kf(ph, [10, -4, 10, 2], sharp, 2))
    for s in "LR":
        c.arm(s, elev=kf(ph, [-60, 15, -60, -50], sharp, 2), fwd=kf(ph, [35, 25, 35, 20], sharp, 2),
              elbow=kf(ph, [50, 30, 50, 40], sharp, 2))
    return c


@move("turn", 8, 2, (4, 3), anylen=False)
def turn(ph, sharp, meter):
    P = 2 * meter
    lift = [[[0, 0, 0], [0, 0, 0]]] * (2 * P)
    lift = [_f(ly=0.06 if (i % 4 == 1) else 0.0, ry=0.06 if (i % 4 == 3) else 0.0) for i in range(2 * P)]
    c = Ch(len(ph)).steps(ph, lift, sharp, sub=2, arc=0.0)
    c.yaw += ramp(ph, 2 * np.pi / P, sharp) * (ph < P) + 2 * np.pi * (ph >= P)
    c.pelvis[:, 1] += kf(ph, [-0.04, -0.01], sharp, 2)
    for s in "LR":
        c.arm(s, elev=-30, fwd=kf(ph, [30, 20], sharp), elbow=45)
    c.rot(HEAD, a=-4)
    return c


@move("waltz_box", 6, 1, (3,), anylen=False)
def waltz_box(ph, sharp, meter):
    keys = [_f(), _f(lz=0.24), _f(lz=0.24, rx=-0.2, rz=0.24), _f(lx=-0.2, lz=0.24, rx=-0.2, rz=0.24),
            _f(lx=-0.2, lz=0.24, rx=-0.2), _f(rx=-0.2)]
    c = Ch(len(ph)).steps(ph, keys, sharp, arc=0.07)
    _center(c, ph, keys, sharp, share=1.0)
    c.pelvis[:, 1] += kf(ph, [-0.05, 0.0, 0.015], sharp)
    c.arm("L", elev=-5, fwd=35, elbow=75, swing=10)
    c.arm("R", elev=-35, fwd=55, swing=-25, elbow=95)
    c.rot(SPINE3, c=kf(ph, [0, -5, -3, 0, 5, 3], sharp), a=-4)
    c.rot(HEAD, b=kf(ph, [0, 6, 3, 0, -6, -3], sharp), a=-6)
    return c


NAMES: tuple[str, ...] = tuple(MOVES)

# Per style: relative weight of each move (a move missing from a style is never picked there).
STYLE_MOVES: dict[str, dict[str, float]] = {
    "house": {"bounce": 3, "step_touch": 2, "pump": 2, "arm_wave": 1, "jump": 1.5, "shimmy": 1, "point": 1,
              "side_to_side": 2, "twist": 1, "kick": 1, "clap": 1.5, "march": 1, "head_nod": 1},
    "hiphop": {"head_nod": 2, "bounce": 2, "body_roll": 2, "punch": 1.5, "shimmy": 1.5, "cross_arm": 1.5,
               "step_touch": 1.5, "toe_tap": 1, "clap": 1, "side_to_side": 1},
    "dnb": {"bounce": 2, "jump": 2, "kick": 2, "punch": 2, "pump": 2, "march": 2, "shimmy": 1, "head_nod": 1},
    "waltz": {"waltz_box": 4, "hip_sway": 2, "arm_wave": 1, "turn": 1.5, "sway_arms": 1, "head_nod": 0.5},
    "ballad": {"hip_sway": 3, "sway_arms": 2, "head_nod": 1, "body_roll": 1, "arm_wave": 1.5, "step_touch": 1,
               "toe_tap": 1},
    "breakbeat": {"kick": 2, "punch": 2, "bounce": 2, "turn": 1, "jump": 1.5, "shimmy": 1, "grapevine": 1.5,
                  "march": 1, "cross_arm": 1},
    "reggaeton": {"hip_sway": 2, "twist": 2, "body_roll": 2, "step_touch": 1.5, "point": 1, "shimmy": 1.5,
                  "toe_tap": 1.5, "bounce": 1},
}
# How sharp (ease exponent) each style's accents are.
STYLE_SHARPNESS = {"house": 2.2, "hiphop": 2.6, "dnb": 2.0, "waltz": 1.6, "ballad": 1.5, "breakbeat": 2.4,
                   "reggaeton": 2.0}
