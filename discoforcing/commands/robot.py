"""``discoforcing robot``: retarget a motion file to the Unitree G1 and simulate it."""
from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("robot", help="retarget a motion .npz to the Unitree G1 (mink) and simulate it (MuJoCo)")
    p.add_argument("--motion", required=True, help="input motion .npz (DESIGN.md schema, 30 fps)")
    p.add_argument("--out", required=True, help="output .npz: qpos (N,36) at 50 Hz, joint_names, fps, reference")
    p.add_argument("--mode", choices=("kinematic", "physics"), default="physics")
    p.add_argument("--policy", choices=("pd", "pd_gravity"), default="pd", help="physics tracker (default: PD on the reference)")
    p.add_argument("--no-harness", action="store_true", help="physics without the pelvis harness (the G1 falls)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from core.motion.io import load_motion
    from discoforcing.commands._util import emit
    from robot.run import run_robot
    from robot.sim import POLICIES

    motion = load_motion(args.motion)
    result = run_robot(motion, args.mode, harness=not args.no_harness, policy=POLICIES[args.policy]())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"motion": str(args.motion), "mode": args.mode, "policy": args.policy, "harness": not args.no_harness,
            "metrics": result.metrics}
    with open(out, "wb") as fh:
        np.savez(fh, qpos=result.qpos.astype(np.float32), reference=result.reference.astype(np.float32),
                 joint_names=np.asarray(result.joint_names), fps=np.asarray(result.fps),
                 meta=np.asarray(json.dumps(meta, default=float)))
    figures = {k: v for k, v in result.metrics.items() if k != "pos_err_m"}
    figures["out"] = str(out)
    figures["frames"] = int(len(result.qpos))
    emit(figures, args.json)
    return 0
