"""The TWIST2 tracker with no harness on every imported G1 Moves take, under one outer-loop setting.

    python docs/experiments/twist2_outer_loop.py DATA [--loop none|P,PMAX,Y,YMAX[,V[,VTAU[,REFTAU]]]]
        [--takes NAME,NAME] [--out FILE.json]

DATA is a ``discoforcing data import-g1moves`` folder; ``--loop`` gives ``robot.twist2.OuterLoop``'s
fields in order (``none``: the bare command, no position or heading feedback). Prints one line per
take and the length-weighted totals; ``--out`` writes them as JSON.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from robot.reference import load_reference
from robot.run import simulate_reference
from robot.twist2 import NO_OUTER_LOOP, OuterLoop, Twist2Policy

KEYS = ("seconds", "falls", "tracking_error_rad", "root_distance_m_mean", "root_distance_m_max",
        "torque_saturation", "foot_slip_m_per_s", "sim_rtf")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("data", type=Path)
    ap.add_argument("--loop", default="default")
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
        _, m, log, _ = simulate_reference(ref, "physics", harness=False, policy=Twist2Policy(outer_loop=loop))
        r = {"id": f.stem, **{k: m[k] for k in KEYS}, "log": log[:5]}
        rows.append(r)
        print(f"{f.stem:28s} {r['seconds']:6.1f} s  falls {r['falls']}  joints {r['tracking_error_rad']:.3f} rad  "
              f"root {r['root_distance_m_mean']:.2f} m (max {r['root_distance_m_max']:.2f})", flush=True)
    w = np.array([r["seconds"] for r in rows])
    w = w / w.sum()
    total = {"takes": len(rows), "falls": int(sum(r["falls"] for r in rows)),
             "takes_with_a_fall": int(sum(r["falls"] > 0 for r in rows)),
             **{k: float(w @ [r[k] for r in rows]) for k in KEYS[2:] if k != "root_distance_m_max"}}
    print(json.dumps(total))
    if a.out:
        a.out.write_text(json.dumps({"loop": loop.__dict__, "total": total, "per_take": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
