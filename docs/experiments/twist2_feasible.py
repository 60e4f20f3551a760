"""The TWIST2 tracker with no harness on imported G1 Moves takes, under one outer-loop setting and
the reference-feasibility and start-up options of ``robot.twist2.Twist2Policy``.

    python docs/experiments/twist2_feasible.py DATA [--loop none|default|P,PMAX,Y,YMAX,V,VTAU,REFTAU,DEADBAND]
        [--acc RAD_S2] [--start-standing] [--onnx FILE] [--jitter RAD --seed N] [--ease S] [--takes NAME,NAME]
        [--out FILE.json]

DATA is a ``discoforcing data import-g1moves`` folder; ``--loop`` gives ``robot.twist2.OuterLoop``'s
fields in order (``none``: the bare command, no position or heading feedback; ``default``: the
shipped loop). ``--acc``: the joint-reference acceleration limit (0: off); ``--start-standing``: start each take
from the standing pose and ease into its first frame; ``--onnx``: another checkpoint; ``--jitter``:
seeded Gaussian noise of this standard deviation on the reference joints (no method change: how
far the falls of one run move from a perturbation too small to see); ``--ease``: the ease from a
reset pose into the reference, s (``robot.twist2.EASE_S`` by default).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from robot.reference import load_reference
from robot.run import simulate_reference
from robot.twist2 import EASE_S, NO_OUTER_LOOP, OuterLoop, Twist2Policy

KEYS = ("seconds", "falls", "tracking_error_rad", "root_distance_m_mean", "root_distance_m_max",
        "torque_saturation", "foot_slip_m_per_s", "sim_rtf")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", type=Path)
    ap.add_argument("--loop", default="default")
    ap.add_argument("--acc", type=float, default=0.0)
    ap.add_argument("--start-standing", action="store_true")
    ap.add_argument("--onnx", type=Path, default=None)
    ap.add_argument("--ease", type=float, default=EASE_S)
    ap.add_argument("--jitter", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--takes", default=None, help="only takes whose name contains one of these (comma-separated)")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    loop = (NO_OUTER_LOOP if a.loop == "none" else OuterLoop() if a.loop == "default"
            else OuterLoop(*[float(x) for x in a.loop.split(",")]))
    files = sorted((a.data / "robot").glob("*.npz"))
    if a.takes:
        files = [f for f in files if any(k in f.stem for k in a.takes.split(","))]
    if not files:
        raise SystemExit(f"{a.data}: no robot/*.npz references")
    rows = []
    for f in files:
        ref, _ = load_reference(f)
        if a.jitter > 0.0:
            ref[:, 7:] += np.random.default_rng([a.seed, len(rows)]).normal(0.0, a.jitter, ref[:, 7:].shape)
        pol = Twist2Policy(onnx_path=a.onnx, outer_loop=loop, joint_acc_max=a.acc, start_standing=a.start_standing,
                           ease_s=a.ease)
        _, m, log, _ = simulate_reference(ref, "physics", harness=False, policy=pol)
        r = {"id": f.stem, **{k: m[k] for k in KEYS}, "log": log[:5]}
        rows.append(r)
        print(f"{f.stem:28s} {r['seconds']:6.1f} s  falls {r['falls']}  joints {r['tracking_error_rad']:.3f} rad  "
              f"root {r['root_distance_m_mean']:.2f} m (max {r['root_distance_m_max']:.2f})", flush=True)
    w = np.array([r["seconds"] for r in rows])
    w = w / w.sum()
    total = {"takes": len(rows), "falls": int(sum(r["falls"] for r in rows)),
             "takes_with_a_fall": int(sum(r["falls"] > 0 for r in rows)),
             **{k: float(w @ [r[k] for r in rows]) for k in KEYS[2:] if k != "root_distance_m_max"}}
    print(json.dumps(total), flush=True)
    if a.out:
        a.out.write_text(json.dumps({"loop": loop.__dict__, "acc": a.acc, "start_standing": a.start_standing,
                                     "onnx": str(a.onnx or "default"),
                                     "jitter": a.jitter, "seed": a.seed, "ease_s": a.ease, "total": total, "per_take": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
