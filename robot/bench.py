"""``bench_robot``: the robot-side figures for ``discoforcing bench``.

Retargets a synthetic dance clip (``robot.synthetic.dance_motion``: FK of sinusoidal joint
rotations, 120 BPM) frame by frame, then plays the 50 Hz reference in the physics simulator
(PD at 200 Hz, harness on). Timings are wall-clock on this machine.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from robot.resample import resample_offline
from robot.run import retarget_motion
from robot.sim import REF_HZ, G1Sim
from robot.synthetic import dance_motion


def bench_robot(seconds: float = 10.0, seed: int = 0) -> dict[str, Any]:
    """Returns ``ik_ms_p50``, ``ik_ms_p99`` (per 30 fps frame, warm), ``sim_rtf`` (physics:
    simulated seconds per wall second, 200 Hz PD + contacts + harness), ``sim_ms_p50`` (per
    50 Hz reference step = 4 physics steps), ``kinematic_rtf`` and the physics metrics.
    ``*_cpu_*`` figures use this thread's CPU time instead of the wall clock (robust when
    other processes share the cores)."""
    motion = dance_motion(seconds, seed=seed)
    qpos30, stats = retarget_motion(motion)
    ref = resample_offline(qpos30, int(motion.fps), REF_HZ)
    out: dict[str, Any] = {"ik_ms_p50": stats["ik_ms_p50"], "ik_ms_p99": stats["ik_ms_p99"],
                           "ik_cpu_ms_p50": stats["ik_cpu_ms_p50"], "frames": len(motion)}
    for mode in ("kinematic", "physics"):
        sim = G1Sim(mode)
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
                                           "self_collisions", "harness_force_n_mean", "falls", "instabilities")})
        else:
            out["kinematic_rtf"] = len(ref) / REF_HZ / wall
    out["pelvis_err_m"] = stats["pelvis_err_m"]
    out["feet_err_m"] = stats["feet_err_m"]
    out["wrist_err_m"] = stats["wrist_err_m"]
    return out
