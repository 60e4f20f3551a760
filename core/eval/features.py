"""Per-clip motion features of the AIST++ / Bailando evaluation: kinetic (72-D for 24 joints)
and manual / geometric (32-D).

Both take world joint positions ``(T, J, 3)`` (y up, metres), J = 22 or 24, SMPL joint order.
The computation follows AIST++ API ``aist_plusplus/features/{kinetic,manual,utils}.py`` (itself
from fairmotion), as copied into Bailando (``utils/features``) and Lodge; it is re-implemented
here in vectorised numpy. The reference's quirks are kept on purpose, so that numbers compare
with published ones; each is marked ``QUIRK`` below.

Joint counts: the kinetic vector is 3 numbers per joint given (66-D for 22 joints, 72-D for 24);
the reference's ``extract_kinetic_features`` simply loops over ``positions.shape[1]``, and
Lodge/FineDance evaluates on 22 joints (66-D, truncating a 72-D vector to its first 66 entries).
We do not pad 22 joints to 24: zero hands would give zero kinetic columns (which the GT
z-scoring maps to 0 for pred and GT alike, i.e. no effect) but would also drag the manual
features' ``y_min`` (lowest joint of the frame) to the padding. ``core.eval.metrics`` instead
evaluates every clip on the joints all clips share (see ``common_joint_count``).
"""
from __future__ import annotations

import numpy as np

KINETIC_FRAME_TIME = 1.0 / 60.0  # AIST++ ``KineticFeatures(frame_time=1/60)``: AIST++ is 60 fps.
MANUAL_TIME_PER_FRAME = 1.0 / 120.0  # fairmotion's default in every velocity test.
SLIDING_WINDOW = 2

# SMPL joint indices under the reference's (fairmotion) names.
_J = {
    "root": 0, "lhip": 1, "rhip": 2, "belly": 3, "lknee": 4, "rknee": 5, "spine": 6,
    "lankle": 7, "rankle": 8, "chest": 9, "ltoes": 10, "rtoes": 11, "neck": 12,
    "linshoulder": 13, "rinshoulder": 14, "head": 15, "lshoulder": 16, "rshoulder": 17,
    "lelbow": 18, "relbow": 19, "lwrist": 20, "rwrist": 21, "lhand": 22, "rhand": 23,
}

# Body-size constants of the reference (fixed SMPL template coordinates, not the clip's body).
_LSHOULDER = np.array([1.99113488e-01, 2.36807942e-01, -1.80702247e-02])
_LELBOW = np.array([4.54445392e-01, 2.21158922e-01, -4.10167128e-02])
_RSHOULDER = np.array([-1.91692337e-01, 2.36928746e-01, -1.23055102e-02])
_LHIP = np.array([5.64076714e-02, -3.23069185e-01, 1.09197125e-02])
_RHIP = np.array([-6.24834076e-02, -3.31302464e-01, 1.50412619e-02])
HUMERUS_LENGTH = float(np.linalg.norm(_LSHOULDER - _LELBOW))  # "hl" ≈ 0.2568 m
SHOULDER_WIDTH = float(np.linalg.norm(_LSHOULDER - _RSHOULDER))  # "sw" ≈ 0.3909 m
HIP_WIDTH = float(np.linalg.norm(_LHIP - _RHIP))  # "hw" ≈ 0.1193 m


def _check(positions: np.ndarray, min_frames: int) -> np.ndarray:
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] not in (22, 24):
        raise ValueError(f"positions must be (T, 22|24, 3), got {p.shape}")
    if p.shape[0] < min_frames:
        raise ValueError(f"a clip needs at least {min_frames} frames for these features, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions contain NaN or inf")
    return p


def _window_mean(values: np.ndarray, first: int, last: int, centres: np.ndarray, w: int) -> np.ndarray:
    """Mean of ``values[k]`` (k = first..last, stored at values[k - first]) over the clamped window
    ``[max(first, i - w), min(last, i + w)]`` for each centre i: the reference's sliding window,
    which skips out-of-range terms and divides by the number it kept."""
    csum = np.concatenate([np.zeros((1,) + values.shape[1:]), np.cumsum(values, axis=0)])
    lo = np.maximum(first, centres - w)
    hi = np.minimum(last, centres + w)
    count = (hi - lo + 1).astype(np.float64)
    s = csum[hi - first + 1] - csum[lo - first]
    return s / count.reshape((-1,) + (1,) * (values.ndim - 1))


def kinetic_features(
    positions: np.ndarray,
    frame_time: float = KINETIC_FRAME_TIME,
    sliding_window: int = SLIDING_WINDOW,
    accel_bracket_quirk: bool = True,
) -> np.ndarray:
    """AIST++ kinetic features, ``(3 * J,)`` float32: per joint, in joint order,
    [mean horizontal kinetic energy, mean vertical kinetic energy, mean energy expenditure].

    For frames i = 1..T-1, the windowed velocity is the mean of the frame displacements
    ``p[k] - p[k-1]`` over k in [i-2, i+2] ∩ [1, T-1], divided by ``frame_time``; the "kinetic
    energies" are the means over i of its squared horizontal (x, z) and vertical (y) norms (no
    mass, no 1/2). Energy expenditure is the mean over i of the norm of the windowed mean
    acceleration over k in [i-2, i+2] ∩ [1, T-2].

    QUIRK (frame time): ``frame_time`` is 1/60 s whatever the clip's frame rate, as in the
    reference (AIST++ is 60 fps; Bailando and Lodge keep the default on their data too).

    QUIRK (misplaced bracket, ``accel_bracket_quirk=True``): the AIST++ API as released computed
    ``v1 = (p[k] - p[k-1] / frame_time)`` — only ``p[k-1]`` divided by the frame time — so the
    "acceleration" ``(v2 - v1) / frame_time`` contains ``p[k] * (1/ft - 1) / ft`` terms that
    depend on absolute position (a still joint away from the origin "spends energy"). That is why
    the protocols make positions relative to the first frame's root first. Later copies (e.g. the
    one in Bailando's ``utils/features/utils.py``) fixed the bracket; ``False`` gives the true
    second difference ``(p[k+1] - 2 p[k] + p[k-1]) / ft²``.
    """
    p = _check(positions, 3)
    T = p.shape[0]
    ft = float(frame_time)
    w = int(sliding_window)
    centres = np.arange(1, T)  # i = 1..T-1
    disp = p[1:] - p[:-1]  # disp[k-1] = p[k] - p[k-1], k = 1..T-1
    vel = _window_mean(disp, 1, T - 1, centres, w) / ft  # (T-1, J, 3)
    ke_h = np.mean(vel[..., 0] ** 2 + vel[..., 2] ** 2, axis=0)  # y up: horizontal = x, z
    ke_v = np.mean(vel[..., 1] ** 2, axis=0)
    v2 = (p[2:] - p[1:-1]) / ft  # k = 1..T-2
    if accel_bracket_quirk:
        v1 = p[1:-1] - p[:-2] / ft
    else:
        v1 = (p[1:-1] - p[:-2]) / ft
    acc = (v2 - v1) / ft  # acc[k-1], k = 1..T-2
    acc_win = _window_mean(acc, 1, T - 2, centres, w)
    expend = np.mean(np.linalg.norm(acc_win, axis=-1), axis=0)
    out = np.stack([ke_h, ke_v, expend], axis=1).reshape(-1)
    return out.astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Manual (geometric / relational) features: 32 boolean tests per frame, averaged over frames.
# Each entry: (test, joint names, threshold as a multiple of a body constant, or an angle range).
# Pseudo-joints: "zero" (0,0,0), "y_unit" (0,1,0), "minus_y_unit" (0,-1,0),
# "y_min" (0, lowest joint height of the current frame, 0).
_HL, _SW, _HW = "hl", "sw", "hw"
MANUAL_TESTS: tuple[tuple[str, tuple[str, ...], object], ...] = (
    ("nmove", ("neck", "rhip", "lhip", "rwrist"), (1.8, _HL)),
    ("nmove", ("neck", "lhip", "rhip", "lwrist"), (1.8, _HL)),
    ("nplane", ("chest", "neck", "neck", "rwrist"), (0.2, _HL)),
    ("nplane", ("chest", "neck", "neck", "lwrist"), (0.2, _HL)),
    ("move", ("belly", "chest", "chest", "rwrist"), (1.8, _HL)),
    ("move", ("belly", "chest", "chest", "lwrist"), (1.8, _HL)),
    ("angle", ("relbow", "rshoulder", "relbow", "rwrist"), (0, 110)),
    ("angle", ("lelbow", "lshoulder", "lelbow", "lwrist"), (0, 110)),
    ("nplane", ("lshoulder", "rshoulder", "lwrist", "rwrist"), (2.5, _SW)),
    ("move", ("lwrist", "rwrist", "rwrist", "lwrist"), (1.4, _HL)),
    ("move", ("rwrist", "root", "lwrist", "root"), (1.4, _HL)),
    ("move", ("lwrist", "root", "rwrist", "root"), (1.4, _HL)),
    ("fast", ("rwrist",), (2.5, _HL)),
    ("fast", ("lwrist",), (2.5, _HL)),
    ("plane", ("root", "lhip", "ltoes", "rankle"), (0.38, _HL)),
    ("plane", ("root", "rhip", "rtoes", "lankle"), (0.38, _HL)),
    ("nplane", ("zero", "y_unit", "y_min", "rankle"), (1.2, _HL)),
    ("nplane", ("zero", "y_unit", "y_min", "lankle"), (1.2, _HL)),
    ("nplane", ("lhip", "rhip", "lankle", "rankle"), (2.1, _HW)),
    ("angle", ("rknee", "rhip", "rknee", "rankle"), (0, 110)),
    ("angle", ("lknee", "lhip", "lknee", "lankle"), (0, 110)),
    ("fast", ("rankle",), (2.5, _HL)),
    ("fast", ("lankle",), (2.5, _HL)),
    ("angle", ("neck", "root", "rshoulder", "relbow"), (25, 180)),
    ("angle", ("neck", "root", "lshoulder", "lelbow"), (25, 180)),
    ("angle", ("neck", "root", "rhip", "rknee"), (50, 180)),
    ("angle", ("neck", "root", "lhip", "lknee"), (50, 180)),
    ("plane", ("rankle", "neck", "lankle", "root"), (0.5, _HL)),
    ("angle", ("neck", "root", "zero", "y_unit"), (70, 110)),
    ("nplane", ("zero", "minus_y_unit", "y_min", "rwrist"), (-1.2, _HL)),
    ("nplane", ("zero", "minus_y_unit", "y_min", "lwrist"), (-1.2, _HL)),
    ("fast", ("root",), (2.3, _HL)),
)
_CONST = {_HL: HUMERUS_LENGTH, _SW: SHOULDER_WIDTH, _HW: HIP_WIDTH}


def _fetch(p: np.ndarray, name: str, frames: slice) -> np.ndarray:
    """Positions of a joint or pseudo-joint over ``frames``: (n, 3)."""
    n = len(range(*frames.indices(p.shape[0])))
    if name == "zero":
        return np.zeros((n, 3))
    if name == "y_unit":
        return np.tile([0.0, 1.0, 0.0], (n, 1))
    if name == "minus_y_unit":
        return np.tile([0.0, -1.0, 0.0], (n, 1))
    if name == "y_min":
        out = np.zeros((n, 3))
        out[:, 1] = p[frames, :, 1].min(axis=1)
        return out
    return p[frames, _J[name]]


def _unit_dot(v: np.ndarray, direction: np.ndarray) -> np.ndarray:
    # NaN for a zero direction, as the reference's 0/0 (a NaN compares False).
    return np.sum(v * direction, axis=-1) / np.linalg.norm(direction, axis=-1)


def manual_features(positions: np.ndarray, time_per_frame: float = MANUAL_TIME_PER_FRAME) -> np.ndarray:
    """fairmotion / AIST++ manual features, ``(32,)`` float32: the share of frames t = 1..T-1 for
    which each boolean test of ``MANUAL_TESTS`` holds (velocity tests compare frame t with t-1).

    Tests (a, b, c, p name joints; "n̂" a unit normal; thresholds in metres or m/s):
    ``plane``: (p - a)·n̂ > thr with n = (c - a) × (b - a); ``nplane``: (p - c)·(b - a)^ > thr;
    ``angle``: the angle between (b - a) and (d - c) is strictly inside the range (degrees);
    ``move``: ((c - a)_t - (c - a)_{t-1})·(b - a)^ / tpf > thr; ``nmove``: ((p - a)_t - (p - a)_{t-1})
    ·n̂ / tpf > thr with n = (c - a) × (b - a); ``fast``: |a_t - a_{t-1}| / tpf > thr.

    QUIRK (fixed 1/120 s): ``time_per_frame`` is 1/120 s whatever the clip's frame rate, so at
    30 fps every velocity threshold is effectively 4x lower than written.
    QUIRK (unused argument): ``f_move(j1, j2, j3, j4)`` passes j3 as the moving point and never
    uses j4. Tests 4 and 5 (0-based), written as ``move(belly, chest, chest, r/lwrist)``, thus
    measure how fast the chest moves away from the belly along the belly→chest direction — the
    rate of change of a near-rigid spine length — and are almost always 0; the wrists never enter.
    QUIRK (y_min): the lowest joint height is taken over all J joints given (22 or 24), and the
    "y_min" point has x = z = 0.
    Degenerate geometry (a zero-length normal, or an arccos argument rounded past ±1) gives NaN
    in the reference, which compares False; the same happens here.
    """
    p = _check(positions, 2)
    cur, prev = slice(1, None), slice(0, -1)
    tpf = float(time_per_frame)
    cols = []
    with np.errstate(invalid="ignore", divide="ignore"):
        for kind, names, arg in MANUAL_TESTS:
            if kind == "angle":
                a, b, c, d = (_fetch(p, n, cur) for n in names)
                j, k = b - a, d - c
                cosang = np.sum(j * k, axis=-1) / (np.linalg.norm(j, axis=-1) * np.linalg.norm(k, axis=-1))
                ang = np.degrees(np.arccos(cosang))
                lo, hi = arg
                cols.append((ang > lo) & (ang < hi))
                continue
            factor, const = arg
            thr = factor * _CONST[const]
            if kind == "plane":
                a, b, c, q = (_fetch(p, n, cur) for n in names)
                cols.append(_unit_dot(q - a, np.cross(c - a, b - a)) > thr)
            elif kind == "nplane":
                a, b, c, q = (_fetch(p, n, cur) for n in names)
                cols.append(_unit_dot(q - c, b - a) > thr)
            elif kind == "move":
                a, b, c = (_fetch(p, n, cur) for n in names[:3])
                a0, c0 = _fetch(p, names[0], prev), _fetch(p, names[2], prev)
                cols.append(_unit_dot((c - a) - (c0 - a0), b - a) / tpf > thr)
            elif kind == "nmove":
                a, b, c, q = (_fetch(p, n, cur) for n in names)
                a0, q0 = _fetch(p, names[0], prev), _fetch(p, names[3], prev)
                cols.append(_unit_dot((q - a) - (q0 - a0), np.cross(c - a, b - a)) / tpf > thr)
            elif kind == "fast":
                a, a0 = _fetch(p, names[0], cur), _fetch(p, names[0], prev)
                cols.append(np.linalg.norm(a - a0, axis=-1) / tpf > thr)
            else:  # pragma: no cover
                raise AssertionError(kind)
    feats = np.stack(cols, axis=1).astype(np.float32).mean(axis=0)
    return feats.astype(np.float32)
