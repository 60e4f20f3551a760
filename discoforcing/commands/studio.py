"""``discoforcing studio``: the live web app (an avatar and a G1 dancing to your music)."""
from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("studio", help="open the live studio in your browser (viser)",
                              description="Serve DiscoForcing Studio: pick, upload or play music; an SMPL avatar and a "
                                          "simulated Unitree G1 dance to it live. Prints the address to open.")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port to try first; the next free one is taken if busy")
    p.add_argument("--checkpoint", default=None, metavar="DIR", help="engine checkpoint (default: the shipped one)")
    p.add_argument("--smpl-model", default=None, metavar="PATH", help="an SMPL model file to show as the avatar")
    p.add_argument("--motion", default=None, metavar="FILE", help="play a recorded motion .npz instead of generating")
    p.add_argument("--seconds", type=float, default=None, help=argparse.SUPPRESS)  # stop after N s (scripts)
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from studio.app import main

    return main(host=args.host, port=args.port, checkpoint=args.checkpoint, smpl_model=args.smpl_model,
                motion=args.motion, open_seconds=args.seconds)
