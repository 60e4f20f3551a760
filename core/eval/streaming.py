"""Measurements of the live engine's behaviour from its recorded joints (y up, metres, 30 fps):
how fast it stops after a mute and restarts after a resume, how many beats it takes to follow a
tempo switch, and whether a long session drifts.

These are this project's own measurements (no reference implementation); motion beats follow
Bailando's definition (``core.eval.metrics.motion_beats``) so that they agree with BAS.
"""
from __future__ import annotations

import numpy as np

from core.eval.metrics import L_ANKLE, L_TOE, R_ANKLE, R_TOE, motion_beats
from core.motion.speed import joint_positions, mean_joint_speed
from core.timebase import FPS


def reaction_time(speed: np.ndarray, event_frame: int, kind: str = "stop", level: float | None = None,
                  thresh: float | None = None, fps: int = FPS, hold_s: float = 0.25) -> int | None:
    """Frames from ``event_frame`` until the motion has reacted, or None if it never does.

    kind="stop" (after a mute): the first frame f ≥ event from which ``speed`` stays below
    ``thresh · level`` for ``hold_s`` seconds (default thresh 0.1). kind="start" (after a
    resume): the first such frame from which it stays above ``thresh · level`` (default 0.5).
    ``level`` is the dancing level; by default the median speed over the 2 s before the event
    for "stop", and over the whole rest of the clip after the event for "start". The hold keeps
    a single slow instant of dancing (every motion beat is a speed minimum) from counting.
    """
    s = np.asarray(speed, dtype=np.float64).reshape(-1)
    e = int(event_frame)
    if not 0 <= e < len(s):
        raise ValueError(f"event_frame {e} is outside the curve's {len(s)} frames")
    if kind not in ("stop", "start"):
        raise ValueError(f"kind must be 'stop' or 'start', got {kind!r}")
    if thresh is None:
        thresh = 0.1 if kind == "stop" else 0.5
    if level is None:
        ref = s[max(0, e - 2 * fps):e] if kind == "stop" else s[e:]
        if ref.size == 0:
            raise ValueError("no frames to take the dancing level from; pass level=")
        level = float(np.median(ref))
    if not level > 0:
        raise ValueError(f"the dancing level must be > 0, got {level}")
    limit = thresh * level
    ok = s[e:] < limit if kind == "stop" else s[e:] > limit
    hold = max(1, int(round(hold_s * fps)))
    run = 0
    for i, v in enumerate(ok):
        run = run + 1 if v else 0
        if run >= hold:
            return i - hold + 1
    return None


def beat_realign(joints: np.ndarray, new_beats: np.ndarray, event_frame: int, tol: int = 3,
                 run: int = 3) -> int | None:
    """After a tempo switch at ``event_frame``: how many music beats (of ``new_beats``, frame
    indices, those >= event_frame) pass before the motion is on the new beat, i.e. the index
    of the beat nearest the first of ``run`` consecutive motion beats (after the event) that
    each lie within ±``tol`` frames of a new beat. 0 = on the beat from the first motion beat;
    None = never (or too few beats or motion beats after the event).

    Counted from the motion beats, not the music's: dancers take fast music in half time
    (the corpus choreography does above 135 bpm), and Bailando's smoothing of the speed curve
    (σ = 5 frames) leaves no minimum per beat above ~4 Hz anyway, so "a motion beat at every
    music beat" would fail the ground truth itself. At fast tempi ±3 frames covers much of a
    beat, so a run of chance hits is likely; compare with the same count against the new
    beats shifted by half a beat (``core.eval.responsiveness.responsiveness`` reports both)."""
    beats = np.sort(np.asarray(new_beats, dtype=np.int64).reshape(-1))
    beats = beats[beats >= int(event_frame)]
    mb, _ = motion_beats(joint_positions(joints))
    mb = mb[mb >= int(event_frame)]
    if beats.size == 0 or mb.size < run:
        return None
    dist = np.abs(mb[:, None] - beats[None, :])
    on = dist.min(axis=1) <= tol
    for i in range(len(mb) - run + 1):
        if on[i:i + run].all():
            return int(np.argmin(dist[i]))
    return None


def foot_skating(joints: np.ndarray, fps: int = FPS, toe_height: float = 0.05, ankle_height: float = 0.08,
                 slide_speed: float = 0.3) -> float | None:
    """Share of foot-contact frames in which the foot slides, both feet pooled. A foot is in
    contact when its toe is at most ``toe_height`` and its ankle at most ``ankle_height`` above
    the floor y = 0 (not re-grounded, unlike Lodge's FSR); it slides when the horizontal speed
    (norm of x, z; forward difference) of its toe or ankle exceeds ``slide_speed`` m/s (0.3 m/s =
    Lodge's 0.01 m per frame at 30 fps). None when no foot ever touches the floor."""
    p = joint_positions(joints)
    v = np.zeros((len(p), 4))
    idx = [L_ANKLE, L_TOE, R_ANKLE, R_TOE]
    v[:-1] = np.linalg.norm(p[1:, idx][..., [0, 2]] - p[:-1, idx][..., [0, 2]], axis=-1) * fps
    n_contact = n_slide = 0
    for ankle, toe, cols in ((L_ANKLE, L_TOE, [0, 1]), (R_ANKLE, R_TOE, [2, 3])):
        contact = (p[:, toe, 1] <= toe_height) & (p[:, ankle, 1] <= ankle_height)
        n_contact += int(contact.sum())
        n_slide += int((contact & np.any(v[:, cols] > slide_speed, axis=1)).sum())
    return None if n_contact == 0 else n_slide / n_contact


DEFAULT_LIMITS = {
    "root_height": (0.4, 1.4),  # m: pelvis between a deep squat and a jump
    "max_speed": 6.0,  # m/s, mean joint speed
    "min_joint_height": -0.05,  # m: nothing sinks more than 5 cm into the floor
    "max_root_radius": 3.0,  # m from the first frame's root, horizontally (travel: reported, not a body limit)
}

# Range of motion per joint, as the largest rotation (degrees, axis-angle magnitude) away from the
# SMPL T-pose that a human joint can take: generous round figures from clinical range-of-motion
# tables, so that only a broken pose fails (the corpus's motion stays far inside every one; see
# tests/test_eval_streaming.py). None = not limited (the root's orientation, the shoulders'
# ball joints whose T-pose reference makes every arm pose a large angle).
JOINT_ANGLE_LIMITS_DEG: dict[str, float | None] = {
    "pelvis": None, "left_hip": 130.0, "right_hip": 130.0, "spine1": 60.0, "left_knee": 160.0,
    "right_knee": 160.0, "spine2": 60.0, "left_ankle": 70.0, "right_ankle": 70.0, "spine3": 60.0,
    "left_foot": 60.0, "right_foot": 60.0, "neck": 70.0, "left_collar": 45.0, "right_collar": 45.0,
    "head": 80.0, "left_shoulder": None, "right_shoulder": None, "left_elbow": 160.0, "right_elbow": 160.0,
    "left_wrist": 90.0, "right_wrist": 90.0,
}
# Hinges that must not bend backwards (hyper-extension), as (joint, axis, sign of flexion): the
# knees flex about +x; the left elbow about -y, the right about +y (SMPL's T-pose frames).
HINGES: tuple[tuple[str, int, float], ...] = (("left_knee", 0, 1.0), ("right_knee", 0, 1.0),
                                               ("left_elbow", 1, -1.0), ("right_elbow", 1, 1.0))
HYPEREXTENSION_DEG = 15.0


def joint_limit_violations(rotations: np.ndarray) -> np.ndarray:
    """(T, 22) bool: joint j of frame t is outside its range of motion (``JOINT_ANGLE_LIMITS_DEG``)
    or a hinge of ``HINGES`` bends backwards by more than ``HYPEREXTENSION_DEG``. ``rotations``:
    (T, 22, 3, 3) parent-relative rotations."""
    from core.motion.rotations import matrix_to_axis_angle
    from core.motion.skeleton import JOINT_INDEX, JOINT_NAMES

    R = np.asarray(rotations, dtype=np.float64)
    if R.ndim != 4 or R.shape[1:] != (len(JOINT_NAMES), 3, 3):
        raise ValueError(f"rotations must be (T, {len(JOINT_NAMES)}, 3, 3), got {R.shape}")
    aa = np.degrees(np.asarray(matrix_to_axis_angle(R)))
    limit = np.array([np.inf if JOINT_ANGLE_LIMITS_DEG[n] is None else JOINT_ANGLE_LIMITS_DEG[n]
                      for n in JOINT_NAMES])
    bad = np.linalg.norm(aa, axis=-1) > limit
    for name, axis, sign in HINGES:
        j = JOINT_INDEX[name]
        bad[:, j] |= sign * aa[:, j, axis] < -HYPEREXTENSION_DEG
    return bad


def drift_blocks(joints: np.ndarray, block_s: float = 300.0, fps: int = FPS,
                 limits: dict | None = None, rotations: np.ndarray | None = None) -> list[dict]:
    """Per consecutive block of ``block_s`` seconds (the last one may be shorter): start_s, end_s,
    root_height_mean/std, speed_mean/p95 (m/s, mean joint speed), foot_skating (share, or None),
    min_joint_height, root_radius_max (horizontal distance of the root from where the session
    started), pct_within_radius (frames within ``max_root_radius`` of the start) and
    pct_within_limits: the % of frames whose body is within ``limits`` (``DEFAULT_LIMITS`` for
    missing keys): root height, speed, lowest joint and, with ``rotations`` (T, 22, 3, 3), every
    joint inside its range of motion (``joint_limit_violations``; then also
    pct_within_joint_limits and the joint most often outside, ``worst_joint``). Travel is not a
    body limit: a dancer may cross the stage (the studio's camera follows)."""
    from core.motion.skeleton import JOINT_NAMES

    p = joint_positions(joints)
    lim = dict(DEFAULT_LIMITS, **(limits or {}))
    speed = mean_joint_speed(p, fps)
    root_y = p[:, 0, 1]
    lowest = p[:, :, 1].min(axis=1)
    radius = np.linalg.norm(p[:, 0, [0, 2]] - p[0, 0, [0, 2]], axis=-1)
    lo, hi = lim["root_height"]
    within = (root_y >= lo) & (root_y <= hi) & (speed <= lim["max_speed"]) & (lowest >= lim["min_joint_height"])
    bad_joints = None
    if rotations is not None:
        if len(rotations) != len(p):
            raise ValueError(f"rotations has {len(rotations)} frames, joints {len(p)}")
        bad_joints = joint_limit_violations(rotations)
        within &= ~bad_joints.any(axis=1)
    n = max(1, int(round(block_s * fps)))
    out = []
    for a in range(0, len(p), n):
        b = min(len(p), a + n)
        sl = slice(a, b)
        out.append({
            "start_s": a / fps, "end_s": b / fps,
            "root_height_mean": float(root_y[sl].mean()), "root_height_std": float(root_y[sl].std()),
            "speed_mean": float(speed[sl].mean()), "speed_p95": float(np.percentile(speed[sl], 95)),
            "foot_skating": foot_skating(p[sl], fps) if b - a >= 2 else None,
            "min_joint_height": float(lowest[sl].min()),
            "root_radius_max": float(radius[sl].max()),
            "pct_within_radius": float(100.0 * (radius[sl] <= lim["max_root_radius"]).mean()),
            "pct_within_limits": float(100.0 * within[sl].mean()),
        })
        if bad_joints is not None:
            per_joint = bad_joints[sl].mean(axis=0)
            out[-1]["pct_within_joint_limits"] = float(100.0 * (~bad_joints[sl].any(axis=1)).mean())
            out[-1]["worst_joint"] = JOINT_NAMES[int(per_joint.argmax())] if per_joint.max() > 0 else None
    return out
