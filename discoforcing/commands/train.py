"""``discoforcing train vae|music|df|rollout|ar|all``: train the models (resumes from --out).

``rollout`` fine-tunes the trained ``df_<encoder>`` in --out on its own streamed history
(core.train.rollout); ``all`` runs it for the shipped encoder (docs/experiments/x0-vs-v.md:
what it does and does not fix)."""
from __future__ import annotations

import argparse

from discoforcing.commands._util import emit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the VAE, music encoder, diffusion-forcing model (and its rollout fine-tune), AR baseline, or all",
                       description="Train into --out; re-running the same command resumes (Ctrl-C saves a resumable checkpoint). "
                                   "`train all --data DIR --out DIR` runs the whole shipped recipe into one checkpoint dir. "
                                   "Runs under torchrun with DDP.")
    p.add_argument("what", choices=["vae", "music", "df", "rollout", "ar", "all"])
    p.add_argument("--data", required=True, help="corpus directory (index.json)")
    p.add_argument("--out", required=True, help="checkpoint directory to write (and resume from)")
    p.add_argument("--preset", default="default", choices=["tiny", "default"],
                   help="training recipe: default (the shipped one) or tiny (seconds, for tests)")
    p.add_argument("--steps", type=int, default=None, help="override the preset's step count")
    p.add_argument("--device", default="auto", help="auto|cpu|cuda")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--encoder", default="vqpae", choices=["vqpae", "librosa"], help="music features (df, ar)")
    p.add_argument("--vae", default=None, help="dir with vae.* and the normalizers (default: --out)")
    p.add_argument("--music", default=None, help="dir with the music encoder checkpoint (default: --out)")
    p.add_argument("--prediction", default=None, choices=["v", "x0"],
                   help="denoiser output; default: the preset's (v for vqpae, x0 for librosa)")
    p.add_argument("--schedule", default="hybrid", choices=["hybrid", "random"], help="training noise schedules (df)")
    p.add_argument("--budget-scale", type=float, default=1.0,
                   help="scale the default preset's wall-clock budgets (0 = no budget: run every step)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads per process (default 2)")
    p.add_argument("--recorded-share", type=float, default=None, metavar="S",
                   help="[df, rollout, all] share of training crops drawn from recorded songs (default: every clip in "
                        "proportion to its length)")
    p.add_argument("--vqpae-tracker", action="store_true",
                   help="[music, all] the VQ-PAE reads the causal beat tracker beside the log-mel and runs its periodic "
                        "channel 0 at the tracker's refined tempo (VQPAEConfig tracker_input, tracker_tempo, tracker_refine)")
    p.add_argument("--vae-data", default=None, metavar="DIR",
                   help="[all] corpus the VAE and its normalizers are trained on (default: --data)")
    p.add_argument("--fresh", action="store_true", help="ignore saved training state and start over")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    import os

    # OpenMP threads that spin-wait collapse on a shared, oversubscribed 2-core machine
    # (measured: 3x slower steps); passive waiting must be set before torch loads.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    from core.train import train as T

    resume = not args.fresh
    common = dict(preset=args.preset, device=args.device, seed=args.seed)
    budget = dict(budget_scale=args.budget_scale, threads=max(1, args.threads))
    music_config = {"tracker_input": True, "tracker_tempo": True, "tracker_refine": True} if args.vqpae_tracker else None
    if args.what == "vae":
        rep = T.train_vae(args.data, args.out, steps=args.steps, resume=resume, **common, **budget)
    elif args.what == "music":
        rep = T.train_music(args.data, args.out, steps=args.steps, config=music_config, **common)
    elif args.what == "df":
        rep = T.train_df(args.data, args.out, args.encoder, vae_dir=args.vae, music_dir=args.music, steps=args.steps,
                         prediction=args.prediction, schedule=args.schedule, resume=resume,
                         recorded_share=args.recorded_share, **common, **budget)
    elif args.what == "rollout":
        rep = T.train_rollout(args.data, args.out, args.encoder, vae_dir=args.vae, music_dir=args.music, steps=args.steps,
                              resume=resume, recorded_share=args.recorded_share, **common, **budget)
    elif args.what == "ar":
        rep = T.train_ar(args.data, args.out, args.encoder, vae_dir=args.vae, music_dir=args.music, steps=args.steps,
                         resume=resume, **common, **budget)
    else:
        rep = T.train_all(args.data, args.out, recorded_share=args.recorded_share, music_config=music_config,
                          vae_data=args.vae_data, **common, **budget)
    emit(rep if isinstance(rep, dict) else {"result": str(rep)}, args.json)
    return 0
