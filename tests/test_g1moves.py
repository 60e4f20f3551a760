"""G1 Moves import (robot/g1moves.py, robot/smpl_fit.py), playback of a reference, and the distance to human dance.

The captures are never in the repository: these tests write their own few seconds of CSV from
the vendored G1 model. The one test that reads the real data takes its folder from the
environment variable DISCOFORCING_G1MOVES and skips without it.
"""
import json
import os
from pathlib import Path

import numpy as np
import pytest

from core.motion.canonical import facing_angle
from core.motion.io import load_motion
from robot.g1moves import G1MovesError, import_g1moves, read_g1moves_csv
from robot.reference import load_reference, play_reference
from robot.smpl_fit import FEET, fit_smpl, g1_kinematics
from robot.model import JOINT_NAMES, NQ, load_g1
from robot.resample import num_outputs

J = {n: 7 + i for i, n in enumerate(JOINT_NAMES)}


def g1_dance(seconds=3.0, fps=60, yaw=0.0, travel=(0.0, 0.0), tempo_hz=1.0, bend=0.35, phase=0.0):
    """A G1 qpos clip (T, 36), wxyz: knees bob, arms swing, the waist turns, feet on the floor."""
    T = int(round(seconds * fps))
    t = np.arange(T) / fps
    q = np.zeros((T, NQ))
    s = 0.5 * (1 - np.cos(2 * np.pi * tempo_hz * t + phase))
    for side in ("left", "right"):
        q[:, J[f"{side}_knee_joint"]] = bend * s
        q[:, J[f"{side}_hip_pitch_joint"]] = -0.5 * bend * s
        q[:, J[f"{side}_ankle_pitch_joint"]] = -0.5 * bend * s
        q[:, J[f"{side}_elbow_joint"]] = 0.8
    q[:, J["left_shoulder_pitch_joint"]] = 0.6 * np.sin(2 * np.pi * tempo_hz * t + phase)
    q[:, J["right_shoulder_pitch_joint"]] = -0.6 * np.sin(2 * np.pi * tempo_hz * t + phase)
    q[:, J["waist_yaw_joint"]] = 0.3 * np.sin(np.pi * tempo_hz * t)
    q[:, 0] = np.linspace(0, travel[0], T)
    q[:, 1] = np.linspace(0, travel[1], T)
    q[:, 3] = np.cos(yaw / 2)
    q[:, 6] = np.sin(yaw / 2)
    q[:, 2] = 0.793
    kin = g1_kinematics(q)
    low = np.minimum(kin.sole_points("left")[..., 2].min(1), kin.sole_points("right")[..., 2].min(1))
    q[:, 2] -= low  # lowest sole on the floor every frame
    return q


def write_csv(path: Path, q: np.ndarray) -> Path:
    """The G1 Moves row layout: root xyz, quaternion x y z w, 29 joints."""
    rows = np.concatenate([q[:, :3], q[:, 4:7], q[:, 3:4], q[:, 7:]], axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, rows, delimiter=",", fmt="%.6f")
    return path


@pytest.fixture(scope="module")
def src(tmp_path_factory):
    d = tmp_path_factory.mktemp("g1moves")
    for i, (name, kw) in enumerate([("J_A", {}), ("J_B", {"tempo_hz": 1.5, "yaw": 1.0}),
                                     ("B_C", {"travel": (0.6, 0.0), "bend": 0.2}), ("J_D", {"tempo_hz": 0.7, "phase": 1.0})]):
        write_csv(d / "dance" / name / "retarget" / f"{name}.csv", g1_dance(seconds=4.0, **kw))
    return d


@pytest.fixture(scope="module")
def corpus(src, tmp_path_factory):
    out = tmp_path_factory.mktemp("g1corpus")
    rep = import_g1moves(src, out)
    return out, rep


def test_read_reorders_the_quaternion_and_keeps_joints(tmp_path):
    q = g1_dance(seconds=2.5, yaw=0.7)
    got = read_g1moves_csv(write_csv(tmp_path / "a.csv", q))
    assert got.shape == q.shape
    np.testing.assert_allclose(got[:, 3:7], q[:, 3:7], atol=2e-6)
    np.testing.assert_allclose(got[:, 7:], q[:, 7:], atol=2e-6)


@pytest.mark.parametrize("bad,expect", [
    ("columns", "columns"), ("nan", "NaN"), ("limit", "outside its limits"), ("floor", "never come within"),
    ("sink", "below the floor"), ("short", "need at least"), ("quat", "norm"),
])
def test_each_bad_file_gets_a_clear_error(tmp_path, bad, expect):
    q = g1_dance(seconds=2.5)
    if bad == "nan":
        q[40, 12] = np.nan
    elif bad == "limit":
        q[10, J["left_knee_joint"]] = 3.5
    elif bad == "floor":
        q[:, 2] += 0.3
    elif bad == "sink":
        q[50:60, 2] -= 0.1
    elif bad == "short":
        q = q[:60]
    elif bad == "quat":
        q[5, 3:7] *= 1.5
    path = tmp_path / f"{bad}.csv"
    write_csv(path, q)
    if bad == "columns":
        np.savetxt(path, np.zeros((200, 30)), delimiter=",")
    from robot.g1moves import check_feet

    with pytest.raises(G1MovesError, match=expect) as e:
        qq = read_g1moves_csv(path)
        check_feet(path, g1_kinematics(qq))
    assert str(path) in str(e.value)


def test_import_writes_reference_and_body_and_reports_bad_files(src, tmp_path):
    import shutil

    both = tmp_path / "src"
    shutil.copytree(src, both / "good")
    q = g1_dance(seconds=2.5)
    q[:, 2] += 0.4  # floating
    write_csv(both / "bad" / "X_bad.csv", q)
    out = tmp_path / "out"
    rep = import_g1moves(both, out)
    assert rep["clips"] == 4
    assert [f["name"] for f in rep["failed"]] == ["X_bad.csv"]
    assert "never come within" in rep["failed"][0]["error"]
    index = json.loads((out / "index.json").read_text())
    assert {c["split"] for c in index["clips"]} == {"train", "test"}
    assert index["failed"] == rep["failed"]
    assert "CC BY 4.0" in index["licence"]


def test_reference_is_50hz_qpos_of_the_capture(corpus, src):
    out, rep = corpus
    ref, meta = load_reference(out / "robot" / "J_A.npz")
    q60 = read_g1moves_csv(src / "dance" / "J_A" / "retarget" / "J_A.csv")
    assert ref.shape == (num_outputs(len(q60), 60, 50), NQ)
    np.testing.assert_allclose(ref[0], q60[0], atol=1e-6)
    np.testing.assert_allclose(ref[5], q60[6], atol=1e-6)  # t = 0.1 s in both
    assert "CC BY 4.0" in meta["licence"]


def test_body_clip_is_a_valid_motion_without_audio_on_the_floor(corpus):
    out, rep = corpus
    for c in json.loads((out / "index.json").read_text())["clips"]:
        m = load_motion(out / c["motion"])
        assert m.audio is None and m.fps == 30
        assert len(m) == 120  # 4 s at 30 fps
        assert m.joints[..., 1].min() > -1e-4  # nothing under the floor
        assert m.joints[:, [7, 8, 10, 11], 1].min() < 0.01  # and the feet are on it
    fe = rep["fit_error"]["per_joint_cm"]
    assert set(fe) >= {"pelvis", "left_wrist", "right_knee"}
    assert rep["fit_error"]["mean_cm"] < 3.0
    assert all(v["max"] >= v["mean"] >= 0 for v in fe.values())


def test_fit_keeps_heading_travel_and_planted_feet():
    yaw = 1.2
    q = g1_dance(seconds=3.0, yaw=yaw, travel=(0.0, 0.0))[::2]
    fit = fit_smpl(q)
    assert np.abs(facing_angle(fit.joints) - yaw).max() < 0.35  # the waist turns the shoulders by up to 0.3
    assert abs(np.median(facing_angle(fit.joints)) - yaw) < 0.1
    # both G1 feet stand still on the floor all clip long: so do the body's
    assert fit.contact.mean() > 0.9
    for ankle, toe, _ in FEET:
        drift = np.linalg.norm(fit.joints[:, ankle, [0, 2]] - fit.joints[0, ankle, [0, 2]], axis=-1).max()
        assert drift < 0.01
    # travel: the G1 walks 0.8 m along its x (= our z): the body's pelvis travels with it, scaled
    q2 = g1_dance(seconds=3.0, travel=(0.8, 0.0))[::2]
    fit2 = fit_smpl(q2)
    dz = fit2.root[-1, 2] - fit2.root[0, 2]
    assert dz == pytest.approx(0.8 * fit2.scale, rel=0.05)
    assert abs(fit2.root[-1, 0] - fit2.root[0, 0]) < 0.02


def test_the_g1_reduced_skeleton_leaves_spine_neck_collars_rigid(corpus):
    out, _ = corpus
    m = load_motion(out / "motion" / "J_B.npz")
    for j in (6, 9, 12, 13, 14, 15):  # spine2, spine3, neck, collars, head: on spine1
        np.testing.assert_allclose(m.rotations[:, j], np.broadcast_to(np.eye(3), m.rotations[:, j].shape), atol=1e-5)
    bend = np.linalg.norm(m.rotations[:, 3] - np.eye(3), axis=(1, 2))
    assert bend.max() > 0.1  # the waist turn arrives at spine1


def test_play_reference_kinematic_and_physics(corpus):
    out, _ = corpus
    res = play_reference(out / "robot" / "J_A.npz", "kinematic")
    np.testing.assert_allclose(res.qpos, res.reference, atol=1e-9)
    phys = play_reference(out / "robot" / "J_A.npz", "physics")
    assert phys.qpos.shape == phys.reference.shape
    assert phys.metrics["falls"] == 0
    assert phys.metrics["tracking_error_rad"] < 0.2


def test_load_reference_rejects_bad_files(tmp_path):
    p = tmp_path / "r.npz"
    np.savez(p, qpos=np.zeros((10, 30)))
    with pytest.raises(ValueError, match="shape"):
        load_reference(p)
    with pytest.raises(FileNotFoundError):
        load_reference(tmp_path / "none.npz")


def test_cli_import_and_robot_reference(src, tmp_path, capsys):
    from discoforcing.cli import main

    out = tmp_path / "c"
    assert main(["data", "import-g1moves", "--src", str(src), "--out", str(out), "--max-clips", "1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["clips"] == 1
    res = tmp_path / "r.npz"
    assert main(["robot", "--reference", str(out / "robot" / "B_C.npz"), "--out", str(res), "--mode", "kinematic",
                 "--json"]) == 0
    figs = json.loads(capsys.readouterr().out)
    assert figs["frames"] == num_outputs(240, 60, 50)
    with np.load(res) as z:
        assert z["qpos"].shape == (figs["frames"], NQ)
    assert main(["robot", "--out", str(res)]) == 2
    assert "one of --motion or --reference" in capsys.readouterr().err


def test_human_distance_floor_and_ordering(corpus, tmp_path):
    from core.eval.human import human_distance, markdown, windows

    assert [len(w) for w in windows(np.zeros((250, 22, 3)), 100)] == [100, 100, 100]
    assert windows(np.zeros((40, 22, 3)), 100) == []
    out, _ = corpus
    # a "dance" that stands still: farther from the real dance than its own held-out half
    still = tmp_path / "still"
    still.mkdir()
    from core.motion.io import save_motion

    for c in sorted((out / "motion").glob("*.npz")):
        m = load_motion(c)
        m.rotations[:] = m.rotations[:1]
        m.root[:] = m.root[:1]
        m.joints = None
        m.features = None
        m.__post_init__()
        save_motion(still / c.name, m)
    res = human_distance(out, {"itself": (out, None), "still": (still, None)}, window_s=1.0, n_splits=3)
    rows = res["rows"]
    assert rows["itself"]["vs_all_real"]["fid_k"] == pytest.approx(0.0, abs=1e-4)
    assert rows["still"]["fid_k"] > rows["real (held-out half)"]["fid_k"]
    assert rows["still"]["div_k"] < rows["itself"]["div_k"]
    assert "split-half floor" in markdown(res)


@pytest.mark.skipif(not os.environ.get("DISCOFORCING_G1MOVES"),
                    reason="set DISCOFORCING_G1MOVES to the G1 Moves folder to test on the real captures")
def test_real_captures_import(tmp_path):
    src = Path(os.environ["DISCOFORCING_G1MOVES"])
    rep = import_g1moves(src, tmp_path / "real", max_clips=2)
    assert rep["failed"] == [] and rep["clips"] == 2
    assert rep["fit_error"]["mean_cm"] < 3.0


def test_studio_link_plays_the_reference_directly(corpus):
    from types import SimpleNamespace

    from studio.robot_link import RobotLink, reference_for

    out, _ = corpus
    ref = reference_for(out / "motion" / "J_A.npz")
    assert ref == out / "robot" / "J_A.npz"
    assert reference_for(out / "index.json") is None
    link = RobotLink("kinematic", reference=ref)
    try:
        assert link.available
        link.push(SimpleNamespace(index=60))  # 2 s at 30 fps = sample 100 at 50 Hz
        assert link.robot.wait_idle(10.0)
        q, _ = load_reference(ref)
        np.testing.assert_allclose(link.robot.latest_qpos(), q[100], atol=1e-6)
        link.set_mode("physics")
        link.push(SimpleNamespace(index=90))
        assert link.robot.wait_idle(10.0)
        assert link.metrics()["samples_done"] == 151  # samples 0..150, the last 50 in physics
        assert link.last_error() is None
    finally:
        link.close()


def test_physics_report_every_clip_is_a_row(corpus, tmp_path, capsys):
    from discoforcing.cli import main

    out, _ = corpus
    assert main(["robot", "human", "--data", str(out), "--out", str(tmp_path), "--max-clips", "2"]) == 0
    rep = json.loads((tmp_path / "human_dance.json").read_text())
    assert [f["id"] for f in rep["per_clip"]["human"]] == ["B_C", "J_A"]
    s = rep["summary"]["human"]
    assert s["clips"] == 2 and s["failed_clips"] == [] and s["falls"] == 0
    table = (tmp_path / "human_dance_table.md").read_text()
    assert "| B_C (train) |" in table and "harness weight share" in table


def test_reground_puts_the_standing_foot_on_the_floor_and_keeps_a_hop():
    from robot.g1moves import reground

    q = g1_dance(seconds=3.0, bend=0.0)
    q[:, 2] += np.linspace(0.0, 0.04, len(q))  # the floor drifts 4 cm over the take
    hop = slice(80, 100)
    q[hop, 2] += 0.15  # and the dancer hops
    out, info = reground(q)
    kin = g1_kinematics(out)
    low = np.minimum(kin.sole_points("left")[..., 2].min(1), kin.sole_points("right")[..., 2].min(1))
    stand = np.ones(len(q), bool)
    stand[75:105] = False
    assert np.abs(low[stand]).max() < 0.005
    assert low[hop].min() > 0.12  # the hop keeps its height above the floor
    assert info["shift_max_abs_m"] == pytest.approx(0.04, abs=0.005)


def test_cli_eval_human_writes_the_page(corpus, tmp_path, capsys):
    from discoforcing.cli import main

    out, _ = corpus
    doc = tmp_path / "human_dance.md"
    assert main(["eval", "human", "--ref", str(out), "--set", f"itself={out}:test", "--window-s", "1", "--splits", "2",
                 "--doc", str(doc), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["rows"]["itself"]["clips"] == 2 and res["reference"]["clips"] == 2
    assert "| itself |" in doc.read_text() and doc.with_suffix(".json").is_file()
    assert main(["eval", "human", "--ref", str(out), "--set", "broken"]) == 2
