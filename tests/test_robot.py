"""The G1 side: model, frames, retargeting, resampling, simulation, live thread, CLI, visuals."""
from __future__ import annotations

import json
import threading
import time

import mujoco
import numpy as np
import pytest

from core.motion.io import save_motion
from robot import frames
from robot.model import G1_XML, JOINT_NAMES, load_g1, tpose_qpos
from robot.resample import StreamingResampler, num_outputs, resample_offline
from robot.retarget import Retargeter
from robot.run import LiveRobot, retarget_motion, run_robot
from robot.sim import G1Sim
from robot.synthetic import dance_motion


@pytest.fixture(scope="module")
def clip():
    return dance_motion(3.0, seed=1)


@pytest.fixture(scope="module")
def retargeted(clip):
    rt = Retargeter(offsets=clip.offsets)
    qs, infos, lows = [], [], []
    for t in range(len(clip)):
        qs.append(rt.step(clip.joints[t], clip.rotations[t]))
        infos.append(rt.last)
        lows.append(rt.lowest_point())
    return rt, np.stack(qs), infos, np.array(lows)


# --- model -------------------------------------------------------------------------------
def test_model_has_29_joints_actuators_and_limits():
    g = load_g1()
    m = g.model
    assert m.nq == 36 and m.nv == 35 and m.nu == 29
    assert g.joint_names == JOINT_NAMES and len(JOINT_NAMES) == 29
    assert m.opt.timestep == pytest.approx(0.005)
    tau = dict(zip(JOINT_NAMES, g.torque_limit))
    assert tau["left_hip_pitch_joint"] == 88 and tau["waist_yaw_joint"] == 88
    assert tau["right_hip_roll_joint"] == 139 and tau["left_knee_joint"] == 139
    assert tau["left_ankle_pitch_joint"] == 50 and tau["waist_roll_joint"] == 50 and tau["waist_pitch_joint"] == 50
    assert tau["left_shoulder_yaw_joint"] == 25 and tau["right_elbow_joint"] == 25 and tau["left_wrist_roll_joint"] == 25
    assert tau["left_wrist_pitch_joint"] == 5 and tau["right_wrist_yaw_joint"] == 5
    assert np.all(g.armature > 0) and np.all(g.lower < g.upper)
    assert np.allclose(g.kp, g.armature * (2 * np.pi * 10) ** 2)
    assert np.allclose(g.kd, 2 * 2.0 * g.armature * 2 * np.pi * 10)
    assert m.geom("floor").id >= 0 and m.body("harness").mocapid[0] >= 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "harness") >= 0
    # licence, provenance, size budget
    g1_dir = G1_XML.parent
    assert "BSD 3-Clause" in (g1_dir / "LICENSE").read_text()
    assert "mjlab" in (g1_dir / "SOURCE.md").read_text()
    assert sum(p.stat().st_size for p in g1_dir.rglob("*") if p.is_file()) < 8e6


# --- frames ------------------------------------------------------------------------------
def test_frame_conversion_axes_and_rotations():
    # human forward (+z) -> robot forward (+x); human left (+x) -> +y; up (+y) -> +z
    assert np.allclose(frames.yup_to_zup([0, 0, 1]), [1, 0, 0])
    assert np.allclose(frames.yup_to_zup([1, 0, 0]), [0, 1, 0])
    assert np.allclose(frames.yup_to_zup([0, 1, 0]), [0, 0, 1])
    rng = np.random.default_rng(0)
    p = rng.normal(size=(5, 3))
    assert np.allclose(frames.zup_to_yup(frames.yup_to_zup(p)), p)
    assert np.allclose(frames.yup_to_zup(p), p @ frames.C_YUP_TO_ZUP.T)
    assert np.linalg.det(frames.C_YUP_TO_ZUP) == pytest.approx(1.0)
    # a world rotation converts so that it acts on converted vectors
    from core.motion.rotations import axis_angle_to_matrix, matrix_to_quaternion

    R = axis_angle_to_matrix(rng.normal(size=3))
    Rz = frames.rotation_yup_to_zup(R)
    assert np.allclose(Rz @ frames.yup_to_zup(p[0]), frames.yup_to_zup(R @ p[0]))
    assert np.allclose(frames.rotation_zup_to_yup(Rz), R)
    # quaternion forms agree with the matrices
    q = matrix_to_quaternion(R)
    qz = frames.yup_to_zup_frame_quat(q)
    assert np.allclose(np.abs(qz @ matrix_to_quaternion(frames.yup_to_zup_frame(R))), 1.0, atol=1e-6)
    assert np.allclose(np.abs(frames.zup_to_yup_frame_quat(qz) @ q), 1.0, atol=1e-6)


# --- retargeting -------------------------------------------------------------------------
def test_retarget_accuracy_on_synthetic_clip(retargeted):
    rt, qs, infos, _ = retargeted
    warm = infos[1:]
    pelvis = np.array([i.errors_m["pelvis"] for i in warm])
    feet = np.array([[i.errors_m[k] for k in ("left_ankle_roll_link", "right_ankle_roll_link", "left_toe", "right_toe")] for i in warm])
    wrists = np.array([[i.errors_m[k] for k in ("left_wrist_yaw_link", "right_wrist_yaw_link")] for i in warm])
    print(f"pelvis {pelvis.mean():.4f} m (max {pelvis.max():.4f}), feet {feet.mean():.4f} (max {feet.max():.4f}), "
          f"wrists {wrists.mean():.4f} (max {wrists.max():.4f}); ik cpu p50 {np.median([i.cpu_ms for i in warm]):.2f} ms")
    assert pelvis.max() < 0.03 and feet.max() < 0.03
    assert wrists.mean() < 0.06
    assert not any(i.unreachable or i.nan_input or i.solver_failed for i in infos)
    assert np.median([i.cpu_ms for i in warm]) < 10.0  # generous: ~2.5 ms measured


def test_retarget_respects_limits_and_floor(retargeted):
    rt, qs, _, lows = retargeted
    g = rt.g1
    assert np.all(qs[:, 7:] >= g.lower - 1e-9) and np.all(qs[:, 7:] <= g.upper + 1e-9)
    assert lows.min() > -0.01  # no floor penetration beyond 1 cm
    assert np.median(lows) < 0.01  # and the feet are on the floor, not floating
    assert np.allclose(np.linalg.norm(qs[:, 3:7], axis=1), 1.0)


def test_retarget_nan_frames_hold_last_pose(clip):
    rt = Retargeter(offsets=clip.offsets)
    bad = np.full((22, 3), np.nan)
    q_first = rt.step(bad, clip.rotations[0])  # nothing to hold yet: the rest pose
    assert rt.last.nan_input and np.all(np.isfinite(q_first))
    q0 = rt.step(clip.joints[0], clip.rotations[0])
    rots = clip.rotations[1].copy()
    rots[5, 0, 0] = np.inf
    q1 = rt.step(clip.joints[1], rots)
    assert rt.last.nan_input and rt.last.held and np.array_equal(q0, q1)
    q2 = rt.step(clip.joints[2], clip.rotations[2])
    assert not rt.last.held and np.all(np.isfinite(q2))


def test_retarget_unreachable_pose_is_flagged_and_bounded(clip):
    rt = Retargeter(offsets=clip.offsets)
    rt.step(clip.joints[0], clip.rotations[0])
    j = clip.joints[1].astype(np.float64).copy()
    j[[7, 8, 10, 11]] -= [0.0, 1.5, 0.0]  # feet 1.5 m below where legs can reach
    j[[20, 21]] += [0.0, 3.0, 2.0]  # wrists far away
    for _ in range(5):
        q = rt.step(j, clip.rotations[1])
    assert rt.last.unreachable and np.all(np.isfinite(q))
    assert np.all(q[7:] >= rt.g1.lower - 1e-9) and np.all(q[7:] <= rt.g1.upper + 1e-9)
    q = rt.step(clip.joints[2], clip.rotations[2])  # recovers
    for t in range(3, 12):
        q = rt.step(clip.joints[t], clip.rotations[t])
    assert not rt.last.unreachable


def test_retarget_jump_is_velocity_limited(clip):
    from core.motion.rotations import axis_angle_to_matrix

    rt = Retargeter(offsets=clip.offsets)
    q0 = rt.step(clip.joints[0], clip.rotations[0])
    rots = clip.rotations[0].astype(np.float64).copy()
    for s, sgn in ((16, 1), (17, -1)):  # arms flung straight up in one frame
        rots[s] = axis_angle_to_matrix(np.array([0.0, 0.0, sgn * 1.5]))
    rots[18] = rots[19] = np.eye(3)
    from core.motion.fk import forward_kinematics

    joints = forward_kinematics(rots, clip.root[0].astype(np.float64), clip.offsets.astype(np.float64))
    q1 = rt.step(joints, rots)
    step = np.abs(q1[7:] - q0[7:])
    assert np.all(step <= rt.g1.velocity_limit / 30.0 + 1e-6)
    assert step.max() > 0.3  # it did move, as fast as allowed
    for _ in range(10):
        q = rt.step(joints, rots)
    assert np.all(np.isfinite(q))


# --- resampling --------------------------------------------------------------------------
def _toy_qpos(n, seed=0):
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(scale=0.05, size=(n, 36)), axis=0)
    quat = rng.normal(size=(n, 4))
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    return q


def test_resampler_causal_delay_and_offline_agreement():
    q = _toy_qpos(31)
    rs = StreamingResampler(30, 50)
    emitted = []  # (input frame index when emitted, output)
    for n, frame in enumerate(q):
        for out in rs.push(frame):
            emitted.append((n, out))
    assert len(emitted) == num_outputs(31) == 51
    for k, (n, _) in enumerate(emitted):
        delay = n / 30 - k / 50
        assert -1e-12 <= delay < 1 / 30  # never early, at most one input frame late
    off = resample_offline(q)
    assert np.allclose(off, np.stack([o for _, o in emitted]), atol=1e-12)
    assert np.allclose(np.linalg.norm(off[:, 3:7], axis=1), 1.0)
    assert np.allclose(off[::5], q[::3])  # k = 5m sits exactly on input frame 3m
    # causality: changing future input never changes outputs already emitted
    q2 = q.copy()
    q2[20:] += 1.0
    rs2 = StreamingResampler(30, 50)
    got = [o for n, frame in enumerate(q2) for o in rs2.push(frame)]
    n_before = sum(1 for n, _ in emitted if n < 20)
    assert np.allclose(np.stack(got[:n_before]), np.stack([o for _, o in emitted[:n_before]]))


# --- simulation --------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_sim_modes_run_stable(mode):
    motion = dance_motion(2.0, seed=2)
    res = run_robot(motion, mode)
    m = res.metrics
    print(mode, {k: m[k] for k in ("sim_rtf", "tracking_error_rad", "harness_force_n_mean", "foot_slip_m", "self_collisions")})
    assert res.qpos.shape == (num_outputs(len(motion)), 36) and res.fps == 50
    assert np.all(np.isfinite(res.qpos))
    assert m["instabilities"] == 0 and m["falls"] == 0
    assert m["penetration_max_m"] < 0.01 if mode == "kinematic" else m["penetration_max_m"] < 0.03
    if mode == "physics":
        assert 0 < m["harness_force_n_mean"] < 1000
        assert 0 < m["tracking_error_rad"] < 0.3
        assert np.abs(res.qpos[:, 2] - res.reference[:, 2]).max() < 0.05  # the harness holds
    else:
        assert np.allclose(res.qpos, res.reference) and m["tracking_error_rad"] == 0


@pytest.mark.parametrize("qvel, why", [(1e3, "qacc"), (1e8, "MuJoCo warning")])
def test_sim_instability_resets_to_reference(clip, qvel, why, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo's own warning appends to ./MUJOCO_LOG.TXT
    q30, _ = retarget_motion(clip)
    ref = resample_offline(q30)
    sim = G1Sim("physics")
    for q in ref[:5]:
        sim.step(q)
    sim.data.qvel[:] = qvel  # blow it up
    info = sim.step(ref[5])
    assert info.reset == "instability" and sim.metrics.instabilities == 1 and why in sim.log[-1]
    # reset onto the sample being tracked (one behind with lookahead), joints exact, root
    # height only moved by the contact snap
    tracked = ref[5 - int(round(sim.delay_s * 50))]
    assert np.allclose(sim.data.qpos[7:], tracked[7:]) and np.allclose(sim.data.qpos[:2], tracked[:2])
    assert abs(sim.data.qpos[2] - tracked[2]) < 0.01
    for q in ref[6:20]:
        assert sim.step(q).reset == ""
    assert np.all(np.isfinite(sim.data.qpos))


def test_sim_without_harness_detects_falls():
    motion = dance_motion(3.0, seed=3)
    res = run_robot(motion, "physics", harness=False)
    assert res.metrics["falls"] >= 1 and res.metrics["harness_force_n_mean"] == 0.0
    assert np.all(np.isfinite(res.qpos))


# --- live thread -------------------------------------------------------------------------
def test_live_robot_thread_modes_and_errors(clip):
    live = LiveRobot("kinematic").start()
    try:
        def feed(a, b):
            for t in range(a, b):
                live.push_frame(clip.joints[t], clip.rotations[t], clip.root[t], clip.offsets)
                time.sleep(0.002)

        th = threading.Thread(target=feed, args=(0, 15))
        th.start()
        th.join()
        assert live.wait_idle(10)
        q = live.latest_qpos()
        assert q is not None and q.shape == (36,)
        pos, wxyz = live.latest_body_poses()
        assert pos.shape[1] == 3 and wxyz.shape[1] == 4
        live.push_frame(np.zeros((5, 3)), clip.rotations[0], clip.root[0], clip.offsets)  # bad shape
        assert live.wait_idle(10) and live.last_error is not None
        live.set_mode("physics")
        feed(15, 30)
        assert live.wait_idle(10)
        m = live.metrics()
        assert m["mode"] == "physics" and m["frames_done"] >= 30 - m["frames_dropped"] - 1
        live.set_mode("off")
        feed(30, 33)
        assert live.wait_idle(10)
        live.push_frame(None, clip.rotations[40], clip.root[40], clip.offsets)  # FK inside
        live.set_mode("kinematic")
        feed(41, 45)
        assert live.wait_idle(10) and np.all(np.isfinite(live.latest_qpos()))
    finally:
        live.stop()


# --- CLI and visuals ---------------------------------------------------------------------
def test_cli_writes_file(tmp_path, capsys):
    from discoforcing.cli import main

    src = save_motion(tmp_path / "in.npz", dance_motion(1.0, seed=4))
    out = tmp_path / "out.npz"
    assert main(["robot", "--motion", str(src), "--out", str(out), "--mode", "kinematic", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    for key in ("ik_ms_p50", "sim_rtf", "falls", "tracking_error_rad", "torque_saturation", "limit_hits",
                "foot_slip_m", "self_collisions", "harness_force_n_mean"):
        assert key in figures
    with np.load(out) as z:
        assert z["qpos"].shape == (num_outputs(30), 36) and int(z["fps"]) == 50
        assert tuple(z["joint_names"]) == JOINT_NAMES
    assert main(["robot", "--motion", str(tmp_path / "missing.npz"), "--out", str(out)]) == 2


def test_visual_meshes_and_poses():
    from robot.visual import G1Poser, all_vertices_yup, g1_visual_meshes

    meshes = g1_visual_meshes()
    assert len(meshes) == 35
    assert sum(len(v) for _, _, v, _, _ in meshes) < 50_000
    for body, name, V, F, rgba in meshes:
        assert F.max() < len(V) and rgba.shape == (4,)
    pos, wxyz = G1Poser().poses_yup(tpose_qpos())
    assert pos[1, 1] == pytest.approx(0.793)  # pelvis height is y in our world
    verts = np.concatenate(all_vertices_yup(pos, wxyz))
    assert verts[:, 1].min() == pytest.approx(0.0, abs=0.03)  # soles near the floor y = 0
    assert np.ptp(verts[:, 0]) > 1.0  # T-pose arms span x (left/right) in our world
