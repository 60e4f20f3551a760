"""``bench_robot``: the robot-side figures for ``discoforcing bench``.

Retargets a synthetic dance clip (``robot.synthetic.dance_motion``: FK of sinusoidal joint
rotations, 120 BPM) frame by frame, then plays the 50 Hz reference in the physics simulator
(inverse dynamics + PD at 200 Hz by default, harness on; the tracker follows the reference one
50 Hz sample late, which does not change the timing figures). Timings are wall-clock on this machine.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from robot.resample import resample_offline
from robot.run import retarget_motion
from robot.sim import DEFAULT_POLICY, POLICIES, REF_HZ, G1Sim
from robot.synthetic import dance_motion


def bench_robot(seconds: float = 10.0, seed: int = 0, policy: str = DEFAULT_POLICY) -> dict[str, Any]:
    """Returns ``ik_ms_p50``, ``ik_ms_p99`` (per 30 fps frame, warm), ``sim_rtf`` (physics:
    simulated seconds per wall second, 200 Hz PD + contacts + harness), ``sim_ms_p50`` (per
    50 Hz reference step = 4 physics steps), ``kinematic_rtf`` and the physics metrics.
    ``*_cpu_*`` figures use this thread's CPU time instead of the wall clock (robust when
    other processes share the cores). ``policy``: the physics tracker (``robot.sim.POLICIES``;
    default inverse dynamics + PD)."""
    motion = dance_motion(seconds, seed=seed)
    qpos30, stats = retarget_motion(motion)
    ref = resample_offline(qpos30, int(motion.fps), REF_HZ)
    out: dict[str, Any] = {"ik_ms_p50": stats["ik_ms_p50"], "ik_ms_p99": stats["ik_ms_p99"],
                           "ik_cpu_ms_p50": stats["ik_cpu_ms_p50"], "frames": len(motion)}
    for mode in ("kinematic", "physics"):
        sim = G1Sim(mode, policy=POLICIES[policy]())
        ms = []
        t0, c0 = time.perf_counter(), time.thread_time()
        for q in ref:
            ms.append(sim.step(q).ms)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        if mode == "physics":
            out["sim_rtf"] = len(ref) / REF_HZ / wall
            out["sim_cpu_rtf"] = len(ref) / REF_HZ / cpu
            out["sim_ms_p50"] = float(np.median(ms))
            m = sim.metrics.summary()
            out.update({k: m[k] for k in ("tracking_error_rad", "torque_saturation", "limit_hits", "foot_slip_m",
                                           "self_collisions", "harness_force_n_mean", "harness_weight_share",
                                           "harness_moment_nm_mean", "falls", "instabilities")})
            out["policy"] = policy
        else:
            out["kinematic_rtf"] = len(ref) / REF_HZ / wall
    out["pelvis_err_m"] = stats["pelvis_err_m"]
    out["feet_err_m"] = stats["feet_err_m"]
    out["wrist_err_m"] = stats["wrist_err_m"]
    return out


# (label, policy, G1Sim keyword arguments): "pd_legacy" is the tracker before the
# inverse-dynamics work (plain PD, backward differences, no contact snap).
TRACKERS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("pd_legacy", "pd", {"lookahead": 0, "contact_snap": False}),
    ("pd", "pd", {}),
    ("id_causal", "id", {"lookahead": 0}),
    ("id", "id", {}),
)


def compare_trackers(seconds: float = 10.0, seed: int = 0) -> dict[str, dict[str, Any]]:
    """Physics figures of each tracker in ``TRACKERS`` on the same retargeted synthetic dance
    (``sim_cpu_rtf``: simulated seconds per CPU second of this thread, robust to a busy machine)."""
    motion = dance_motion(seconds, seed=seed)
    qpos30, _ = retarget_motion(motion)
    ref = resample_offline(qpos30, int(motion.fps), REF_HZ)
    out: dict[str, dict[str, Any]] = {}
    keys = ("harness_force_n_mean", "harness_lift_n_mean", "harness_weight_share", "harness_moment_nm_mean",
            "tracking_error_rad", "torque_saturation", "self_collisions", "reference_self_collisions",
            "self_collision_depth_max_m", "limit_hits", "foot_slip_m", "falls", "instabilities")
    for label, policy, kw in TRACKERS:
        sim = G1Sim("physics", policy=POLICIES[policy](), **kw)
        c0 = time.thread_time()
        for q in ref:
            sim.step(q)
        cpu = time.thread_time() - c0
        m = sim.metrics.summary()
        out[label] = {k: m[k] for k in keys} | {"sim_rtf": sim.rtf, "sim_cpu_rtf": len(ref) / REF_HZ / cpu,
                                                 "self_collision_pairs": dict(list(m["self_collision_pairs"].items())[:3])}
    return out


if __name__ == "__main__":  # python -m robot.bench [seconds] [seed]
    import json
    import sys

    args = [float(a) for a in sys.argv[1:3]]
    print(json.dumps(compare_trackers(args[0] if args else 10.0, int(args[1]) if len(args) > 1 else 0), indent=1, default=float))
