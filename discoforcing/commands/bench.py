"""discoforcing bench: per-tick cost of the engine, the music encoders, and the robot."""
from __future__ import annotations

from discoforcing.commands._util import emit


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmark the streaming engine (and robot) on this machine")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--checkpoint")
    p.add_argument("--window", type=int, default=None, metavar="L", help="l: window in tokens (default: the checkpoint's)")
    p.add_argument("--sampler", choices=["tg", "cfg"], default="tg")
    p.add_argument("--encoder", choices=["vqpae", "librosa"], default="vqpae")
    p.add_argument("--long-minutes", type=float, default=0.0, help="also run a stream this long and compare tick cost at 1 min vs the end")
    p.add_argument("--batches", default="1,4,16", help="concurrent batched streams to time (comma list, empty for none)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--no-robot", action="store_true")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from core.bench import bench_engine
    from core.engine import default_controls
    from core.model.bundle import load_bundle

    # the checkpoint's streaming defaults (what the studio starts with), with the flags on top
    bundle = load_bundle(args.checkpoint)
    if args.encoder not in bundle.denoisers:
        raise ValueError(f"the checkpoint has no diffusion model for --encoder {args.encoder} (it has {sorted(bundle.denoisers)})")
    changes = {"sampler": args.sampler, "encoder": args.encoder}
    if args.window is not None:
        changes["window"] = args.window
    controls = default_controls(bundle, **changes)
    batches = tuple(int(b) for b in args.batches.split(",") if b.strip())
    result = bench_engine(args.seconds, args.checkpoint, controls, args.long_minutes, batches, args.threads)
    if not args.no_robot:
        try:
            from robot.bench import bench_robot

            result.update(bench_robot(seconds=min(args.seconds, 20.0)))
        except ImportError as e:
            result["robot_error"] = f"robot benchmark unavailable: {e}"
    emit(result, args.json)
    return 0
