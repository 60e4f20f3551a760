"""Physics mode: the inverse-dynamics tracker, the harness as a measure, self-contact
accounting, the look-ahead alignment and the corpus report."""
from __future__ import annotations

import json

import numpy as np
import pytest

from core.motion.io import save_motion
from robot.resample import resample_offline
from robot.retarget import Retargeter, standing_qpos
from robot.run import retarget_motion, simulate_reference
from robot.sim import DEFAULT_POLICY, POLICIES, Action, G1Sim, InverseDynamicsPolicy
from robot.synthetic import dance_motion


@pytest.fixture(scope="module")
def standing():
    q = standing_qpos()
    rt = Retargeter()
    rt.configuration.update(q)
    q[2] -= rt.lowest_point()  # soles on the floor
    return q


@pytest.fixture(scope="module")
def dance_ref():
    q30, _ = retarget_motion(dance_motion(2.0, seed=5))
    return resample_offline(q30)


def test_inverse_dynamics_lets_the_legs_carry_the_weight(standing):
    assert DEFAULT_POLICY == "id"
    out = {}
    for name in ("pd", "id"):
        sim = G1Sim("physics", policy=POLICIES[name]())
        for _ in range(50):
            sim.step(standing)
        out[name] = sim.metrics.summary()
    # plain PD: the legs sag and the weld holds most of the 327 N; with the feedforward the
    # floor carries it and the harness almost nothing
    assert out["pd"]["harness_lift_n_mean"] > 200 and out["pd"]["harness_weight_share"] > 0.6
    assert abs(out["id"]["harness_lift_n_mean"]) < 30 and out["id"]["harness_force_n_mean"] < 40
    assert out["id"]["tracking_error_rad"] < 0.25 * out["pd"]["tracking_error_rad"]
    p = InverseDynamicsPolicy()
    from robot.sim import Reference

    tau = p.torques(Reference(standing, np.zeros(35), np.zeros(35)))
    assert p.support_points == 8 and p.residual_n < 5.0
    assert p.contact_force_n == pytest.approx(327.1, rel=0.03)  # the floor takes the weight
    assert tau.shape == (29,) and np.all(np.isfinite(tau))


def test_dance_physics_id_beats_pd(dance_ref):
    res = {}
    for name in ("pd", "id"):
        _, m, _, tr = simulate_reference(dance_ref, "physics", policy=POLICIES[name]())
        res[name] = m
        assert m["falls"] == 0 and m["instabilities"] == 0
    print({n: {k: round(res[n][k], 3) for k in ("harness_force_n_mean", "harness_weight_share", "tracking_error_rad",
                                                 "torque_saturation", "self_collisions")} for n in res})
    assert res["id"]["harness_weight_share"] < 0.5 * res["pd"]["harness_weight_share"]
    assert res["id"]["harness_force_n_mean"] < res["pd"]["harness_force_n_mean"]
    assert res["id"]["tracking_error_rad"] < res["pd"]["tracking_error_rad"]
    assert res["id"]["torque_saturation"] < 0.01
    assert len(tr["harness_lift_n"]) == len(dance_ref)


def test_lookahead_alignment_and_delay(dance_ref):
    sim = G1Sim("physics")
    assert sim.delay_s == pytest.approx(0.02) and G1Sim("kinematic").delay_s == 0.0
    assert G1Sim("physics", lookahead=0).delay_s == 0.0
    with pytest.raises(ValueError):
        G1Sim("physics", lookahead=2)
    q, m, _, _ = simulate_reference(dance_ref[:40], "physics", sim=sim)
    assert q.shape == (40, 36)
    # aligned: joint error against the same-index reference is small (not one sample off)
    err_aligned = np.abs(q[5:, 7:] - dance_ref[5:40, 7:]).mean()
    err_shifted = np.abs(q[5:, 7:] - dance_ref[4:39, 7:]).mean()
    assert err_aligned < err_shifted and m["policy"] == "id" and m["sim_delay_s"] == pytest.approx(0.02)


def test_bad_feedforward_is_logged_and_dropped(standing):
    class Bad:
        def reset(self, qpos):
            pass

        def act(self, obs, reference):
            return Action(reference.qpos[7:], np.full(29, np.nan))

    sim = G1Sim("physics", policy=Bad())
    for _ in range(3):
        sim.step(standing)
    assert any("feedforward" in line for line in sim.log) and np.all(np.isfinite(sim.data.qpos))


def test_self_contacts_are_real_overlaps_with_names_and_depths(standing):
    from robot.metrics import adjacent_body_pairs, self_contacts

    sim = G1Sim("kinematic")
    m = sim.model
    # upper arms pressed into the torso: shoulders rolled in
    q = standing.copy()
    j = {n: 7 + i for i, n in enumerate(sim.g1.joint_names)}
    q[j["left_shoulder_roll_joint"]] = -0.25
    q[j["right_shoulder_roll_joint"]] = 0.25
    q[j["left_elbow_joint"]] = q[j["right_elbow_joint"]] = 0.0
    sim.step(q)
    s = sim.metrics.summary()
    found = self_contacts(m, sim.data, adjacent_body_pairs(m))
    assert s["self_collisions"] == len(found) > 0 and s["self_collision_samples"] == 1
    assert s["self_collision_depth_max_m"] > 0 and all(d > 0 for *_, d in found)
    assert any("torso_collision" in k and ("elbow" in k or "shoulder" in k) for k in s["self_collision_pairs"])
    # the XML's excluded joint neighbours never show up, nor parent/child pairs
    for i in range(sim.data.ncon):
        c = sim.data.contact[i]
        b = tuple(sorted((int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2]))))
        assert b[0] == 0 or b not in adjacent_body_pairs(m)
        names = {m.body(b[0]).name, m.body(b[1]).name}
        assert names not in ({"left_elbow_link", "left_wrist_pitch_link"}, {"pelvis", "left_hip_roll_link"})
    # physics also counts what the reference pose itself has
    ps = G1Sim("physics")
    for _ in range(3):
        ps.step(q)
    assert ps.metrics.summary()["reference_self_collisions"] > 0


def test_report_on_a_tiny_corpus(tmp_path, capsys):
    from discoforcing.cli import main

    data = tmp_path / "corpus"
    (data / "motion").mkdir(parents=True)
    clips = []
    for i, style in enumerate(("house", "waltz")):
        save_motion(data / "motion" / f"c{i}.npz", dance_motion(1.0, seed=10 + i, amplitude=0.6 + 0.4 * i))
        clips.append({"id": f"c{i}", "motion": f"motion/c{i}.npz", "audio": None, "split": "test", "style": style,
                      "seconds": 1.0, "licence": "generated"})
    clips.append(dict(clips[0], id="tr", split="train"))
    (data / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "sr": 22050, "source": "synth", "clips": clips}))
    out = tmp_path / "docs"
    assert main(["robot", "report", "--data", str(data), "--split", "test", "--out", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["clips"] == 2 and set(rep["styles"]) == {"house", "waltz"}
    for s in rep["styles"].values():
        for k in ("falls", "torque_saturation", "harness_force_n_mean", "harness_weight_share", "tracking_error_rad",
                  "limit_hits", "foot_slip_m_per_s", "self_collisions", "pelvis_err_m", "feet_err_m", "wrist_err_m",
                  "ref_penetration_max_m", "plausible_unaided"):
            assert k in s
        assert s["feet_err_m"] < 0.03 and s["pelvis_err_m"] < 0.03
    assert (out / "report.json").is_file() and (out / "table.md").read_text().count("\n") >= 3
    png = (out / "harness_and_poses.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    with pytest.raises(ValueError):
        from robot.report import robot_report

        robot_report(data, split="val", out_dir=out)
    assert main(["robot", "--out", str(out / "x.npz")]) == 2  # --motion is still required without 'report'
