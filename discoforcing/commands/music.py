"""``discoforcing music features|probe``: causal music features of a file, rhythm probe of a corpus."""
from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("music", help="music features (30 Hz, causal) and the rhythm probe")
    sub = p.add_subparsers(dest="music_command", required=True)

    f = sub.add_parser("features", help="(T, D) causal features of an audio file -> .npy")
    f.add_argument("--audio", required=True, help="audio file (WAV, FLAC, OGG, MP3)")
    f.add_argument("--encoder", choices=["librosa", "vqpae"], default="librosa")
    f.add_argument("--checkpoint", default=None,
                   help="VQ-PAE checkpoint dir (music.safetensors + music.json; default: the shipped one)")
    f.add_argument("--out", required=True, help="output .npy")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=_features)

    q = sub.add_parser("probe", help="linear beat-phase/tempo probe on a corpus (train -> test split)")
    q.add_argument("--data", required=True, help="corpus dir with index.json")
    q.add_argument("--checkpoint", default=None, help="VQ-PAE checkpoint dir (default: random init)")
    q.add_argument("--encoder", choices=["librosa", "vqpae", "both"], default="both")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_probe)


def _features(args: argparse.Namespace) -> int:
    import numpy as np

    from core.audio import HOP, SR, load_audio, make_encoder
    from discoforcing.commands._util import emit

    if args.encoder == "librosa" and args.checkpoint:
        raise ValueError("--checkpoint applies to --encoder vqpae only")
    audio = load_audio(args.audio)
    ckpt = args.checkpoint
    if args.encoder == "vqpae" and ckpt is None:
        from core.model.bundle import DEFAULT_CHECKPOINT_DIR

        ckpt = DEFAULT_CHECKPOINT_DIR
    enc = make_encoder(args.encoder, ckpt)
    feats = enc.encode_offline(audio)
    np.save(args.out, feats)
    emit({"out": args.out, "encoder": enc.name, "frames": int(feats.shape[0]), "dim": int(feats.shape[1]),
          "seconds": len(audio) / SR, "fps": SR // HOP}, args.json)
    return 0


def _probe(args: argparse.Namespace) -> int:
    from core.audio.probe import compare_encoders
    from discoforcing.commands._util import emit

    kinds = ("librosa", "vqpae") if args.encoder == "both" else (args.encoder,)
    emit(compare_encoders(args.data, args.checkpoint, kinds=kinds), args.json)
    return 0
