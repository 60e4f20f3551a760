import numpy as np
import pytest

from core.motion.rep272 import FEATURE_DIM, SL_POS
from core.motion.smoothing import OneEuroPose


def pose_stream(T, speed_mps, jitter_m, seed=0):
    """Frames whose local joint positions move at ``speed_mps`` along x plus white jitter."""
    rng = np.random.default_rng(seed)
    f = np.zeros((T, FEATURE_DIM))
    pos = np.zeros((T, 22, 3))
    pos[:, :, 0] = (np.arange(T) * speed_mps / 30.0)[:, None]
    pos += jitter_m * rng.standard_normal(pos.shape)
    f[:, SL_POS] = pos.reshape(T, -1)
    return f


def speed(f):
    p = f[:, SL_POS].reshape(len(f), 22, 3)
    return np.linalg.norm(np.diff(p, axis=0), axis=-1).mean() * 30


def test_jitter_at_rest_is_removed_and_a_constant_pose_is_kept():
    f = pose_stream(300, 0.0, 0.0005)
    sm = OneEuroPose()
    out = np.stack([sm.step(x) for x in f])
    assert speed(out[30:]) < 0.4 * speed(f[30:])
    still = np.tile(np.linspace(-1, 1, FEATURE_DIM), (20, 1))
    sm.reset()
    assert np.allclose(np.stack([sm.step(x) for x in still]), still)


def test_dancing_speed_passes_with_under_a_frame_of_lag():
    f = pose_stream(120, 0.3, 0.0)
    sm = OneEuroPose()
    out = np.stack([sm.step(x) for x in f])
    lag_frames = (f[-1, SL_POS][0] - out[-1, SL_POS][0]) / (0.3 / 30)
    assert 0 <= lag_frames < 1.0
    assert speed(out[60:]) == pytest.approx(0.3, rel=0.02)


def test_causal_and_resettable():
    f = pose_stream(60, 0.1, 0.001)
    g = f.copy()
    g[40:] += 1.0  # a different future
    a, b = OneEuroPose(), OneEuroPose()
    oa = np.stack([a.step(x) for x in f])
    ob = np.stack([b.step(x) for x in g])
    assert np.array_equal(oa[:40], ob[:40])
    a.reset()
    assert np.array_equal(a.step(f[7]), f[7])  # after reset the first frame passes unchanged


def test_bad_input():
    with pytest.raises(ValueError, match="272"):
        OneEuroPose().step(np.zeros(10))
    with pytest.raises(ValueError):
        OneEuroPose(min_cutoff_hz=0)
