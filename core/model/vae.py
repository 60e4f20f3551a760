"""Motion VAE: normalized 272-D frames <-> one latent per frame (30 Hz), causal decoder.

Why one latent per frame: the streaming sampler emits exactly one clean token per 30 Hz
tick (Algorithm 1: one denoising step per output token). If a latent covered several
frames, a tick would have to wait for a whole chunk of motion, adding the chunk length
to the latency; at one latent per frame the decoder can turn every emitted token into
the frame that is shown at that tick.

Why the decoder is causal: the frame shown at tick t may only use tokens emitted up to
t. The decoder is a stack of causal dilated residual convolutions over latents, so
``decode(z)[:, t]`` depends on ``z[:, :t+1]`` only (receptive field
``VAEConfig.receptive_field`` frames). ``decode_step`` runs the same network one frame at a
time with a bounded state: for each conv layer the last ``(kernel-1)*dilation`` inputs.

The encoder only runs in training (to make the latents the diffusion model learns), so it
may look at the future: it is a small non-causal conv stack (``encoder_causal`` flips it).

Loss: mean squared reconstruction error (normalized features) + ``w_vel`` times the
squared error of frame differences (a small velocity term that suppresses decoder jitter
the per-frame loss does not see) + ``kl_weight`` times the KL to N(0, I) averaged over
latent dimensions.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F


@dataclass
class VAEConfig:
    feature_dim: int = 272
    latent_dim: int = 32
    channels: int = 256
    enc_layers: int = 3
    enc_kernel: int = 3
    encoder_causal: bool = False
    dec_dilations: tuple[int, ...] = (1, 2, 4, 8, 1, 2)
    dec_kernel: int = 3
    kl_weight: float = 1e-3
    w_vel: float = 0.5

    @property
    def receptive_field(self) -> int:
        return 1 + sum((self.dec_kernel - 1) * d for d in self.dec_dilations)


class ConvBlock(nn.Module):
    """x + W2 · gelu(conv_k,d(x)) with channels-last (B, T, C) input; causal or centred."""

    def __init__(self, c: int, kernel: int, dilation: int, causal: bool):
        super().__init__()
        self.kernel, self.dilation, self.causal = kernel, dilation, causal
        self.conv = nn.Conv1d(c, c, kernel, dilation=dilation)
        self.proj = nn.Linear(c, c)

    @property
    def span(self) -> int:
        return (self.kernel - 1) * self.dilation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x.transpose(1, 2)
        pad = (self.span, 0) if self.causal else (self.span // 2, self.span - self.span // 2)
        h = self.conv(F.pad(h, pad)).transpose(1, 2)
        return x + self.proj(F.gelu(h))

    def step(self, x_t: torch.Tensor, buf: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One causal frame: x_t (B, C), buf (B, span, C) = the previous ``span`` inputs."""
        seq = torch.cat([buf, x_t[:, None]], dim=1)  # (B, span+1, C)
        taps = seq[:, :: self.dilation]  # (B, kernel, C): t-(k-1)d, ..., t
        h = torch.einsum("bkc,ock->bo", taps, self.conv.weight) + self.conv.bias
        return x_t + self.proj(F.gelu(h)), seq[:, 1:]


class MotionVAE(nn.Module):
    def __init__(self, cfg: VAEConfig):
        super().__init__()
        self.cfg = cfg
        C = cfg.channels
        self.enc_in = nn.Linear(cfg.feature_dim, C)
        self.enc = nn.ModuleList(ConvBlock(C, cfg.enc_kernel, 1, cfg.encoder_causal) for _ in range(cfg.enc_layers))
        self.enc_out = nn.Linear(C, 2 * cfg.latent_dim)
        self.dec_in = nn.Linear(cfg.latent_dim, C)
        self.dec = nn.ModuleList(ConvBlock(C, cfg.dec_kernel, d, True) for d in cfg.dec_dilations)
        self.dec_norm = nn.LayerNorm(C)
        self.dec_out = nn.Linear(C, cfg.feature_dim)

    # -- offline -------------------------------------------------------------------
    def encode(self, m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """m (B, T, 272) normalized -> (mu, logvar), each (B, T, Dz)."""
        h = self.enc_in(m)
        for blk in self.enc:
            h = blk(h)
        mu, logvar = self.enc_out(F.gelu(h)).chunk(2, dim=-1)
        return mu, logvar.clamp(-12.0, 6.0)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """z (B, T, Dz) -> m_hat (B, T, 272); frame t uses z[:, :t+1] only."""
        h = self.dec_in(z)
        for blk in self.dec:
            h = blk(h)
        return self.dec_out(self.dec_norm(h))

    def forward(self, m: torch.Tensor, generator: torch.Generator | None = None):
        mu, logvar = self.encode(m)
        eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        z = mu + (0.5 * logvar).exp() * eps
        return self.decode(z), mu, logvar

    def loss(self, m: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict[str, float]]:
        m_hat, mu, logvar = self(m, generator)
        rec = F.mse_loss(m_hat, m)
        vel = F.mse_loss(m_hat[:, 1:] - m_hat[:, :-1], m[:, 1:] - m[:, :-1]) if m.shape[1] > 1 else rec * 0
        kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).mean()
        total = rec + self.cfg.w_vel * vel + self.cfg.kl_weight * kl
        return total, {"rec": rec.item(), "vel": vel.item(), "kl": kl.item()}

    # -- streaming -----------------------------------------------------------------
    def init_decode_state(self, batch: int, device=None, dtype=torch.float32) -> list[torch.Tensor]:
        """Zero history for every decoder layer (what ``decode`` pads with). Bounded:
        sum of spans = receptive_field - 1 frames of ``channels`` floats per layer input."""
        device = device if device is not None else self.dec_in.weight.device
        return [torch.zeros(batch, blk.span, self.cfg.channels, device=device, dtype=dtype) for blk in self.dec]

    def decode_step(self, z_t: torch.Tensor, state: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """z_t (B, Dz) -> (m_t (B, 272), new state); equals ``decode(z)[:, t]``."""
        h = self.dec_in(z_t)
        new_state = []
        for blk, buf in zip(self.dec, state):
            h, buf = blk.step(h, buf)
            new_state.append(buf)
        return self.dec_out(self.dec_norm(h)), new_state
