"""Non-diffusion autoregressive baseline: a GRU regresses the next latent from the previous
latent and the current music feature (teacher forcing in training, its own outputs at test).

    h_t = GRU([z_{t-1}, music(c_t)], h_{t-1});   z_t = z_{t-1} + head(h_t)

Deterministic, so it shows what the diffusion model adds (a regressor collapses towards the
mean motion and drifts). Training injects a little Gaussian noise into the input latents to
soften exposure bias. Latents are the VAE's normalized ones, like the denoiser's.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F


@dataclass
class ARConfig:
    """The defaults are the shipped baseline (``assets/checkpoints/default/ar.json``)."""

    latent_dim: int = 32
    music_dim: int = 65
    music_encoder: str = "vqpae"
    hidden: int = 192
    n_layers: int = 2
    input_noise: float = 0.1


class ARBaseline(nn.Module):
    def __init__(self, cfg: ARConfig):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("music_mean", torch.zeros(cfg.music_dim))
        self.register_buffer("music_std", torch.ones(cfg.music_dim))
        self.c_in = nn.Linear(cfg.music_dim, cfg.hidden)
        self.z_in = nn.Linear(cfg.latent_dim, cfg.hidden)
        self.gru = nn.GRU(cfg.hidden, cfg.hidden, cfg.n_layers, batch_first=True)
        self.head = nn.Linear(cfg.hidden, cfg.latent_dim)

    def _inp(self, z_prev: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return F.gelu(self.z_in(z_prev) + self.c_in((c - self.music_mean) / self.music_std))

    def forward(self, z_prev: torch.Tensor, c: torch.Tensor, h: torch.Tensor | None = None):
        """z_prev (B, T, Dz) = latents shifted by one, c (B, T, Dc) -> (z_pred (B, T, Dz), h)."""
        out, h = self.gru(self._inp(z_prev, c), h)
        return z_prev + self.head(out), h

    def loss(self, z: torch.Tensor, c: torch.Tensor, generator: torch.Generator | None = None):
        """z (B, T, Dz), c (B, T, Dc): predict z[:, 1:] from z[:, :-1] and c[:, 1:]."""
        z_prev = z[:, :-1]
        if self.training and self.cfg.input_noise > 0:
            z_prev = z_prev + self.cfg.input_noise * torch.randn(z_prev.shape, generator=generator, device=z.device)
        pred, _ = self(z_prev, c[:, 1:])
        loss = F.mse_loss(pred, z[:, 1:])
        return loss, {"loss": loss.item()}

    def init_state(self, batch: int, z0: torch.Tensor | None = None):
        """(z_prev, h): start from z0 (B, Dz) or the zero latent (the data mean)."""
        dev = self.head.weight.device
        z = z0 if z0 is not None else torch.zeros(batch, self.cfg.latent_dim, device=dev)
        return z, None

    @torch.no_grad()
    def step(self, c_t: torch.Tensor, state):
        """c_t (B, Dc) -> (z_t (B, Dz), state). Streaming: one call per 30 Hz tick."""
        z_prev, h = state
        z, h = self(z_prev[:, None], c_t[:, None], h)
        return z[:, 0], (z[:, 0], h)

    @torch.no_grad()
    def rollout(self, c: torch.Tensor, z0: torch.Tensor | None = None) -> torch.Tensor:
        """c (B, T, Dc) -> z (B, T, Dz), each latent from the model's own previous output."""
        state = self.init_state(c.shape[0], z0)
        out = []
        for t in range(c.shape[1]):
            z, state = self.step(c[:, t], state)
            out.append(z)
        return torch.stack(out, 1)
