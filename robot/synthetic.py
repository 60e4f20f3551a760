"""A synthetic, dance-like SMPL clip made by forward kinematics of sinusoidal joint
rotations (for tests and the benchmark; no dataset needed).

The legs bounce in a planted squat (hip -a, knee +2a, ankle -a keeps the feet flat and on
the floor), one foot at a time lifts on alternate beats, the pelvis sways and turns, the
spine twists, the arms swing and the elbows pump. Tempo 120 BPM by default.
"""
from __future__ import annotations

import numpy as np

from core.motion.fk import forward_kinematics
from core.motion.io import Motion
from core.motion.rotations import axis_angle_to_matrix
from core.motion.skeleton import FOOT_JOINTS, JOINT_INDEX as J, rest_offsets


def dance_motion(seconds: float = 4.0, fps: int = 30, bpm: float = 120.0, height: float | None = None,
                 amplitude: float = 1.0, seed: int = 0, planted: bool = False) -> Motion:
    """A ``core.motion.io.Motion`` of ``seconds`` at ``fps`` (y up, faces +z, floor y = 0).

    ``planted=True``: no pelvis travel or turn, so the standing foot does not slide (the
    human clip has no foot slip of its own; for testing the robot's)."""
    rng = np.random.default_rng(seed)
    T = max(2, int(round(seconds * fps)))
    t = np.arange(T) / fps
    w = 2 * np.pi * bpm / 60.0  # one cycle per beat
    ph = rng.uniform(0, 2 * np.pi, 8)
    A = amplitude
    aa = np.zeros((T, 22, 3))
    bounce = A * 0.25 * (0.5 - 0.5 * np.cos(w * t))  # squat angle, 0..0.25 rad
    lift = A * 0.5 * np.clip(np.sin(w * t / 2), 0, None) ** 2  # left foot lift, alternating beats
    lift_r = A * 0.5 * np.clip(-np.sin(w * t / 2), 0, None) ** 2
    for hip, knee, ankle, extra in ((J["left_hip"], J["left_knee"], J["left_ankle"], lift),
                                    (J["right_hip"], J["right_knee"], J["right_ankle"], lift_r)):
        aa[:, hip, 0] = -(bounce + extra)
        aa[:, knee, 0] = 2 * bounce + 1.6 * extra
        aa[:, ankle, 0] = -bounce
    # pelvis turn and sway, spine twist, head nod
    yaw = 0.0 if planted else A * 0.35 * np.sin(w * t / 4 + ph[0])
    aa[:, 0, 1] = yaw
    aa[:, 0, 2] = 0.0 if planted else A * 0.05 * np.sin(w * t / 2 + ph[1])
    aa[:, J["spine1"], 1] = A * 0.15 * np.sin(w * t / 2 + ph[2])
    aa[:, J["spine3"], 0] = A * 0.1 * np.sin(w * t + ph[3])
    aa[:, J["head"], 0] = A * 0.2 * np.sin(w * t)
    # arms: lowered from the T-pose, swinging; elbows pumping
    for side, sgn, p in (("left", 1.0, ph[4]), ("right", -1.0, ph[5])):
        aa[:, J[f"{side}_shoulder"], 2] = -sgn * (0.9 + A * 0.5 * np.sin(w * t + p))
        aa[:, J[f"{side}_shoulder"], 1] = -sgn * A * 0.4 * np.sin(w * t / 2 + p)
        aa[:, J[f"{side}_elbow"], 1] = -sgn * (0.6 + A * 0.5 * (0.5 + 0.5 * np.sin(w * t + p + 1.0)))
        aa[:, J[f"{side}_wrist"], 0] = A * 0.3 * np.sin(w * t + p)
    rotations = axis_angle_to_matrix(aa).astype(np.float64)
    offsets = rest_offsets(height).astype(np.float64)
    root = np.zeros((T, 3))
    if not planted:
        root[:, 0] = A * 0.08 * np.sin(w * t / 2 + ph[6])
        root[:, 2] = A * 0.05 * np.sin(w * t / 4 + ph[7])
    joints = forward_kinematics(rotations, root, offsets)
    # Put the lowest foot joint of each frame on the floor (the squat lowers the pelvis).
    root[:, 1] -= joints[:, list(FOOT_JOINTS), 1].min(axis=1)
    return Motion(rotations=rotations, root=root, offsets=offsets, fps=fps,
                  meta={"source": "robot.synthetic.dance_motion", "seconds": seconds, "bpm": bpm, "seed": seed})
