"""Everything the sampler and engine need from one checkpoint directory.

Layout of ``assets/checkpoints/default`` (what ``discoforcing train all`` writes):

    vae.safetensors / vae.json            MotionVAE (EMA weights)
    feature_norm.safetensors              272-D feature Normalizer (mean, std)
    latent_norm.safetensors               per-dim mean/std of VAE mu over the training set
    df_vqpae.safetensors / .json          Denoiser on vqpae music features   (optional)
    df_librosa.safetensors / .json        Denoiser on librosa music features (optional)
    ar.safetensors / ar.json              AR baseline                         (optional)
    music.safetensors / music.json        music encoder (core.audio; loaded by its own code)
    train_<name>/                         resumable training state, logs, loss.png (not needed to run)

Latent convention: the denoiser works on unit-scale latents z_n = (mu - latent_mean) / latent_std;
decode with ``vae.decode(z_n * latent_std + latent_mean)`` (``Bundle.decode_latent`` does it).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

import core
from core.model.ar_baseline import ARBaseline
from core.model.checkpoint import CheckpointError, load_module, load_tensors
from core.model.denoiser import Denoiser
from core.model.vae import MotionVAE
from core.motion.normalize import Normalizer

DEFAULT_CHECKPOINT_DIR = Path(core.__file__).resolve().parent.parent / "assets" / "checkpoints" / "default"
ENCODERS = ("vqpae", "librosa")


@dataclass
class Bundle:
    vae: MotionVAE
    normalizer: Normalizer  # 272-D features
    latent_mean: torch.Tensor  # (Dz,)
    latent_std: torch.Tensor  # (Dz,)
    denoisers: dict[str, Denoiser]  # keyed by music encoder kind
    music_checkpoint_dir: Path
    config: dict[str, Any] = field(default_factory=dict)  # the JSON configs, by file stem
    ar: ARBaseline | None = None
    checkpoint_dir: Path | None = None

    def normalize_latent(self, mu: torch.Tensor) -> torch.Tensor:
        return (mu - self.latent_mean) / self.latent_std

    def denormalize_latent(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.latent_std + self.latent_mean

    def decode_latent(self, z: torch.Tensor) -> torch.Tensor:
        """Normalized latents (B, T, Dz) -> normalized 272-D features (B, T, 272)."""
        return self.vae.decode(self.denormalize_latent(z))


def load_bundle(checkpoint_dir: str | Path | None = None, device: str | torch.device = "cpu") -> Bundle:
    """Load VAE, normalizers and every ``df_<encoder>`` present. Raises FileNotFoundError for a
    missing directory or VAE, CheckpointError (a ValueError) for a bad file."""
    d = Path(checkpoint_dir) if checkpoint_dir is not None else DEFAULT_CHECKPOINT_DIR
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: no such checkpoint directory (train one with `discoforcing train all`)")
    for need in ("vae.safetensors", "vae.json", "feature_norm.safetensors", "latent_norm.safetensors"):
        if not (d / need).exists():
            raise FileNotFoundError(f"{d}: missing {need} (not a complete checkpoint directory)")
    vae = load_module(d / "vae", kind="vae", map_location=device)
    normalizer = Normalizer.load(d / "feature_norm.safetensors")
    ln = load_tensors(d / "latent_norm.safetensors")
    if "mean" not in ln or "std" not in ln:
        raise CheckpointError(f"{d / 'latent_norm.safetensors'}: needs tensors 'mean' and 'std'")
    config: dict[str, Any] = {"vae": json.loads((d / "vae.json").read_text())}
    denoisers = {}
    for enc in ENCODERS:
        stem = d / f"df_{enc}"
        if stem.with_suffix(".json").exists():
            den = load_module(stem, kind="denoiser", map_location=device)
            if den.cfg.latent_dim != vae.cfg.latent_dim:
                raise CheckpointError(f"{stem}.json: latent_dim {den.cfg.latent_dim} != the VAE's latent_dim "
                                      f"{vae.cfg.latent_dim}")
            denoisers[enc] = den
            config[stem.name] = json.loads(stem.with_suffix(".json").read_text())
    ar = None
    if (d / "ar.json").exists():
        ar = load_module(d / "ar", kind="ar", map_location=device)
        config["ar"] = json.loads((d / "ar.json").read_text())
    return Bundle(vae=vae, normalizer=normalizer, latent_mean=ln["mean"].float().to(device), latent_std=ln["std"].float().to(device),
                  denoisers=denoisers, music_checkpoint_dir=d, config=config, ar=ar, checkpoint_dir=d)
