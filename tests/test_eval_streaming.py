"""Streaming measurements on hand-built curves and clips."""
import numpy as np
import pytest

from core.eval.streaming import beat_realign, drift_blocks, foot_skating, mean_joint_speed, reaction_time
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
