"""The model's generated dance on the G1 in physics, learned controller (no harness) beside id + harness.

    python docs/experiments/twist2_model_dance.py DIR [--out FILE.json]

DIR holds generated motion ``.npz`` files (``discoforcing eval protocol --data CORPUS --out DIR``).
Each clip is retargeted and played by both controllers (``robot.report.run_clip``); prints one line
per clip and controller, and the totals.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from core.motion.io import load_motion
from robot.controllers import Controller
from robot.report import run_clip

KEYS = ("seconds", "falls", "tracking_error_rad", "root_distance_m_mean", "torque_saturation",
        "harness_weight_share", "sim_cpu_rtf")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dir", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    files = sorted(a.dir.glob("*.npz"))
    if not files:
        raise SystemExit(f"{a.dir}: no generated .npz motion files")
    out: dict[str, list] = {}
    for ctl in (Controller("twist2", False), Controller("id", True)):
        for f in files:
            fig, _ = run_clip(load_motion(f), controller=ctl)
            row = {"id": f.stem, **{k: fig[k] for k in KEYS}, "log": fig["log"]}
            out.setdefault(ctl.label, []).append(row)
            print(f"{ctl.label:20s} {f.stem:16s} {row['seconds']:5.1f} s falls {row['falls']} "
                  f"joints {row['tracking_error_rad']:.3f} root {row['root_distance_m_mean']:.2f} m", flush=True)
    total = {}
    for label, rows in out.items():
        s = sum(r["seconds"] for r in rows)
        total[label] = {"clips": len(rows), "seconds": s, "falls": sum(r["falls"] for r in rows),
                        **{k: sum(r[k] * r["seconds"] for r in rows) / s for k in KEYS[2:]}}
    print(json.dumps(total, indent=1))
    if a.out:
        a.out.write_text(json.dumps({"total": total, "per_clip": out}, indent=1) + "\n")


if __name__ == "__main__":
    main()
