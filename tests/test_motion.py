"""The existing body code in core.motion: rotations, FK, canonicalization, 272-D, motion files."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from core.motion import rotations as rt
from core.motion.canonical import canonicalize, facing_angle
from core.motion.fk import forward_kinematics, global_rotations
from core.motion.io import Motion, MotionFileError, load_motion, save_motion, validate
from core.motion.rep272 import FEATURE_DIM, decode_272, encode_272
from core.motion.skeleton import REST_OFFSETS, pelvis_height, rest_joints, rest_offsets, standing_height


def random_aa(rng, shape, max_angle=3.0):
    axis = rng.normal(size=shape + (3,))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    return axis * rng.uniform(0, max_angle, shape + (1,))


@pytest.mark.parametrize("kind", ["numpy", "torch"])
def test_rotation_round_trips(rng, kind):
    aa = random_aa(rng, (200,))
    aa[:3] = [[0, 0, 0], [1e-10, 0, 0], [0, np.pi - 1e-6, 0]]
    x = aa if kind == "numpy" else torch.from_numpy(aa)
    R = rt.axis_angle_to_matrix(x)
    assert type(R) is type(x) and R.dtype == x.dtype
    Rn = np.asarray(R)
    np.testing.assert_allclose(Rn @ np.swapaxes(Rn, -1, -2), np.broadcast_to(np.eye(3), Rn.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(Rn), 1.0, atol=1e-12)
    q = rt.matrix_to_quaternion(R)
    np.testing.assert_allclose(np.asarray(rt.quaternion_to_matrix(q)), Rn, atol=1e-10)
    np.testing.assert_allclose(np.asarray(rt.axis_angle_to_matrix(rt.matrix_to_axis_angle(R))), Rn, atol=1e-8)
    np.testing.assert_allclose(np.asarray(rt.axis_angle_to_quaternion(x)) * np.sign(np.asarray(q)[..., :1]),
                               np.asarray(q), atol=1e-10)
    d6 = rt.matrix_to_6d(R)
    np.testing.assert_allclose(np.asarray(d6), Rn[..., :2, :].reshape(-1, 6))  # first two ROWS
    np.testing.assert_allclose(np.asarray(rt.sixd_to_matrix(d6)), Rn, atol=1e-12)
    noisy = np.asarray(d6) * 1.7 + 1e-3
    np.testing.assert_allclose(np.linalg.det(np.asarray(rt.sixd_to_matrix(noisy))), 1.0, atol=1e-10)


def test_rotation_y_and_slerp():
    Ry = rt.rotation_y(np.array(np.pi / 2))
    assert Ry.shape == (3, 3)
    np.testing.assert_allclose(Ry @ [0, 0, 1], [1, 0, 0], atol=1e-12)  # +z turns to +x
    q0 = rt.axis_angle_to_quaternion(np.array([0, 0, 0.0]))
    q1 = rt.axis_angle_to_quaternion(np.array([0, 1.0, 0]))
    np.testing.assert_allclose(rt.quaternion_to_axis_angle(rt.slerp_quaternion(q0, q1, 0.25)), [0, 0.25, 0], atol=1e-10)


def test_fk_rest_pose_and_rigid_root(rng):
    R = np.broadcast_to(np.eye(3), (22, 3, 3)).copy()
    root = np.array([0.1, 0.9, -0.2])
    np.testing.assert_allclose(forward_kinematics(R, root, REST_OFFSETS), rest_joints(REST_OFFSETS) + root, atol=1e-6)
    R[0] = rt.rotation_y(np.array(0.8))
    np.testing.assert_allclose(forward_kinematics(R, root, REST_OFFSETS),
                               rest_joints(REST_OFFSETS) @ R[0].T + root, atol=1e-6)
    # Bone lengths are preserved by any pose; numpy and torch agree.
    Rr = rt.axis_angle_to_matrix(random_aa(rng, (5, 22)))
    J = forward_kinematics(Rr, np.zeros((5, 3)), REST_OFFSETS)
    Jt = forward_kinematics(torch.from_numpy(Rr), torch.zeros(5, 3), torch.from_numpy(REST_OFFSETS).double())
    np.testing.assert_allclose(Jt.numpy(), J, atol=1e-12)
    from core.motion.skeleton import PARENTS
    for j in range(1, 22):
        np.testing.assert_allclose(np.linalg.norm(J[:, j] - J[:, PARENTS[j]], axis=-1), np.linalg.norm(REST_OFFSETS[j]), atol=1e-6)
    G = global_rotations(Rr)
    np.testing.assert_allclose(G[:, 18], G[:, 16] @ Rr[:, 18], atol=1e-12)


def test_skeleton_helpers():
    assert standing_height(REST_OFFSETS) == pytest.approx(1.7, abs=0.1)
    assert standing_height(rest_offsets(1.5)) == pytest.approx(1.5, abs=1e-6)
    assert pelvis_height(REST_OFFSETS) > 0.8


def dance_clip(rng, seconds=10.0, fps=30):
    """Turning (1.5 turns), travelling (a loop of ~3 m), bouncing, with every joint moving."""
    T = int(seconds * fps)
    t = np.arange(T) / fps
    aa = 0.35 * np.sin(2 * np.pi * rng.uniform(0.3, 2.0, (1, 22, 3)) * t[:, None, None] + rng.uniform(0, 6.3, (1, 22, 3)))
    yaw = 3 * np.pi * t / seconds + 0.7
    R = rt.axis_angle_to_matrix(aa)
    R[:, 0] = rt.rotation_y(yaw) @ R[:, 0]
    root = np.stack([1.5 * np.sin(2 * np.pi * t / seconds) + 4.0, 0.95 + 0.05 * np.sin(8 * t), 1.5 * np.cos(2 * np.pi * t / seconds) - 2.0], 1)
    return R, root


def test_canonicalize(rng):
    R, root = dance_clip(rng, 3.0)
    rot, rt_, joints = canonicalize(R, root, REST_OFFSETS)
    np.testing.assert_allclose(joints, forward_kinematics(rot, rt_, REST_OFFSETS), atol=1e-9)
    np.testing.assert_allclose(joints[0, 0, [0, 2]], 0.0, atol=1e-9)
    assert abs(facing_angle(joints[0])) < 1e-9
    assert abs(joints[:, [7, 8, 10, 11], 1].min()) < 1e-9
    np.testing.assert_allclose(rot[:, 1:], R[:, 1:])  # only the root changes


def test_272_round_trip_10s_turning_and_travel(rng):
    R, root = dance_clip(rng, 10.0)
    rot, rt_, joints = canonicalize(R, root, REST_OFFSETS)
    f = encode_272(rot, rt_, REST_OFFSETS)
    assert f.shape == (300, FEATURE_DIM) and f.dtype == np.float32
    np.testing.assert_allclose(f[0, :2], 0.0)
    dec = decode_272(f, REST_OFFSETS)
    err_pos = np.abs(dec["joints"] - joints).max()
    err_fk = np.abs(dec["joints_fk"] - joints).max()
    assert err_pos < 1e-4, err_pos
    assert err_fk < 1e-4, err_fk
    np.testing.assert_allclose(dec["rotations"], rot, atol=1e-5)


def test_motion_file_round_trip_and_fk(tmp_path, rng):
    R, root = dance_clip(rng, 2.0)
    m = Motion(R, root, REST_OFFSETS, meta={"seed": 3, "arr": np.arange(2)}, audio="../a.wav",
               beats=np.array([0, 15, 30]), silence=np.array([[5, 10]]))
    p = save_motion(tmp_path / "m.npz", m)
    back = load_motion(p)
    np.testing.assert_allclose(back.joints, forward_kinematics(back.rotations.astype(np.float64), back.root.astype(np.float64),
                                                               back.offsets.astype(np.float64)), atol=1e-5)
    np.testing.assert_array_equal(back.features, m.features)
    assert back.meta == {"seed": 3, "arr": [0, 1]} and back.audio == "../a.wav" and back.fps == 30
    assert back.beats.tolist() == [0, 15, 30] and back.silence.tolist() == [[5, 10]]


def test_validate_errors(tmp_path, rng):
    R, root = dance_clip(rng, 0.5)
    m = Motion(R, root, REST_OFFSETS)
    good = {"joints": m.joints, "rotations": m.rotations, "root": m.root, "offsets": m.offsets, "features": m.features, "fps": 30}
    validate(good, "ok")
    with pytest.raises(MotionFileError, match="clip.npz: missing key 'features'"):
        validate({k: v for k, v in good.items() if k != "features"}, "clip.npz")
    with pytest.raises(MotionFileError, match=r"x: 'root' has shape \(15, 2\), expected \(15, 3\)"):
        validate(dict(good, root=m.root[:, :2]), "x")
    bad = m.joints.copy()
    bad[3, 4, 1] = np.nan
    with pytest.raises(MotionFileError, match="'joints' contains NaN"):
        validate(dict(good, joints=bad), "x")
    with pytest.raises(MotionFileError, match="no such file"):
        load_motion(tmp_path / "none.npz")
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04broken")
    with pytest.raises(MotionFileError, match=r"bad\.npz: not a readable"):
        load_motion(tmp_path / "bad.npz")


def test_motion_from_frames_is_fk_of_the_frames_and_measures_self_consistency(rng):
    from types import SimpleNamespace

    from core.motion.io import motion_from_frames

    rot, root = dance_clip(rng, seconds=1.0)
    feats = encode_272(rot, root, REST_OFFSETS)
    shift = np.array([0.0, 0.01, 0.0], np.float32)  # the position channels 1 cm above the FK body
    fk = forward_kinematics(rot.astype(np.float64), root.astype(np.float64), REST_OFFSETS.astype(np.float64))
    frames = [SimpleNamespace(rotations=rot[t], root=root[t], offsets=REST_OFFSETS, features=feats[t],
                              joints_decoded=(fk[t] + shift).astype(np.float32)) for t in range(len(rot))]
    meta = {"seed": 1}
    m = motion_from_frames(frames, meta)
    assert len(m) == len(rot) and m.meta["seed"] == 1 and "self_consistency_m" not in meta  # meta is copied
    np.testing.assert_allclose(m.joints, fk, atol=1e-5)
    np.testing.assert_array_equal(m.features, feats.astype(np.float32))
    assert m.meta["self_consistency_m"] == pytest.approx(0.01, abs=1e-4)
    for f in frames:
        f.joints_decoded = None
    assert "self_consistency_m" not in motion_from_frames(frames).meta
    with pytest.raises(ValueError, match="no frames"):
        motion_from_frames([])
