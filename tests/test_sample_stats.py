"""KID, the clip bootstrap (core/eval/sample_stats.py) and the movement figures (core/eval/movement.py)."""
import numpy as np
import pytest

from core.eval.movement import movement_stats
from core.eval.sample_stats import bootstrap, kid


def test_kid_is_unbiased_near_zero_for_one_distribution_and_grows_with_a_shift():
    rng = np.random.default_rng(0)
    same = [kid(rng.normal(size=(60, 8)), rng.normal(size=(80, 8))) for _ in range(20)]
    assert abs(np.mean(same)) < 0.02
    shifted = kid(rng.normal(0.7, 1.0, size=(60, 8)), rng.normal(size=(80, 8)))
    assert shifted > 10 * max(abs(np.mean(same)), 1e-3)
    with pytest.raises(ValueError, match="at least two samples"):
        kid(np.zeros((1, 3)), np.zeros((5, 3)))


def test_bootstrap_resamples_clips_and_brackets_the_statistic():
    rng = np.random.default_rng(1)
    feats = rng.normal(2.0, 1.0, size=(120, 1))
    groups = np.repeat(np.arange(40), 3)
    iv = bootstrap(lambda f: float(f.mean()), feats, groups, n_boot=300, seed=0)
    assert iv["lo"] < feats.mean() < iv["hi"] and iv["hi"] - iv["lo"] < 0.8
    assert bootstrap(lambda f: float(f.mean()), feats, np.zeros(120), n_boot=10) is None  # one clip: no interval


def test_movement_of_a_body_that_only_travels_is_zero_and_a_waving_hand_counts():
    T = 90
    j = np.tile(np.linspace(0, 1, 22)[:, None] * np.array([0.0, 1.0, 0.0]), (T, 1, 1))
    travel = j + np.linspace(0, 3, T)[:, None, None] * np.array([1.0, 0.0, 0.0])
    m = movement_stats(travel)
    assert m["joint_speed"] < 1e-9 and m["pose_spread"] < 1e-9
    wave = travel.copy()
    wave[:, 20, 1] += 0.4 * np.sin(np.linspace(0, 6 * np.pi, T))
    w = movement_stats(wave)
    assert w["joint_speed"] > 0 and w["foot_speed"] < 1e-9 and 0.6 < w["hand_range"] < 0.85
    with pytest.raises(ValueError, match="too short"):
        movement_stats(j[:2])
