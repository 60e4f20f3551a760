"""``discoforcing eval [run] --pred DIR --gt DIR [--music DIR] [--protocol bailando|lodge] [--json]``

Dance metrics of generated clips against ground truth (``core.eval.evaluate.evaluate_dirs``):
``fid_k``, ``fid_g``, ``div_k``, ``div_g``, ``div_k_gt``, ``div_g_gt``, ``bas``, ``fsr``, ``pfc``,
clip and frame counts, and ``warnings``.

Parser layout: ``eval`` takes an optional first positional ``action`` in {run, report}, default
``run``, so ``discoforcing eval --pred A --gt B`` and ``discoforcing eval run --pred A --gt B`` are
the same. ``report`` is reserved for the lead's report subcommand: add its options to this parser
(or turn ``action`` into sub-subparsers) and dispatch in ``handler``; ``eval --pred`` stays valid.
"""
from __future__ import annotations

import argparse

ACTIONS = ("run", "report")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="FID_k/FID_g, diversity, BAS, FSR, PFC of generated motion against ground truth",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("action", nargs="?", choices=ACTIONS, default="run",
                   help="run (default): compute metrics; report: reserved (not implemented yet)")
    p.add_argument("--pred", help="folder of generated clips (.npz motion files or .npy (T, 22|24, 3) joints)")
    p.add_argument("--gt", help="folder of ground-truth clips (same formats)")
    p.add_argument("--music", default=None,
                   help="folder with, per pred clip stem, an audio file or a .npy of music-beat frame indices (30 fps); "
                        "default: each .npz's own 'beats'")
    p.add_argument("--protocol", choices=("bailando", "lodge"), default="bailando",
                   help="bailando: 1200 frames, first-frame-root-relative; lodge (FineDance): 1024 frames, 22 joints, body-local")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from discoforcing.commands._util import emit

    if args.action == "report":
        raise RuntimeError("'eval report' is not implemented yet")
    missing = [f"--{n}" for n in ("pred", "gt") if getattr(args, n) is None]
    if missing:
        raise ValueError(f"eval run needs {' and '.join(missing)}")
    from core.eval.evaluate import evaluate_dirs

    result = evaluate_dirs(args.pred, args.gt, music_dir=args.music, protocol=args.protocol)
    emit(result, args.json)
    return 0
