"""Streaming measurements on hand-built curves and clips."""
import numpy as np
import pytest

from core.eval.streaming import (beat_realign, drift_blocks, foot_skating, joint_limit_violations, mean_joint_speed,
                                 reaction_time)
from core.motion.skeleton import REST_OFFSETS, rest_joints


def standing(T):
    base = rest_joints(REST_OFFSETS)
    base[:, 1] -= base[:, 1].min()  # toes on the floor
    return np.repeat(base[None], T, axis=0)


def test_mean_joint_speed():
    j = standing(10)
    j[:, :, 0] += 0.01 * np.arange(10)[:, None]
    np.testing.assert_allclose(mean_joint_speed(j), 0.3)  # 1 cm/frame at 30 fps


def test_reaction_time_stop_and_start():
    # Stop: 1 m/s, muted at 60, linear to 0 at 85: below 0.1 once t - 60 > 22.5 -> 23 frames.
    s = np.ones(200)
    s[60:86] = 1 - (np.arange(60, 86) - 60) / 25
    s[86:] = 0
    assert reaction_time(s, 60, "stop") == 23
    # Start: still until 100, ramp to 1 at 125: above 0.5 once t - 100 > 12.5 -> 13 frames
    # (level = median of the rest of the clip = 1).
    s = np.zeros(300)
    s[100:126] = (np.arange(100, 126) - 100) / 25
    s[126:] = 1
    assert reaction_time(s, 100, "start") == 13
    assert reaction_time(np.ones(100), 50, "stop") is None  # never stops
    with pytest.raises(ValueError):
        reaction_time(np.ones(10), 20)


def test_reaction_time_ignores_a_short_dip():
    s = np.ones(200)
    s[70:73] = 0.0  # a beat-like instant of stillness, shorter than the 0.25 s hold
    s[120:] = 0.0
    assert reaction_time(s, 60, "stop") == 60


def test_beat_realign():
    # Step curve cos(2π(t+½)/21) over 168 = 8·21 steps: smoothed minima exactly at 10 + 21k.
    t = np.arange(168)
    step = 0.01 * (1 + 0.5 * np.cos(2 * np.pi * (t + 0.5) / 21))
    j = standing(169)
    j[:, :, 0] += np.concatenate([[0.0], np.cumsum(step)])[:, None]
    # Beats after the switch at 40: 45 (7 from 52), 60 (8 from 52), 73, 94 (on motion beats).
    # Motion beats after 40: 52, 73, 94, 115, 136, 157.
    assert beat_realign(j, [30, 45, 60, 73, 94, 115], 40) == 2  # 73, 94, 115 on beats; 45 and 60 passed
    assert beat_realign(j, [52, 73], 40, run=2) == 0
    assert beat_realign(j, [52, 73], 40) is None  # 94 is on no beat: no run of three
    assert beat_realign(j, [45, 60, 66], 40) is None
    # Half time: beats every 10.5 frames from 41.5, motion beats on every other one.
    half = np.round(41.5 + 10.5 * np.arange(12)).astype(int)
    assert beat_realign(j, half, 40) == 1  # 52 is the second beat
    assert beat_realign(j, half + 5, 40) is None  # the same grid half a beat off: never aligned


def test_foot_skating_share():
    j = standing(30)
    assert foot_skating(j) == 0.0
    j[:, :, 0] += 0.02 * np.arange(30)[:, None]  # 0.6 m/s: both feet slide in every frame but the last
    assert foot_skating(j) == pytest.approx(29 / 30)
    assert foot_skating(standing(30) + [0, 0.5, 0]) is None  # floating


def test_drift_blocks():
    j = standing(90)
    j[45:, :, 1] += 0.6  # second block: everything 0.6 m higher (pelvis ~1.5 m, over the limit)
    blocks = drift_blocks(j, block_s=1.5)
    assert [b["start_s"] for b in blocks] == [0.0, 1.5]
    assert blocks[0]["pct_within_limits"] == 100.0 and blocks[0]["foot_skating"] == 0.0
    assert blocks[1]["root_height_mean"] == pytest.approx(blocks[0]["root_height_mean"] + 0.6)
    assert blocks[1]["pct_within_limits"] < 5.0 and blocks[1]["foot_skating"] is None


def _rot_x(deg):
    a = np.radians(deg)
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def test_joint_limits_flag_broken_poses_only():
    from core.motion.skeleton import JOINT_INDEX

    R = np.tile(np.eye(3), (5, 22, 1, 1))
    R[1, JOINT_INDEX["left_knee"]] = _rot_x(120.0)  # a deep knee bend: fine
    R[2, JOINT_INDEX["left_knee"]] = _rot_x(-30.0)  # the knee bent backwards
    R[3, JOINT_INDEX["spine2"]] = _rot_x(80.0)  # the torso folded beyond a spine's range
    R[4, JOINT_INDEX["left_shoulder"]] = _rot_x(170.0)  # shoulders are not limited
    bad = joint_limit_violations(R)
    assert bad.any(axis=1).tolist() == [False, False, True, True, False]
    assert bad[2, JOINT_INDEX["left_knee"]] and bad[3, JOINT_INDEX["spine2"]]
    with pytest.raises(ValueError, match="rotations must be"):
        joint_limit_violations(np.zeros((3, 21, 3, 3)))


def test_corpus_motion_stays_inside_the_joint_limits():
    from core.data.choreo import Annotations, choreograph, random_dancer
    from core.data.synth import random_spec, synthesize_track

    for seed in (3, 4):  # the whole 60-minute corpus: 0 of 109 k frames outside
        ann = Annotations.from_track(synthesize_track(random_spec(seed, 12.0)))
        motion = choreograph(ann, random_dancer(seed), seed=seed).motion
        assert not joint_limit_violations(motion.rotations).any()


def test_drift_blocks_with_rotations_and_travel():
    from core.motion.skeleton import JOINT_INDEX

    j = standing(90)
    j[45:, :, 0] += np.linspace(0.0, 4.4, 45)[:, None]  # walks 4.4 m away: travel, reported, not a body limit
    R = np.tile(np.eye(3), (90, 22, 1, 1))
    R[30:45, JOINT_INDEX["right_knee"]] = _rot_x(-40.0)
    blocks = drift_blocks(j, block_s=1.5, rotations=R)
    assert blocks[0]["pct_within_joint_limits"] == pytest.approx(100 * 30 / 45)
    assert blocks[0]["pct_within_limits"] == pytest.approx(100 * 30 / 45)
    assert blocks[0]["worst_joint"] == "right_knee"
    assert blocks[1]["pct_within_limits"] == 100.0 and blocks[1]["worst_joint"] is None
    assert blocks[1]["pct_within_radius"] == pytest.approx(100 * 31 / 45) and blocks[1]["root_radius_max"] > 4.3
