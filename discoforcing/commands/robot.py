"""``discoforcing robot``: retarget a motion file to the Unitree G1 and simulate it."""
from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("robot", help="retarget a motion .npz to the Unitree G1 (mink) and simulate it (MuJoCo)")
    p.add_argument("--motion", help="input motion .npz (DESIGN.md schema, 30 fps)")
    p.add_argument("--reference", help="instead of --motion: a 50 Hz G1 reference .npz (qpos (N,36); e.g. "
                                        "'data import-g1moves' robot/<clip>.npz), played with no retargeting")
    p.add_argument("--out", help="output .npz: qpos (N,36) at 50 Hz, joint_names, fps, reference")
    p.add_argument("--mode", choices=("kinematic", "physics"), default="physics")
    p.add_argument("--policy", choices=("id", "pd", "pd_gravity", "twist2"), default="id",
                   help="physics tracker: id = inverse dynamics of the reference + PD (default), pd = PD on the "
                        "reference, twist2 = the learned TWIST2 whole-body tracker (stands on its own: use --no-harness)")
    p.add_argument("--no-harness", action="store_true", help="physics without the pelvis harness (id / pd fall)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=handler, robot_command=None)
    sub = p.add_subparsers(dest="robot_command", metavar="{report,human}")
    r = sub.add_parser("report", help="physics on a corpus split, per-style table + PNG (robot/report.py)")
    r.add_argument("--data", required=True, help="corpus directory (index.json)")
    r.add_argument("--split", default="test", help="split to run (default: test)")
    r.add_argument("--out", dest="report_out", required=True, help="output folder (README.md, report.json, PNG)")
    r.add_argument("--max-clips", type=int, default=None, help="at most this many clips (per style), for a quick look")
    r.add_argument("--compare-pd", action="store_true", help="also run the plain PD tracker on every clip")
    r.add_argument("--policy", dest="controllers", action="append", default=None, metavar="NAME[:HARNESS]",
                   help="physics controller, NAME[:harness|:no-harness] (id, pd, pd_gravity, twist2; a bare twist2 has no harness, the others have it unless --no-harness); repeat for rows side by side (default: id)")
    r.add_argument("--no-harness", dest="report_no_harness", action="store_true",
                   help="bare --policy names run without the harness")
    r.add_argument("--json", dest="report_json", action="store_true", help="print the report as JSON")
    r.set_defaults(func=handler)
    h = sub.add_parser("human", help="physics on every imported real dance clip (its own reference), beside a "
                                     "synthesized corpus split and generated motion (robot/human_physics.py)")
    h.add_argument("--data", required=True, help="imported real dance ('data import-g1moves' folder)")
    h.add_argument("--out", dest="report_out", required=True, help="output folder (human_dance.json, human_dance_table.md)")
    h.add_argument("--synth", default=None, help="a synthesized corpus to run beside it (retargeted)")
    h.add_argument("--synth-split", default="test", help="its split(s) (default: test)")
    h.add_argument("--model", default=None, help="a folder of generated motion .npz to run beside it (retargeted)")
    h.add_argument("--max-clips", type=int, default=None, help="at most this many clips per set, for a quick look")
    h.add_argument("--policy", dest="controllers", action="append", default=None, metavar="NAME[:HARNESS]",
                   help="physics controller, NAME[:harness|:no-harness] (id, pd, pd_gravity, twist2; a bare twist2 has no harness, the others have it unless --no-harness); repeat for rows side by side (default: id)")
    h.add_argument("--no-harness", dest="report_no_harness", action="store_true",
                   help="bare --policy names run without the harness")
    h.add_argument("--json", dest="report_json", action="store_true", help="print the report as JSON")
    h.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from core.motion.io import load_motion
    from discoforcing.commands._util import emit
    from robot.run import run_robot
    from robot.sim import POLICIES

    if args.robot_command in ("human", "report"):
        from robot.controllers import parse_controller

        controllers = tuple(parse_controller(c, args.report_no_harness) for c in (args.controllers or ["id"]))
    if args.robot_command == "human":
        from robot.human_physics import physics_report

        rep = physics_report(args.data, args.report_out, synth_dir=args.synth, synth_split=args.synth_split,
                             model_dir=args.model, max_clips=args.max_clips, controllers=controllers)
        emit(rep if args.report_json else {"summary": rep["summary"], "out": args.report_out}, True)
        return 0
    if args.robot_command == "report":
        from robot.report import robot_report

        rep = robot_report(args.data, split=args.split, out_dir=args.report_out, max_clips=args.max_clips,
                           compare_pd=args.compare_pd, controllers=controllers)
        emit(rep if args.report_json else {"styles": len(rep["styles"]), "clips": rep["clips"], "out": rep["out"]},
             args.report_json or args.json)
        return 0
    if bool(args.motion) == bool(args.reference) or not args.out:
        raise ValueError("discoforcing robot: give --out and one of --motion or --reference "
                         "(or use 'discoforcing robot report')")
    if args.reference:
        from robot.reference import play_reference

        result = play_reference(args.reference, args.mode, harness=not args.no_harness, policy=POLICIES[args.policy]())
    else:
        motion = load_motion(args.motion)
        result = run_robot(motion, args.mode, harness=not args.no_harness, policy=POLICIES[args.policy]())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    physics = args.mode == "physics"
    meta = {"motion": str(args.motion or args.reference), "mode": args.mode,
            "policy": args.policy if physics else None, "harness": (not args.no_harness) and physics,
            "controller": (f"{args.policy}, {'no harness' if args.no_harness else 'harness'}" if physics else "kinematic"),
            "metrics": result.metrics}
    if physics and args.policy == "twist2":
        from robot.twist2 import CHECKPOINT

        meta["checkpoint"] = CHECKPOINT
    with open(out, "wb") as fh:
        np.savez(fh, qpos=result.qpos.astype(np.float32), reference=result.reference.astype(np.float32),
                 joint_names=np.asarray(result.joint_names), fps=np.asarray(result.fps),
                 meta=np.asarray(json.dumps(meta, default=float)))
    figures = {k: v for k, v in result.metrics.items() if k != "pos_err_m"}
    figures["out"] = str(out)
    figures["frames"] = int(len(result.qpos))
    emit(figures, args.json)
    return 0
