import numpy as np

from core.motion.fk import forward_kinematics
from core.motion.ik import fit_legs, rotation_between
from core.motion.rotations import axis_angle_to_matrix
from core.motion.skeleton import REST_OFFSETS


def test_rotation_between_maps_directions(rng):
    for _ in range(20):
        u, v = rng.normal(size=3), rng.normal(size=3)
        R = rotation_between(u, v)
        assert np.allclose(R @ (u / np.linalg.norm(u)), v / np.linalg.norm(v), atol=1e-9)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.allclose(rotation_between(np.array([1.0, 0, 0]), np.array([-1.0, 0, 0])) @ [1, 0, 0], [-1, 0, 0])


def test_fit_legs_lands_the_feet_on_reachable_targets(rng):
    off = REST_OFFSETS.astype(np.float64)
    for _ in range(10):
        R_true = axis_angle_to_matrix(0.4 * rng.normal(size=(22, 3)))
        root = np.array([0.1, 0.9, -0.2])
        targets = forward_kinematics(R_true, root, off)
        R_guess = R_true @ axis_angle_to_matrix(0.15 * rng.normal(size=(22, 3)))
        R_guess[0] = R_true[0]
        R_guess[[3, 6, 9]] = R_true[[3, 6, 9]]
        fit = fit_legs(R_guess, root, off, targets)
        J = forward_kinematics(fit, root, off)
        assert np.abs(J[[7, 8]] - targets[[7, 8]]).max() < 1e-6, "ankles exactly on target"
        toe_dir = lambda j, a, t: (j[t] - j[a]) / np.linalg.norm(j[t] - j[a])  # noqa: E731
        for a, t in ((7, 10), (8, 11)):
            assert np.dot(toe_dir(J, a, t), toe_dir(targets, a, t)) > 0.999
        unchanged = [i for i in range(22) if i not in (1, 2, 4, 5, 7, 8)]
        assert np.allclose(fit[unchanged], R_guess[unchanged])


def test_ground_pose_joints_are_fk_of_the_fitted_pose():
    import numpy as np
    from scipy.spatial.transform import Rotation

    from core.motion.fk import forward_kinematics
    from core.motion.ik import ground_pose
    from core.motion.skeleton import REST_OFFSETS

    off = np.asarray(REST_OFFSETS, dtype=np.float64)
    R = Rotation.from_rotvec(0.3 * Rotation.random(22, random_state=3).as_rotvec()).as_matrix()
    root = np.array([0.2, 0.95, -0.1])
    targets = forward_kinematics(R, root, off) + np.random.default_rng(0).normal(0, 0.03, (22, 3))
    R2, root2, J = ground_pose(R, root, off, targets, with_joints=True)
    assert np.abs(J - forward_kinematics(R2, root2, off)).max() < 1e-9
