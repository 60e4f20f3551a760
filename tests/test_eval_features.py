"""Kinetic and manual features against values derived by hand (see each test's comment)."""
import numpy as np
import pytest

from core.eval.features import HUMERUS_LENGTH, kinetic_features, manual_features

FT = 1 / 60  # the reference's kinetic frame time


def _clip(T, J, fn):
    p = np.zeros((T, J, 3))
    for t in range(T):
        p[t, :] = fn(t)
    return p


def test_kinetic_layout_and_dims():
    p = np.random.default_rng(0).normal(size=(10, 22, 3))
    assert kinetic_features(p).shape == (66,)
    assert kinetic_features(np.random.default_rng(0).normal(size=(10, 24, 3))).shape == (72,)
    assert kinetic_features(p).dtype == np.float32


def test_kinetic_still_joint_spends_energy_only_with_the_bracket_quirk():
    # v2 = 0, v1 = c - c/ft = -59 c, acc = (v2 - v1)/ft = 59*60*c = 3540 c for every window.
    c = np.array([0.1, 0.2, 0.3])
    p = _clip(8, 22, lambda t: c)
    f = kinetic_features(p).reshape(22, 3)
    assert np.allclose(f[:, :2], 0.0)
    assert np.allclose(f[:, 2], 3540.0 * np.linalg.norm(c), rtol=1e-5)
    assert np.allclose(kinetic_features(p, accel_bracket_quirk=False), 0.0)


def test_kinetic_constant_velocity_by_hand():
    # p[t] = (0.01 t, 0.02 t, 0): every window velocity = (0.6, 1.2, 0) m/s at ft = 1/60
    # -> horizontal energy 0.36, vertical 1.44. Quirk acceleration = 3540 p[k] (p[k-1] = p[k] - u),
    # window means of k over k in [i-2, i+2] ∩ [1, 4] for i = 1..5: 2, 2.5, 2.5, 3, 3.5 -> mean 2.7,
    # so expenditure = 3540 * 0.01 * sqrt(5) * 2.7. Without the quirk: 0.
    p = _clip(6, 22, lambda t: (0.01 * t, 0.02 * t, 0.0))
    f = kinetic_features(p).reshape(22, 3)
    assert np.allclose(f[:, 0], 0.36, rtol=1e-5)
    assert np.allclose(f[:, 1], 1.44, rtol=1e-5)
    assert np.allclose(f[:, 2], 3540 * 0.01 * np.sqrt(5) * 2.7, rtol=1e-5)
    assert np.allclose(kinetic_features(p, accel_bracket_quirk=False).reshape(22, 3)[:, 2], 0.0, atol=1e-3)


def test_kinetic_constant_acceleration_without_quirk_by_hand():
    # p[t] = a t²/2 in x, a = 1e-3 m/frame²: second difference a -> |acc| = a/ft² = 3.6.
    # Displacements a(k - 1/2); clamped window means for i = 1..5: a*(1.5, 2, 2.5, 3, 3.5), so
    # KE_h = (a/ft)² * (2.25 + 4 + 6.25 + 9 + 12.25)/5 = 3600 a² * 6.75.
    a = 1e-3
    p = _clip(6, 24, lambda t: (0.5 * a * t * t, 0.0, 0.0))
    f = kinetic_features(p, accel_bracket_quirk=False).reshape(24, 3)
    assert np.allclose(f[:, 0], 3600 * a * a * 6.75, rtol=1e-5)
    assert np.allclose(f[:, 1], 0.0)
    assert np.allclose(f[:, 2], 3.6, rtol=1e-5)


def test_kinetic_rejects_bad_shapes():
    with pytest.raises(ValueError, match="22\\|24"):
        kinetic_features(np.zeros((10, 21, 3)))
    with pytest.raises(ValueError, match="at least 3 frames"):
        kinetic_features(np.zeros((2, 22, 3)))


# A hand-built stick figure (y up, faces +z, left = +x): left arm straight out, right elbow bent 90°
# with the forearm up, legs straight down, feet flat with toes forward.
POSE = {
    0: (0, 1.0, 0), 1: (0.1, 0.9, 0), 2: (-0.1, 0.9, 0), 3: (0, 1.1, 0), 4: (0.1, 0.5, 0), 5: (-0.1, 0.5, 0),
    6: (0, 1.2, 0), 7: (0.1, 0.1, 0), 8: (-0.1, 0.1, 0), 9: (0, 1.3, 0), 10: (0.1, 0.0, 0.15), 11: (-0.1, 0.0, 0.15),
    12: (0, 1.5, 0), 13: (0.08, 1.45, 0), 14: (-0.08, 1.45, 0), 15: (0, 1.65, 0), 16: (0.2, 1.45, 0),
    17: (-0.2, 1.45, 0), 18: (0.45, 1.45, 0), 19: (-0.45, 1.45, 0), 20: (0.7, 1.45, 0), 21: (-0.45, 1.70, 0),
}
# Worked by hand (hl = 0.2568, sw = 0.3908, hw = 0.1192):
#  2: (rwrist - neck)·ŷ = 0.20 > 0.2 hl            -> 1;   3: lwrist 0.05 below the neck   -> 0
#  6: right elbow angle 90° in (0, 110)              -> 1;   7: left elbow 180°              -> 0
#  8: (rwrist - lwrist)·(-x̂) = 1.15 > 2.5 sw = 0.977 -> 1
# 14: n = (ltoes-root)×(lhip-root) = (.015,.015,.09); (rankle-root)·n̂ = -0.162  -> 0
# 15: n = (.015,-.015,-.09); (lankle-root)·n̂ = +0.162 > 0.38 hl = 0.098          -> 1
# 16/17: ankles 0.1 above y_min = 0 < 1.2 hl -> 0;  18: feet 0.2 apart < 2.1 hw = 0.250 -> 0
# 19/20: knees straight (180°) -> 0;  23/24: upper arms at 90° to root-neck, in (25, 180) -> 1
# 25/26: thighs parallel to the spine-down direction (0°) -> 0;  27: root in the feet-neck plane -> 0
# 28: spine vertical (180° to +y) -> 0;  29/30: wrists far above y_min -> 0; velocity tests -> 0
STATIC_EXPECTED = {2, 6, 8, 15, 23, 24}


def _pose_clip(T, wrist_dy=0.0):
    p = np.array([POSE[j] for j in range(22)], dtype=np.float64)
    clip = np.repeat(p[None], T, axis=0)
    clip[:, 21, 1] += wrist_dy * np.arange(T)
    return clip


def test_manual_features_of_a_hand_built_pose():
    f = manual_features(_pose_clip(2))
    assert f.shape == (32,) and f.dtype == np.float32
    expected = np.array([1.0 if i in STATIC_EXPECTED else 0.0 for i in range(32)])
    np.testing.assert_array_equal(f, expected)


def test_manual_velocity_tests_use_the_fixed_120hz_frame_time_and_ignore_f_move_j4():
    # The right wrist rises 6 mm per frame. fast(rwrist): 0.006 * 120 = 0.72 > 2.5 hl = 0.642 -> 1
    # (at the true 1/30 s it would be 0.18 -> 0). move(rwrist, root, lwrist, root): the lwrist
    # moves 6 mm down relative to the rwrist; along (root - rwrist)^ that is 0.006*0.706/0.837
    # = 5.06 mm -> 0.607 m/s > 1.4 hl = 0.360 -> feature 10 = 1. Feature 4, written
    # move(belly, chest, chest, rwrist), never looks at the wrist (the j4 quirk) -> stays 0.
    f = manual_features(_pose_clip(3, wrist_dy=0.006))
    expected = np.array([1.0 if i in STATIC_EXPECTED | {10, 12} else 0.0 for i in range(32)])
    np.testing.assert_array_equal(f, expected)
    assert 0.005 * 120 < 2.5 * HUMERUS_LENGTH < 0.006 * 120
    assert manual_features(_pose_clip(3, wrist_dy=0.005))[12] == 0.0
    assert manual_features(_pose_clip(3, wrist_dy=0.006), time_per_frame=1 / 30)[12] == 0.0


def test_manual_features_average_over_frames():
    clip = _pose_clip(5)
    clip[3:, 21] = (-0.45, 1.45, 0.25)  # forearm forward from frame 3: elbow still 90°, wrist below neck
    f = manual_features(clip)
    # test 2 (rwrist above neck) holds in frames 1, 2 and not 3, 4 -> 0.5 (frame 3's jump is fast)
    assert f[2] == 0.5
    assert f[6] == 1.0
