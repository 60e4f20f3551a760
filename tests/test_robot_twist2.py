"""The learned TWIST2 tracker: its observation, that it stands and dances with no harness, that a
wrong observation is noticed, fall recovery, and the bad-ONNX path (clear error, studio falls
back to kinematic)."""
from __future__ import annotations

import io
import json

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from robot.controllers import DEFAULT_CONTROLLER, Controller, parse_controller  # noqa: E402
from robot.model import JOINT_NAMES  # noqa: E402
from robot.sim import POLICIES, REF_HZ, G1Sim, Observation, Reference, policy_name  # noqa: E402
from robot.twist2 import (CMD_DIM, DEFAULT_Q, FRAME_DIM, HISTORY, KP, OBS_DIM, Twist2Error,  # noqa: E402
                          Twist2Policy, load_session, load_twist2_g1, roll_pitch_yaw)

J = {n: i for i, n in enumerate(JOINT_NAMES)}


@pytest.fixture(scope="module")
def policy() -> Twist2Policy:
    return Twist2Policy()


@pytest.fixture(scope="module")
def clip(policy) -> np.ndarray:
    """10 s standing, then 10 s of a synthetic dance (retargeted, 50 Hz), as one reference."""
    from robot.resample import resample_offline
    from robot.run import retarget_motion
    from robot.synthetic import dance_motion

    q30, _ = retarget_motion(dance_motion(10.0, seed=3, planted=True))
    dance = resample_offline(q30)
    stand = np.tile(policy.standing_pose(dance[0]), (10 * REF_HZ, 1))
    return np.concatenate([stand, dance])


def _drive(ref: np.ndarray, policy: Twist2Policy) -> tuple[G1Sim, dict]:
    sim = G1Sim("physics", policy=policy, harness=False)
    for q in ref:
        sim.step(q)
    return sim, sim.metrics.summary()


def test_the_model_and_gains_are_the_trained_ones():
    g = load_twist2_g1()
    assert g.joint_names == JOINT_NAMES and g.model.opt.timestep == pytest.approx(0.001)
    assert g.kp[J["left_knee_joint"]] == 150 and g.kd[J["left_knee_joint"]] == 4
    assert g.kp[J["right_wrist_yaw_joint"]] == 4 and g.kd[J["right_wrist_yaw_joint"]] == pytest.approx(0.2)
    # the policy clips at +-kp; the hip pitch joint's own force range (88 Nm) binds first
    assert g.torque_limit[J["left_hip_pitch_joint"]] == pytest.approx(88.0)
    assert g.torque_limit[J["left_knee_joint"]] == pytest.approx(139.0)
    assert np.all(g.torque_limit <= KP)
    sim = G1Sim("physics", policy=Twist2Policy(), harness=False)
    assert sim.substeps == 20 and sim.g1.model is sim.model and not sim.feedforward_velocity


def test_observation_layout(policy):
    g = policy.sim_g1
    q = policy.standing_pose(np.r_[0.3, -0.2, 0.8, 1.0, 0.0, 0.0, 0.0, np.zeros(29)])
    qv = np.zeros(35)
    qv[3:6] = (0.4, -0.8, 1.2)  # body-frame angular velocity
    qv[6 + J["left_knee_joint"]] = 2.0
    qv[6 + J["left_ankle_pitch_joint"]] = 3.0
    ref_q = q.copy()
    ref_q[7:] = DEFAULT_Q + 0.1
    ref_v = np.zeros(35)
    ref_v[:3] = (0.0, 0.5, 0.0)  # world +y while the reference faces +x: local +y
    policy.reset(q)
    policy._t_since_reset = policy.ease_s  # past the ease-in: the plain command
    obs, ref = Observation(q, qv, 0.0), Reference(ref_q, ref_v)
    x1 = policy.observation(obs, ref)
    assert x1.shape == (OBS_DIM,) == (1432,) and x1.dtype == np.float32
    cmd = x1[:CMD_DIM]
    assert cmd[1] == pytest.approx(0.5, abs=1e-6) and cmd[2] == pytest.approx(ref_q[2])
    np.testing.assert_allclose(cmd[6:], ref_q[7:], atol=1e-6)
    np.testing.assert_allclose(x1[-CMD_DIM:], cmd)  # the command again at the end
    prop = x1[CMD_DIM:FRAME_DIM]
    np.testing.assert_allclose(prop[:3], 0.25 * qv[3:6], atol=1e-6)
    assert prop[5 + J["left_knee_joint"]] == pytest.approx(q[g.qpos_adr][J["left_knee_joint"]] - DEFAULT_Q[J["left_knee_joint"]])
    assert prop[34 + J["left_knee_joint"]] == pytest.approx(0.1)  # qd x 0.05
    assert prop[34 + J["left_ankle_pitch_joint"]] == 0.0  # ankle velocities are hidden
    assert np.all(x1[FRAME_DIM:FRAME_DIM + HISTORY * FRAME_DIM] == 0.0)  # no history yet
    x2 = policy.observation(obs, ref)
    np.testing.assert_allclose(x2[FRAME_DIM + (HISTORY - 1) * FRAME_DIM:FRAME_DIM + HISTORY * FRAME_DIM], x1[:FRAME_DIM])
    assert roll_pitch_yaw(np.array([np.cos(0.2), 0.0, 0.0, np.sin(0.2)]))[2] == pytest.approx(0.4)


def _dances(m: dict) -> bool:
    """The check: no fall, no instability, joints within 0.08 rad of the reference on average."""
    return m["falls"] == 0 and m["instabilities"] == 0 and m["tracking_error_rad"] < 0.08


def test_stands_then_dances_with_no_harness_and_a_wrong_observation_shows(clip, policy):
    sim, m = _drive(clip, policy)
    assert _dances(m), (m["falls"], m["tracking_error_rad"], sim.log)
    assert m["root_distance_m_mean"] < 0.2 and m["harness_force_n_mean"] == 0.0
    # the dance with two joints swapped in the observation (left hip pitch <-> left knee): the
    # policy is told of a pose it is not in, and the same check fails (measured: 4 falls, 0.15 rad)
    swap = np.arange(29)
    swap[[J["left_hip_pitch_joint"], J["left_knee_joint"]]] = swap[[J["left_knee_joint"], J["left_hip_pitch_joint"]]]
    _, bad = _drive(clip[10 * REF_HZ:], Twist2Policy(joint_order=swap))
    assert not _dances(bad)


def test_a_fall_is_counted_and_the_robot_stands_again(policy):
    sim = G1Sim("physics", policy=policy, harness=False)
    stand = policy.standing_pose(np.r_[1.0, 2.0, 0.8, 1.0, 0.0, 0.0, 0.0, np.zeros(29)])
    for _ in range(25):
        sim.step(stand)
    sim.data.qpos[2] = 0.3  # knock it down
    sim.data.qvel[:] = 0.0
    info = sim.step(stand)
    assert info.reset == "fall" and sim.metrics.falls == 1 and "reset to standing" in sim.log[-1]
    np.testing.assert_allclose(sim.data.qpos[:2], stand[:2], atol=0.05)
    for _ in range(2 * REF_HZ):  # back in the dance within 2 s, standing
        sim.step(stand)
    assert sim.metrics.falls == 1 and sim.data.qpos[2] > 0.7


def test_joint_reference_limiter_cuts_a_jump_and_passes_a_smooth_reference(policy):
    lim = Twist2Policy(joint_acc_max=200.0, g1=policy.sim_g1)
    t = np.arange(100) / REF_HZ
    smooth = DEFAULT_Q[None, :] + 0.2 * np.sin(2 * np.pi * 0.5 * t)[:, None]  # 2 rad/s^2 at most
    out = np.array([lim._limited_joints(q) for q in smooth])
    np.testing.assert_allclose(out, smooth, atol=1e-9)
    lim.reset(policy.standing_pose(np.r_[0, 0, 0.8, 1, 0, 0, 0, np.zeros(29)]))
    step = np.tile(DEFAULT_Q, (50, 1))
    step[1:, J["left_shoulder_pitch_joint"]] += 2.0  # a retargeting flip: 2 rad in one sample
    out = np.array([lim._limited_joints(q) for q in step])[:, J["left_shoulder_pitch_joint"]] - DEFAULT_Q[J["left_shoulder_pitch_joint"]]
    assert out[1] == pytest.approx(200.0 / REF_HZ ** 2)  # one sample of the acceleration limit
    assert np.all(np.diff(out) >= -1e-12) and out.max() <= 2.0 + 1e-9  # no overshoot
    assert out[-1] == pytest.approx(2.0)  # there within 50 samples (2 sqrt(2 / 200) = 0.2 s + rounding)
    with pytest.raises(ValueError, match="joint_acc_max"):
        Twist2Policy(joint_acc_max=-1.0, g1=policy.sim_g1)


def test_start_standing_puts_the_robot_on_its_feet_not_on_the_first_frame(policy):
    first = policy.standing_pose(np.r_[0.5, -0.3, 0.8, 1.0, 0.0, 0.0, 0.0, np.zeros(29)])
    first[7:] = DEFAULT_Q + 0.3  # a first frame far from standing
    first[2] = 0.7
    sim = G1Sim("physics", policy=Twist2Policy(start_standing=True, g1=policy.sim_g1), harness=False)
    sim.step(first)
    # one 50 Hz step from the standing pose: still near it, far from the first frame
    q = sim.data.qpos[sim.g1.qpos_adr]
    assert np.abs(q - DEFAULT_Q).max() < 0.15 and np.abs(q - first[7:]).max() > 0.15
    np.testing.assert_allclose(sim.data.qpos[:2], first[:2], atol=0.02)
    plain = G1Sim("physics", policy=Twist2Policy(g1=policy.sim_g1), harness=False)
    plain.step(first)  # the default: dropped onto the first frame, and still far from standing
    assert np.abs(plain.data.qpos[plain.g1.qpos_adr] - DEFAULT_Q).max() > 0.2


def test_missing_and_malformed_onnx_give_clear_errors(tmp_path):
    with pytest.raises(Twist2Error, match="not found"):
        load_session(tmp_path / "nope.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"this is not an onnx model")
    with pytest.raises(Twist2Error, match="bad.onnx: not a loadable ONNX model"):
        Twist2Policy(bad)


def test_studio_link_falls_back_to_kinematic_on_a_bad_onnx(tmp_path, monkeypatch):
    import robot.twist2 as t2
    from studio.robot_link import RobotLink

    bad = tmp_path / "broken.onnx"
    bad.write_bytes(b"\x00garbage")
    monkeypatch.setattr(t2, "TWIST2_ONNX", bad)
    link = RobotLink("physics")
    try:
        assert link.available and not link.physics_ok
        assert "broken.onnx" in link.note and "kinematic" in link.note
        assert link.robot.sim.mode == "kinematic"
        from robot.synthetic import dance_motion

        mo = dance_motion(1.0, seed=1)
        for t in range(len(mo.joints)):
            link.robot.push_frame(None, mo.rotations[t], mo.root[t], mo.offsets)
        assert link.robot.wait_idle(20.0)
        assert link.poses() is not None and link.last_error() is None
    finally:
        link.close()


def test_controllers_parse_and_name():
    assert parse_controller("id") == DEFAULT_CONTROLLER
    assert parse_controller("twist2") == Controller("twist2", False)
    assert parse_controller("pd", no_harness=True) == Controller("pd", False)
    assert parse_controller("twist2:harness").label == "twist2, harness"
    with pytest.raises(ValueError, match="unknown tracker"):
        parse_controller("bogus")
    assert "twist2" in POLICIES and policy_name(POLICIES["twist2"]()) == "twist2"


def test_cli_reference_export_says_which_controller(tmp_path, policy):
    from discoforcing.cli import main
    from robot.reference import save_reference

    ref = np.tile(policy.standing_pose(np.r_[0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0, np.zeros(29)]), (REF_HZ, 1))
    src = save_reference(tmp_path / "stand.npz", ref, {})
    out = tmp_path / "out.npz"
    assert main(["robot", "--reference", str(src), "--out", str(out), "--policy", "twist2", "--no-harness"]) == 0
    meta = json.loads(str(np.load(out)["meta"]))
    assert meta["controller"] == "twist2, no harness" and meta["checkpoint"].endswith(".onnx")
    assert meta["metrics"]["policy"] == "twist2" and meta["metrics"]["falls"] == 0


def test_studio_link_uses_twist2_by_default_and_switches_to_the_harness_tracker():
    from studio.robot_link import DEFAULT_TRACKER, RobotLink

    assert DEFAULT_TRACKER == "twist2"
    link = RobotLink("physics")
    try:
        assert link.physics_ok and policy_name(link.robot.sim.policy) == "twist2" and not link.robot.sim.harness
        assert link.robot.sim.mode == "physics"
        link.set_tracker("id")
        assert policy_name(link.robot.sim.policy) == "id" and link.robot.sim.harness
        assert link.metrics()["physics"] == 1.0
        with pytest.raises(ValueError, match="tracker must be one of"):
            link.set_tracker("bogus")
    finally:
        link.close()


def test_human_page_has_a_twist2_no_harness_row(tmp_path, policy):
    """``robot human --policy id --policy twist2``: both controllers' rows from one run."""
    from discoforcing.cli import main
    from robot.g1moves import import_g1moves

    stand = policy.standing_pose(np.r_[0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0, np.zeros(29)])
    q = np.tile(stand, (150, 1))  # 2.5 s at 60 fps, the G1 Moves rate
    q[:, 7 + J["left_shoulder_pitch_joint"]] += 0.4 * np.sin(np.linspace(0, 6, 150))
    rows = np.concatenate([q[:, :3], q[:, 4:7], q[:, 3:4], q[:, 7:]], axis=1)  # root, quat x y z w, joints
    (tmp_path / "src").mkdir()
    np.savetxt(tmp_path / "src" / "J_Stand.csv", rows, delimiter=",", fmt="%.6f")
    import_g1moves(tmp_path / "src", tmp_path / "data")
    out = tmp_path / "page"
    assert main(["robot", "human", "--data", str(tmp_path / "data"), "--out", str(out),
                 "--policy", "id", "--policy", "twist2"]) == 0
    rep = json.loads((out / "human_dance.json").read_text())
    assert rep["controllers"] == ["id, harness", "twist2, no harness"]
    tw = rep["summary"]["human (twist2, no harness)"]
    assert tw["clips"] == 1 and tw["falls"] == 0 and tw["harness_weight_share"] == 0.0
    assert rep["summary"]["human"]["harness_weight_share"] != 0.0
    table = (out / "human_dance_table.md").read_text()
    assert "| human (twist2, no harness) | 1 |" in table and "root dist. m" in table


def test_the_studio_robot_download_says_which_controller_made_it():
    from robot.synthetic import dance_motion
    from studio.recorder import robot_npz_bytes
    from studio.robot_link import robot_trajectory

    mo = dance_motion(1.0, seed=2)
    tr = robot_trajectory(mo, "physics")
    assert tr["controller"] == "twist2, no harness" and tr["qpos"].shape[1] == 36
    z = np.load(io.BytesIO(robot_npz_bytes(tr)))
    assert str(z["controller"]) == "twist2, no harness"
    assert robot_trajectory(mo, "kinematic")["controller"] == "kinematic"
