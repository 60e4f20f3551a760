"""FID, diversity, BAS, FSR and PFC against values worked out by hand."""
import numpy as np
import pytest

from core.eval import metrics as M


def _cross_set(mean, var_x, var_y):
    # (m ± a, m_y), (m_x, m_y ± b): sample mean m, ddof=1 variances 2a²/3 and 2b²/3, covariance 0.
    a, b = np.sqrt(1.5 * var_x), np.sqrt(1.5 * var_y)
    mx, my = mean
    return np.array([[mx + a, my], [mx - a, my], [mx, my + b], [mx, my - b]])


def test_fid_of_gaussians_with_known_moments():
    assert M.frechet_distance(np.array([[2.0], [4.0]]), np.array([[-1.0], [1.0]])) == pytest.approx(9.0, rel=1e-6)
    # Diagonal covs: |(1,2)|² + (√4 - √1)² + (√1 - √9)² = 5 + 1 + 4.
    a = _cross_set((1, 2), 4, 1)
    b = _cross_set((0, 0), 1, 9)
    assert M.frechet_distance(a, b) == pytest.approx(10.0, rel=1e-6)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s], [s, c]])
    assert M.frechet_distance(a @ R.T, b @ R.T) == pytest.approx(10.0, rel=1e-6)  # rotation-invariant
    assert M.frechet_distance(a, a) == pytest.approx(0.0, abs=1e-6)


def test_fid_needs_two_clips():
    with pytest.raises(ValueError, match="two clips"):
        M.frechet_distance(np.ones((1, 3)), np.ones((4, 3)))


def test_diversity_of_three_points():
    assert M.average_pairwise_distance(np.array([[0, 0], [3, 0], [0, 4.0]])) == pytest.approx(4.0)
    with pytest.raises(ValueError, match="two clips"):
        M.average_pairwise_distance(np.ones((1, 2)))


def test_quantized_metrics_normalise_by_gt():
    # GT square (0|2)x(0|2): mean 1, population std 1 -> (±1, ±1): 4 sides of 2 and 2 diagonals 2√2.
    gt = np.array([[0, 0], [2, 0], [0, 2], [2, 2.0]])
    pred = gt + 1.0  # -> (0|2)²: same spread, mean shifted by (1, 1) -> FID = 2
    r = M.quantized_metrics(pred, pred, gt, gt)
    assert r["div_k_gt"] == pytest.approx((4 * 2 + 2 * 2 * np.sqrt(2)) / 6, rel=1e-6)
    assert r["div_k"] == pytest.approx(r["div_k_gt"], rel=1e-6)
    assert r["fid_k"] == pytest.approx(2.0, rel=1e-6)
    # 1-D: GT (-1, 1) keeps its values (mean 0, std 1); pred (2, 4): FID = 3² + (√2 - √2)² = 9.
    r = M.quantized_metrics(np.array([[2.0], [4.0]]), np.array([[2.0], [4.0]]), np.array([[-1.0], [1.0]]), np.array([[-1.0], [1.0]]))
    assert r["fid_g"] == pytest.approx(9.0, rel=1e-6)
    assert r["div_g"] == pytest.approx(2.0) and r["div_g_gt"] == pytest.approx(2.0)


def test_beat_align_score_by_hand():
    # music 10 -> nearest motion beat 10 (1); music 20 -> 24: exp(-16/18).
    assert M.beat_align_score([10, 20], [10, 24]) == pytest.approx((1 + np.exp(-16 / 18)) / 2, abs=1e-9)
    with pytest.raises(ValueError, match="no motion beats"):
        M.beat_align_score([10], [])


def _cosine_speed_clip():
    # Per-frame step s[t] = 0.01 (1 + 0.5 cos(2π (t + 0.5) / 41)), t = 0..81, for every joint.
    # scipy's "reflect" mirrors about t = -0.5 and t = 81.5 = 2*41 - 0.5, where this cosine is
    # symmetric, so the smoothed curve is an exactly scaled cosine with minima at t + 0.5 = 20.5, 61.5.
    t = np.arange(82)
    s = 0.01 * (1 + 0.5 * np.cos(2 * np.pi * (t + 0.5) / 41))
    x = np.concatenate([[0.0], np.cumsum(s)])
    j = np.zeros((83, 22, 3))
    j[:, :, 0] = x[:, None]
    return j


def test_motion_beats_are_the_smoothed_speed_minima():
    beats, length = M.motion_beats(_cosine_speed_clip())
    assert length == 82
    np.testing.assert_array_equal(beats, [20, 61])


def test_clip_bas_and_the_bailando_beat_cut():
    j = _cosine_speed_clip()
    bai, lodge = M.get_protocol("bailando"), M.get_protocol("lodge")
    expected = (2 + np.exp(-121 / 18)) / 3  # music 20, 61 hit; 50 is 11 frames from 61
    assert M.clip_bas(j, [20, 50, 61], bai) == pytest.approx(expected, abs=1e-9)
    # Beat 90 lies past the 82-step curve: Bailando drops it, Lodge keeps it (exp(-29²/18) ≈ 0).
    assert M.clip_bas(j, [20, 50, 61, 90], bai) == pytest.approx(expected, abs=1e-9)
    assert M.clip_bas(j, [20, 50, 61, 90], lodge) == pytest.approx((2 + np.exp(-121 / 18) + np.exp(-841 / 18)) / 4, abs=1e-9)


def test_beat_speed_profile_of_a_hit_and_of_a_glide():
    """A body that stops on every beat folds to a profile at ~0 on phase 0 (hit depth ~0); one
    gliding at a constant speed folds to all ones (hit depth 1)."""
    T, period = 121, 15
    t = np.arange(T, dtype=np.float64)
    hit = np.zeros((T, 2, 3))
    hit[:, :, 0] = (t - period / (2 * np.pi) * np.sin(2 * np.pi * t / period))[:, None]  # speed 1 - cos
    glide = np.zeros((T, 2, 3))
    glide[:, :, 0] = t[:, None]
    beats = np.arange(0, T, period)
    prof, n = M.beat_speed_profile(hit, beats)
    assert n == 8
    assert prof.argmin() == 0 and M.hit_depth(prof / n) < 0.05
    prof, n = M.beat_speed_profile(glide, beats)
    np.testing.assert_allclose(prof / n, 1.0)
    assert M.hit_depth(prof / n) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="joints"):
        M.beat_speed_profile(np.zeros((1, 2, 3)), beats)


def test_beat_stop_timing_tells_a_late_stop_from_a_missing_one():
    """Stopping 3 frames after every beat (period 15: 0.2 beats late) keeps each interval's
    stop deep but off the beat; on time it is on the beat; a glide has no stop at all. Folded,
    late and on-time stops alike give a deep profile only when they are on the beat."""
    T, period = 151, 15
    t = np.arange(T, dtype=np.float64)

    def body(shift):
        j = np.zeros((T, 2, 3))
        u = t - shift
        j[:, :, 0] = (u - period / (2 * np.pi) * np.sin(2 * np.pi * u / period))[:, None]
        return j

    beats = np.arange(0, T, period)
    on, depth = M.beat_stop_timing(body(0.0), beats)
    assert len(on) == 10 and np.abs(on).max() < 0.1 and depth.max() < 0.05
    late, depth = M.beat_stop_timing(body(3.0), beats)
    assert np.allclose(late, 0.2, atol=0.07) and depth.max() < 0.05
    s_on, s_late = M.stop_timing_summary(on, depth), M.stop_timing_summary(late, depth)
    assert s_on["stop_on_beat"] == 1.0 and s_late["stop_on_beat"] == 0.0 and s_late["stop_depth"] < 0.05
    glide = np.zeros((T, 2, 3))
    glide[:, :, 0] = t[:, None]
    _, depth = M.beat_stop_timing(glide, beats)
    assert np.allclose(depth, 1.0)
    assert M.stop_timing_summary(np.zeros(0), np.zeros(0))["stop_depth"] is None
    with pytest.raises(ValueError, match="joints"):
        M.beat_stop_timing(np.zeros((1, 2, 3)), beats)


def test_clip_without_motion_beats_is_an_error():
    frozen = np.zeros((40, 22, 3))
    with pytest.raises(ValueError, match="no motion beats"):
        M.clip_bas(frozen, [10, 20], M.get_protocol("bailando"))
    # Exactly constant speed (0.25 m steps are exact in binary): no strict minimum either. (With
    # steps like 0.01 * arange, rounding wiggles create spurious minima — in the reference too.)
    j = np.zeros((40, 22, 3))
    j[:, :, 0] = 0.25 * np.arange(40)[:, None]
    with pytest.raises(ValueError, match="no motion beats"):
        M.clip_bas(j, [10, 20], M.get_protocol("bailando"))


def _feet_clip(lx, rx, lz=None, lift_right=False, T=5):
    j = np.zeros((T, 22, 3))
    j[:, :, 1] = 1.0  # body well above the floor
    j[:, [7, 8], 1] = 0.07  # ankles 7 cm up
    j[:, [10, 11], 1] = 0.0  # toes on the floor
    if lift_right:
        j[:, 8, 1], j[:, 11, 1] = 0.3, 0.25
    j[:, [7, 10], 0] = np.asarray(lx)[:, None]
    j[:, [8, 11], 0] = np.asarray(rx)[:, None]
    if lz is not None:
        j[:, [7, 10], 2] = np.asarray(lz)[:, None]
    return j


def test_foot_skating_ratio_by_hand():
    # Left: one 3 cm step (t=1->2): |mean(vx, vz)| = 0.015 > 0.01 -> 1 of 5 contact frames.
    # Right: 5 cm steps t=0->1, 1->2 -> 2 of 5. FSR = (0.2 + 0.4) / 2.
    j = _feet_clip([0, 0, 0.03, 0.03, 0.03], [0, 0.05, 0.10, 0.10, 0.10])
    assert M.foot_skating_ratio(j) == pytest.approx((0.2, 0.4))
    # Re-grounded on the first frame's toes: lifting the whole clip changes nothing.
    assert M.foot_skating_ratio(j + [0, 0.5, 0]) == pytest.approx((0.2, 0.4))
    # QUIRK: mean of signed components — a 2 cm x step reads 0.01 (not > 0.01), and x = -z cancels.
    assert M.foot_skating_ratio(_feet_clip([0, 0.02, 0.02, 0.02, 0.02], [0] * 5))[0] == 0.0
    diag = _feet_clip([0, 0.03, 0.06, 0.09, 0.12], [0] * 5, lz=[0, -0.03, -0.06, -0.09, -0.12])
    assert M.foot_skating_ratio(diag)[0] == 0.0
    # A foot that never touches the ground has no ratio.
    assert M.foot_skating_ratio(_feet_clip([0] * 5, [0] * 5, lift_right=True))[1] is None


def _pfc_clip(root_y, feet_x):
    j = np.zeros((len(root_y), 22, 3))
    j[:, 0, 1] = root_y
    j[:, [7, 8, 10, 11], 0] = np.asarray(feet_x)[:, None]
    return j


def test_pfc_by_hand():
    # Constant upward root acceleration -> normalised 1; all feet 1 cm/frame -> 1e-4 -> x10000 = 1.
    t = np.arange(5.0)
    assert M.physical_foot_contact(_pfc_clip(0.0005 * t**2, 0.01 * t)) * M.PFC_SCALE == pytest.approx(1.0)
    # Root y 0,0,.001,.003,.005: 2nd differences .001,.001,0 -> (1, 1, 0). Feet x 0,0,.02,.03,.03:
    # speeds |p[t+2]-p[t+1]| for t = 0..2 = .02, .01, 0 -> mean(4e-4, 1e-4, 0) = 5e-4/3.
    got = M.physical_foot_contact(_pfc_clip([0, 0, 0.001, 0.003, 0.005], [0, 0, 0.02, 0.03, 0.03]))
    assert got * M.PFC_SCALE == pytest.approx(5 / 3, rel=1e-9)
    # Only upward acceleration counts: a root that only decelerates downward scores 0 (EDGE: 0/0).
    assert M.physical_foot_contact(_pfc_clip(-0.0005 * t**2, 0.01 * t)) == 0.0


def test_protocol_preparation():
    rng = np.random.default_rng(0)
    j = rng.normal(size=(1300, 24, 3))
    p = M.prepare_positions(j, M.get_protocol("bailando"), 24)
    assert p.shape == (1200, 24, 3) and np.allclose(p[0, 0], 0) and np.allclose(p[5, 3], j[5, 3] - j[0, 0])
    q = M.prepare_positions(j, M.get_protocol("lodge"), 22)
    assert q.shape == (1024, 22, 3)
    assert np.allclose(q[5, 0], j[5, 0] - j[0, 0]) and np.allclose(q[5, 3], j[5, 3] - j[5, 0])
    with pytest.raises(ValueError, match="unknown protocol"):
        M.get_protocol("edge")
