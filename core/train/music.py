"""Train the VQ-PAE music encoder on a corpus's audio (autoencoder on causal mel crops).

The front end is fixed, so each clip's log-mel is computed once; a training sample is a
random crop of mel frames and a few window-end frames inside it, all at least one
receptive field in, so every window sees only real past audio (as the stream does).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from core.audio.io import HOP, load_audio
from core.audio.vqpae import VQPAE, VQPAEConfig
from core.audio.vqpae_encoder import save_checkpoint

PRESETS: dict[str, dict[str, Any]] = {
    # For tests and smoke runs: seconds on a CPU.
    "tiny": {
        "model": {"hidden": 32, "latent": 16, "vq_dim": 16, "n_codebooks": 2, "codebook_size": 32,
                  "pae_channels": 4, "pae_window": 32, "decoder_hidden": 32, "dilations": (1, 2, 4, 8)},
        "steps": 30, "batch": 8, "windows": 4, "extra": 16, "lr": 2e-3, "val_every": 15, "val_batches": 2,
        "max_seconds": None,
    },
    # The shipped checkpoint: ~3-4 min for 2000 steps on 2 idle CPU cores; on a shared,
    # loaded machine the wall-clock cap (max_seconds) stops it early so it never passes ~8 min.
    "default": {
        "model": {},  # VQPAEConfig's defaults
        "steps": 2000, "batch": 12, "windows": 3, "extra": 16, "lr": 2e-3, "val_every": 250, "val_batches": 4,
        "max_seconds": 420.0,
    },
}


def _read_index(data_dir: Path) -> list[dict]:
    idx_path = data_dir / "index.json"
    if not idx_path.exists():
        raise FileNotFoundError(f"{idx_path}: no corpus index (expected index.json with clips)")
    index = json.loads(idx_path.read_text())
    return [c for c in index.get("clips", []) if c.get("audio")]


def _clip_beats(data_dir: Path, clip: dict, T: int) -> torch.Tensor:
    """(3, T) per-frame (bpm, beat phase, valid) from the clip's motion file (its ``beats``
    and, where annotated, per-frame ``tempo``; 0 in silence), all invalid without beats."""
    from core.audio.probe import clip_beat_targets

    out = torch.zeros(3, T, dtype=torch.float64)
    path = Path(clip["motion"]) if clip.get("motion") else None
    path = path if path is None or path.is_absolute() else data_dir / path
    if path is None or not path.exists():
        return out
    with np.load(path, allow_pickle=False) as z:
        if "beats" not in z.files:
            return out
        beats = np.asarray(z["beats"])
        tempo = np.asarray(z["tempo"], dtype=np.float64) if "tempo" in z.files else None
    phase, bpm, valid = clip_beat_targets(beats, tempo, T)
    out[0], out[1], out[2] = torch.from_numpy(bpm), torch.from_numpy(phase), torch.from_numpy(valid.astype(np.float64))
    return out


def _clip_mels(model: VQPAE, data_dir: Path, clips: list[dict], min_frames: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """(inputs (n_in, T): the log-mel and any tracker channels, beat targets (3, T)) of every clip
    with at least ``min_frames``."""
    mels = []
    for c in clips:
        path = Path(c["audio"])
        path = path if path.is_absolute() else data_dir / path
        audio = load_audio(path)
        T = len(audio) // HOP
        if T < min_frames:
            continue
        mels.append((model.inputs(torch.from_numpy(audio[: T * HOP])), _clip_beats(data_dir, c, T)))
    return mels


def _batch(mels: list[tuple[torch.Tensor, torch.Tensor]], batch: int, length: int, windows: int, first_end: int,
           gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, tuple[torch.Tensor, ...]]:
    """Mel crops (B, n_mels, length), window ends (B, windows) and the beat targets at them."""
    weights = torch.tensor([m.shape[-1] - length + 1 for m, _ in mels], dtype=torch.float)
    which = torch.multinomial(weights, batch, replacement=True, generator=gen)
    crops, targets = [], []
    for i in which.tolist():
        mel, beat = mels[i]
        s = int(torch.randint(0, mel.shape[-1] - length + 1, (1,), generator=gen))
        crops.append(mel[:, s : s + length])
        targets.append(beat[:, s : s + length])
    ends = torch.randint(first_end, length, (batch, windows), generator=gen)
    tg = torch.stack(targets).gather(2, ends[:, None, :].expand(-1, 3, -1))  # (B, 3, windows)
    return torch.stack(crops), ends, (tg[:, 0], tg[:, 1], tg[:, 2] > 0)


def train_music(
    data_dir: str | Path,
    out_dir: str | Path,
    preset: str = "tiny",
    steps: int | None = None,
    device: str = "auto",
    seed: int = 0,
    progress: bool = True,
    max_seconds: float | None = -1.0,
    config: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train a VQ-PAE on the corpus at ``data_dir``; writes ``music.safetensors``,
    ``music.json`` and ``music_metrics.json`` into ``out_dir``; returns the metrics.
    ``config``: ``VQPAEConfig`` fields over the preset's (e.g. ``{"tracker_input": True}``).

    ``max_seconds`` caps the training wall time (-1: the preset's cap, None: no cap); when
    it stops a run early, ``steps_done < steps`` and ``stopped_early`` say so (the result
    then depends on machine speed, unlike a run that completes its steps).
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r} (expected one of {sorted(PRESETS)})")
    p = PRESETS[preset]
    if max_seconds is not None and max_seconds < 0:
        max_seconds = p["max_seconds"]
    steps = int(steps if steps is not None else p["steps"])
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    cfg = replace(VQPAEConfig(), **{**p["model"], **(config or {})})
    model = VQPAE(cfg)

    clips = _read_index(data_dir)
    R = cfg.receptive_frames
    length = R + p["extra"]
    train_clips = [c for c in clips if c.get("split", "train") == "train"]
    val_clips = [c for c in clips if c.get("split") == "val"]
    train_mels = _clip_mels(model, data_dir, train_clips, length)
    if not train_mels:
        raise ValueError(f"{data_dir}: no train clip with audio of at least {length / 30:.1f} s "
                         f"({len(train_clips)} train clips listed)")
    val_mels = _clip_mels(model, data_dir, val_clips, length) or train_mels[:1]

    model.to(device)
    opt = torch.optim.Adam(model.parameters(), lr=p["lr"])
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / 50) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / max(1, steps)))))
    vgen = torch.Generator().manual_seed(seed + 1)
    val_set = [_batch(val_mels, p["batch"], length, p["windows"], R - 1, vgen) for _ in range(p["val_batches"])]

    def validate() -> float:
        model.eval()
        with torch.no_grad():
            vals = [model.loss(m.to(device), e.to(device))[1]["recon"] for m, e, _ in val_set]
        model.train()
        return float(np.mean(vals))

    try:
        from tqdm import tqdm
        bar = tqdm(range(steps), desc=f"train music ({preset})", disable=not progress)
    except ImportError:  # tqdm is a dependency, but progress bars are never worth a crash
        bar = range(steps)
    history: list[dict] = []
    stats: dict = {}
    t0 = time.perf_counter()
    model.train()
    steps_done = 0
    stopped_early = False
    for step in bar:
        if max_seconds is not None and step > 0 and time.perf_counter() - t0 > max_seconds:
            stopped_early = True
            break
        mel, ends, beat = _batch(train_mels, p["batch"], length, p["windows"], R - 1, gen)
        loss, stats = model.loss(mel.to(device), ends.to(device), beat)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        steps_done = step + 1
        if (step + 1) % p["val_every"] == 0 or step + 1 == steps:
            v = validate()
            history.append({"step": step + 1, "train_recon": stats["recon"], "val_recon": v,
                            **({"train_beat": stats["beat"]} if "beat" in stats else {})})
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(recon=f"{stats['recon']:.4f}", val=f"{v:.4f}")
    if stopped_early or not history:
        history.append({"step": steps_done, "train_recon": stats.get("recon"), "val_recon": validate()})
    seconds = time.perf_counter() - t0
    metrics = {
        "preset": preset, "steps": steps, "steps_done": steps_done, "stopped_early": stopped_early,
        "seconds": seconds, "device": device, "seed": seed,
        "dim": cfg.dim, "receptive_frames": R,
        "clips_train": len(train_mels), "clips_val": len(val_mels),
        "train_recon": stats.get("recon"), "commit": stats.get("commit"), "train_beat": stats.get("beat"),
        "train_tempo_log2_err": stats.get("tempo_log2_err"),
        "val_recon": history[-1]["val_recon"] if history else None,
        "val_recon_first": history[0]["val_recon"] if history else None,
        **{k: v for k, v in stats.items() if k.startswith("perplexity")},
        "history": history,
    }
    model.cpu().eval()
    save_checkpoint(model, out_dir, extra={"train": {k: v for k, v in metrics.items() if k != "history"}})
    (out_dir / "music_metrics.json").write_text(json.dumps(metrics, indent=2, default=float))
    return metrics
