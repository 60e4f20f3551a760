"""discoforcing generate: music files in, a motion .npz (and BVH) out."""
from __future__ import annotations

import argparse

from discoforcing.commands._util import emit


def _mute(s: str) -> tuple[float, float]:
    try:
        a, b = s.split(":")
        return float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--mute expects START:END in seconds, got {s!r}")


def register(sub) -> None:
    p = sub.add_parser("generate", help="generate a dance for music files (offline, same engine as live)")
    p.add_argument("--music", action="append", required=True, help="audio file; repeat for several tracks")
    p.add_argument("--switch-at", type=float, action="append", default=[], help="switch to the next track at SEC")
    p.add_argument("--mute", type=_mute, action="append", default=[], help="silence START:END seconds")
    p.add_argument("--seconds", type=float, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--bvh")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--guidance", type=float, default=None, metavar="OMEGA", help="guidance scale omega (default 1)")
    p.add_argument("--window", type=int, default=None, metavar="L",
                   help="l: tokens denoised at once, also the latency in frames (default: the checkpoint's)")
    p.add_argument("--ctx", type=int, default=None, metavar="L_CTX", help="l_ctx: clean context before the window")
    p.add_argument("--hist", type=int, default=None, metavar="L_HIST", help="l_hist: ramp of the re-noised distant history")
    p.add_argument("--steps", type=int, default=None, help="solver steps per emitted token (default 1)")
    p.add_argument("--sampler", choices=["tg", "cfg"], default="tg", help="temporal guidance (tg) or classifier-free (cfg)")
    p.add_argument("--encoder", choices=["vqpae", "librosa"], default="vqpae")
    p.add_argument("--beat-lock", type=float, default=None, metavar="DEPTH",
                   help="beat lock: how much the body slows into each beat, 0-0.9 (0 = off; default 0.9)")
    p.add_argument("--no-hold", dest="hold", action="store_false", default=None,
                   help="keep dancing through silences instead of standing still")
    p.add_argument("--paper-stream", action="store_true", help="the paper's stream: no beat lock, no hold")
    p.add_argument("--checkpoint", help="checkpoint directory (default: the shipped one)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from core.engine import PAPER_STREAM, clamp_controls, default_controls
    from core.generate import generate_to_file
    from core.model.bundle import load_bundle

    changes = {"seed": args.seed, "sampler": args.sampler, "encoder": args.encoder}
    if args.paper_stream:
        changes.update(PAPER_STREAM)
    for name, key in (("guidance", "guidance"), ("window", "window"), ("ctx", "l_ctx"), ("hist", "l_hist"), ("steps", "steps"),
                      ("beat_lock", "beat_lock"), ("hold", "hold")):
        v = getattr(args, name)
        if v is not None:
            changes[key] = v
    # the checkpoint's streaming defaults (what the studio starts with) with the flags on top
    controls, warnings = clamp_controls(default_controls(load_bundle(args.checkpoint)), changes)
    for w in warnings:
        print(f"warning: {w}")
    result = generate_to_file(args.music, args.out, args.seconds, args.switch_at, args.mute, controls,
                              args.checkpoint, args.bvh, progress=not args.json)
    emit(result, args.json)
    return 0
