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

Loss: mean squared reconstruction error (normalized features) + ``w_vel`` and ``w_acc`` times
the squared errors of first and second frame differences (they suppress decoder jitter the
per-frame loss does not see) + ``kl_weight`` times the KL to N(0, I) averaged over latent
dimensions. The 8 root channels (root displacement and heading change) are weighted by
``w_root`` in every term: the decoder integrates them over the whole stream, so a small
per-frame error there becomes world-space drift.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F
from scipy.special import erf as _erf


@dataclass
class VAEConfig:
    """The defaults are the shipped model (``assets/checkpoints/default/vae.json``)."""

    feature_dim: int = 272
    latent_dim: int = 32
    channels: int = 128
    enc_layers: int = 2
    enc_kernel: int = 3
    encoder_causal: bool = False
    dec_dilations: tuple[int, ...] = (1, 2, 4, 8, 1, 2)
    dec_kernel: int = 3
    kl_weight: float = 1e-3
    w_vel: float = 1.0
    w_acc: float = 4.0  # weight of the squared error of second differences (decoder jitter)
    w_root: float = 10.0  # extra weight of the 8 root channels (0:8): their errors integrate into drift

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
        w = torch.ones(m.shape[-1], device=m.device, dtype=m.dtype)
        w[:8] = self.cfg.w_root
        w = w / w.mean()

        def wmse(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
            return ((a - b).pow(2) * w).mean()

        rec = wmse(m_hat, m)
        e = m_hat - m
        vel = wmse(e[:, 1:], e[:, :-1]) if m.shape[1] > 1 else rec * 0
        acc = ((e[:, 2:] - 2 * e[:, 1:-1] + e[:, :-2]).pow(2) * w).mean() if m.shape[1] > 2 else rec * 0
        kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).mean()
        total = rec + self.cfg.w_vel * vel + self.cfg.w_acc * acc + self.cfg.kl_weight * kl
        return total, {"rec": rec.item(), "vel": vel.item(), "acc": acc.item(), "kl": kl.item()}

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


class NumpyStreamingDecoder:
    """``MotionVAE.decode_step`` for the live engine, in numpy float32 from a frozen copy of the
    decoder's weights. Hand-written because at one frame per call the network is a handful of
    (1 x 3C) @ (3C x C) products, and PyTorch's per-op dispatch costs ~10x the arithmetic here
    (1.7 ms vs ~0.2 ms a frame on a 2-core CPU). Same numbers as ``decode_step`` to float32
    rounding (``tests/test_vae.py``)."""

    def __init__(self, vae: MotionVAE, batch: int = 1):
        import numpy as np

        self._np = np
        f32 = lambda t: t.detach().cpu().numpy().astype(np.float32)  # noqa: E731
        self.w_in, self.b_in = f32(vae.dec_in.weight).T.copy(), f32(vae.dec_in.bias)
        self.blocks = []
        for blk in vae.dec:
            w = f32(blk.conv.weight)  # (C_out, C_in, K): tap k multiplies x[t - (K-1-k) d]
            w_flat = w.transpose(2, 1, 0).reshape(-1, w.shape[0]).copy()  # (K*C_in, C_out)
            self.blocks.append((blk.dilation, blk.span, w_flat, f32(blk.conv.bias), f32(blk.proj.weight).T.copy(),
                                f32(blk.proj.bias)))
        self.ln_w, self.ln_b, self.ln_eps = f32(vae.dec_norm.weight), f32(vae.dec_norm.bias), float(vae.dec_norm.eps)
        self.w_out, self.b_out = f32(vae.dec_out.weight).T.copy(), f32(vae.dec_out.bias)
        self.channels = vae.cfg.channels
        self.reset(batch)

    def reset(self, batch: int = 1) -> None:
        """Zero history (what ``decode`` pads with)."""
        np = self._np
        # one (B, span+1, C) buffer per block, shifted in place: the newest input in the last row
        self.state = [np.zeros((batch, span + 1, self.channels), np.float32) for _, span, *_ in self.blocks]

    def step(self, z_t) -> "np.ndarray":  # noqa: F821
        """z_t (B, Dz) -> m_t (B, 272) normalized features."""
        np = self._np
        h = np.asarray(z_t, dtype=np.float32) @ self.w_in + self.b_in
        for seq, (d, span, w_flat, b_conv, w_proj, b_proj) in zip(self.state, self.blocks):
            seq[:, :-1] = seq[:, 1:]
            seq[:, -1] = h
            taps = seq[:, ::d].reshape(h.shape[0], -1)  # (B, K*C), oldest tap first
            a = taps @ w_flat + b_conv
            a = 0.5 * a * (1.0 + _erf(a * np.float32(0.7071067811865476)))
            h = h + a @ w_proj + b_proj
        # LayerNorm with sums: np.mean's per-call overhead is most of the cost at C = 128
        inv_c = np.float32(1.0 / h.shape[-1])
        hc = h - h.sum(-1, keepdims=True) * inv_c
        var = (hc * hc).sum(-1, keepdims=True) * inv_c
        h = hc / np.sqrt(var + self.ln_eps) * self.ln_w + self.ln_b
        return h @ self.w_out + self.b_out
