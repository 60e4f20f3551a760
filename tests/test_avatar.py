"""The default skinned body: a closed, human-sized mesh that LBS poses like FK."""
from __future__ import annotations

import numpy as np
import pytest

from core.motion.avatar import MAX_INFLUENCES, default_avatar
from core.motion.fk import forward_kinematics, global_rotations
from core.motion.rotations import axis_angle_to_matrix, rotation_y
from core.motion.skeleton import REST_OFFSETS, rest_offsets


@pytest.fixture(scope="module")
def avatar():
    return default_avatar()


def test_mesh_is_closed_and_browser_sized(avatar):
    import trimesh

    V, F = avatar.vertices, avatar.faces
    assert 3000 < len(V) <= 8000
    assert F.min() >= 0 and F.max() < len(V)
    m = trimesh.Trimesh(V, F, process=False)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    assert 0.04 < m.volume < 0.09  # m^3: a 65-80 kg person is ~0.065-0.08


def test_body_proportions(avatar):
    V, J = avatar.vertices, avatar.rest_joints
    height = V[:, 1].max() - V[:, 1].min()
    assert 1.6 < height < 1.85
    assert V[:, 1].max() > J[15, 1] + 0.1  # skull above the head joint
    assert V[:, 1].min() < J[[10, 11], 1].min()  # soles below the toe joints
    span = V[:, 0].max() - V[:, 0].min()
    assert 1.5 < span < 1.9  # T-pose arm span ~ height
    # Thighs are thicker than calves, upper arms than forearms (measured across the limb).
    def thickness(a, b, frac):
        p = J[a] + frac * (J[b] - J[a])
        axis = (J[b] - J[a]) / np.linalg.norm(J[b] - J[a])
        rel = V - p
        near = np.abs(rel @ axis) < 0.01
        radial = np.linalg.norm(rel[near] - np.outer(rel[near] @ axis, axis), axis=1)
        return np.median(radial[radial < 0.15])
    assert thickness(1, 4, 0.4) > thickness(4, 7, 0.6) > 0.02
    assert thickness(16, 18, 0.5) > thickness(18, 20, 0.6) > 0.015


def test_skin_weights(avatar):
    W = avatar.skin_weights
    assert W.shape == (len(avatar.vertices), 22)
    np.testing.assert_allclose(W.sum(1), 1.0, atol=1e-5)
    assert (W >= 0).all() and ((W > 0).sum(1) <= MAX_INFLUENCES).all()
    # Blending near the elbow and knee: some vertices are shared between both bones.
    for joint, parent in ((18, 16), (4, 1)):
        d = np.linalg.norm(avatar.vertices - avatar.rest_joints[joint], axis=1)
        near = d < 0.06
        both = (W[near, joint] > 0.2) & (W[near, parent] > 0.2)
        assert both.sum() >= 10
    # A hand vertex is driven by its wrist; the legs never by the other leg.
    tip = np.argmax(avatar.vertices[:, 0])
    assert W[tip, 20] > 0.9
    left = avatar.vertices[:, 0] > 0.02
    assert W[left][:, [2, 5, 8, 11]].max() == 0.0


def test_rest_pose_is_identity(avatar):
    R = np.broadcast_to(np.eye(3), (22, 3, 3))
    np.testing.assert_allclose(avatar.pose(R, np.zeros(3)), avatar.vertices, atol=1e-6)


def test_rigid_motion_and_batches(avatar, rng):
    Ry = rotation_y(np.array(0.7))
    R = np.broadcast_to(np.eye(3), (22, 3, 3)).copy()
    R[0] = Ry
    t = np.array([0.3, 0.9, -1.0])
    np.testing.assert_allclose(avatar.pose(R, t), avatar.vertices @ Ry.T + t, atol=1e-5)
    Rb = axis_angle_to_matrix(rng.normal(0, 0.3, (3, 22, 3)))
    tb = rng.normal(size=(3, 3))
    out = avatar.pose(Rb, tb)
    assert out.shape == (3, len(avatar.vertices), 3)
    np.testing.assert_allclose(out[1], avatar.pose(Rb[1], tb[1]), atol=1e-6)


def test_skin_follows_fk(avatar, rng):
    """Vertices owned by one joint move exactly with that joint's FK transform."""
    R = axis_angle_to_matrix(rng.normal(0, 0.5, (22, 3)))
    root = np.array([0.0, 0.9, 0.0])
    posed = avatar.pose(R, root)
    P = forward_kinematics(R, root, avatar.offsets.astype(np.float64))
    G = global_rotations(R)
    for j in (0, 4, 15, 18, 20):
        own = avatar.skin_weights[:, j] > 0.999
        assert own.sum() > 5, j
        expect = (avatar.vertices[own] - avatar.rest_joints[j]) @ G[j].T + P[j]
        np.testing.assert_allclose(posed[own], expect, atol=1e-4)


def test_scaled_skeleton():
    small = default_avatar(rest_offsets(1.5), voxel=0.014)
    assert small.rest_joints.shape == (22, 3)
    h = small.vertices[:, 1].max() - small.vertices[:, 1].min()
    assert 1.4 < h < 1.6
    with pytest.raises(ValueError, match="offsets"):
        default_avatar(REST_OFFSETS[:21])
