"""Diffusion-forcing denoiser: a small transformer over the latent buffer (history + window).

Forward process (flow matching, linear path): x^k = (1 - k) x0 + k eps, so
alpha_k = 1 - k, sigma_k = k, and the velocity dx/dk is v = eps - x0. Every token carries its
own k_t. Sampling integrates x <- x - v * dk towards k = 0.

Conditioning is per token: cond_t = MLP(sin_emb(k_t)) + music_t, where music_t is a linear
projection of the (internally standardized) music feature c_t, or a LEARNED NULL embedding
when the condition is dropped (classifier-free / temporal guidance). cond_t drives adaLN
(shift, scale, gate) of every pre-norm block: one shared Linear(d, 6d) per token plus a learned
6xd table per block (PixArt's adaLN-single, zero-initialized gates as in adaLN-Zero); a per-block
modulation MLP would nearly double the cost of this small network.

Attention is full and bidirectional within the buffer. Position: a learned embedding of the
distance from the NEWEST token (the last one is position 0, the one before 1, ...): the buffer
slides at every tick, so absolute indices mean nothing while "how far back" is what matters.
Buffers may be shorter than ``max_tokens`` (the paper's T; the start of a stream) but not longer.

``prediction="v"`` (default, the shipped model) outputs v directly. ``prediction="x0"``: the
network outputs x0_hat and v = (x - x0_hat) / max(k, k_min) (Li & He 2025, "Back to Basics":
x-prediction, loss in velocity space); the shipped librosa baseline and the paper's x0 vs v
ablation use it.
The loss is the squared velocity error on tokens with k_t > 0 only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
import torch.nn as nn
import torch.nn.functional as F

from core.model.guidance import GuidedStep, guided_euler_step


PREDICTIONS = ("v", "x0")


@dataclass
class DenoiserConfig:
    """The defaults are the shipped model (``assets/checkpoints/default/df_vqpae.json``); the
    shipped librosa baseline differs in ``music_encoder``, ``music_dim`` and ``prediction``."""

    latent_dim: int = 32
    music_dim: int = 65
    music_encoder: str = "vqpae"  # "vqpae" | "librosa"
    # Sized for the live tick on a slow 2-core CPU: d=96 x 4 layers over 28 tokens (history 18 +
    # window 10), SiLU MLP; both guidance branches in one forward take ~2.3 ms there.
    d_model: int = 96
    n_layers: int = 4
    n_heads: int = 4
    mlp_ratio: float = 2.0
    mlp_act: str = "silu"  # "silu" | "gelu_tanh" (silu: ~8x cheaper on CPU)
    max_tokens: int = 28  # T, the paper's max length: the longest buffer (history + window), the training crop
    prediction: str = "v"  # "v" | "x0"
    k_min: float = 0.05  # clamp of k in v = (x - x0_hat) / max(k, k_min) (x0 only)
    p_uncond: float = 0.15  # training dropout of the music condition to the null token
    # streaming defaults (the sampler's knobs start here)
    window: int = 10
    l_ctx: int = 8
    l_hist: int = 8

    # experiments that did not ship (``core.retired``): EDM preconditioning, dance-intensity
    # conditioning, time-correlated noise, several frames per token
    RETIRED: ClassVar[dict[str, Any]] = {"sigma_data": None, "intensity": False, "intensity_pool": None,
                                         "noise_rho": 0.0, "frames_per_token": 1}


def timestep_embedding(k: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding of noise levels k (...,) in [0, 1] (scaled by 1000) -> (..., dim)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=k.device, dtype=torch.float32) / half)
    a = (k.float() * 1000.0)[..., None] * freqs
    return torch.cat([torch.cos(a), torch.sin(a)], dim=-1)


def _activation(name: str):
    if name == "gelu_tanh":
        return lambda x: F.gelu(x, approximate="tanh")
    if name == "silu":
        return F.silu
    raise ValueError(f"mlp_act must be 'gelu_tanh' or 'silu', got {name!r}")


class Block(nn.Module):
    def __init__(self, d: int, n_heads: int, mlp_ratio: float, mlp_act: str = "gelu_tanh"):
        super().__init__()
        self.n_heads = n_heads
        self.act = _activation(mlp_act)
        self.norm1 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.norm2 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        h = int(d * mlp_ratio)
        self.fc1, self.fc2 = nn.Linear(d, h), nn.Linear(h, d)
        # this block's learned offset to the shared per-token modulation (adaLN-single)
        self.ada_table = nn.Parameter(torch.zeros(6, d))

    def forward(self, x: torch.Tensor, mod: torch.Tensor) -> torch.Tensor:
        """x (B, N, D); mod (B, N, 6, D) shared per-token shift/scale/gate for attn and mlp."""
        B, N, D = x.shape
        s1, b1, g1, s2, b2, g2 = (mod + self.ada_table).unbind(dim=2)
        h = self.norm1(x) * (1 + s1) + b1
        q, k, v = self.qkv(h).view(B, N, 3, self.n_heads, D // self.n_heads).permute(2, 0, 3, 1, 4)
        a = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(B, N, D)
        x = x + g1 * self.proj(a)
        h = self.norm2(x) * (1 + s2) + b2
        return x + g2 * self.fc2(self.act(self.fc1(h)))


class Denoiser(nn.Module):
    def __init__(self, cfg: DenoiserConfig):
        super().__init__()
        if cfg.prediction not in PREDICTIONS:
            extra = " ('edm' was an experiment that did not ship; commit a132f4e has it)" if cfg.prediction == "edm" else ""
            raise ValueError(f"prediction must be one of {PREDICTIONS}, got {cfg.prediction!r}{extra}")
        self.cfg = cfg
        d = cfg.d_model
        self.x_in = nn.Linear(cfg.latent_dim, d)
        self.pos = nn.Parameter(torch.zeros(cfg.max_tokens, d))  # index = distance from newest token
        nn.init.normal_(self.pos, std=0.02)
        self.k_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.c_in = nn.Linear(cfg.music_dim, d)
        self.null = nn.Parameter(torch.zeros(d))
        nn.init.normal_(self.null, std=0.02)
        # standardization of raw music features (fitted on the training set, saved with the model)
        self.register_buffer("music_mean", torch.zeros(cfg.music_dim))
        self.register_buffer("music_std", torch.ones(cfg.music_dim))
        self.ada = nn.Linear(d, 6 * d)  # cond_t -> shift/scale/gate, shared by all blocks
        nn.init.zeros_(self.ada.weight)
        nn.init.zeros_(self.ada.bias)
        self.blocks = nn.ModuleList(Block(d, cfg.n_heads, cfg.mlp_ratio, cfg.mlp_act) for _ in range(cfg.n_layers))
        self.norm_out = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.ada_out = nn.Linear(d, 2 * d)
        self.out = nn.Linear(d, cfg.latent_dim)
        for m in (self.ada_out, self.out):
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)
        self._frozen: dict | None = None  # inference graphs by input shape, after ``warm_up``

    def forward(self, x: torch.Tensor, k: torch.Tensor, c: torch.Tensor, null: torch.Tensor | None = None) -> torch.Tensor:
        """Raw network output (v_hat or x0_hat by ``cfg.prediction``), (B, N, Dz).

        x (B, N, Dz) noisy latents; k (B, N) noise levels; c (B, N, Dc) raw music features;
        null (B,) or (B, N) bool, True = use the learned null condition instead of c.
        """
        B, N, _ = x.shape
        if N > self.cfg.max_tokens:
            raise ValueError(f"buffer of {N} tokens exceeds max_tokens={self.cfg.max_tokens}")
        pos = self.pos[:N].flip(0)  # last token -> pos[0]
        h = self.x_in(x) + pos
        music = self.c_in((c - self.music_mean) / self.music_std)
        if null is not None:
            null = null.to(torch.bool)
            if null.dim() == 1:
                null = null[:, None].expand(B, N)
            music = torch.where(null[..., None], self.null.to(music.dtype), music)
        cond = self.k_mlp(timestep_embedding(k, self.cfg.d_model)) + music
        cond = F.silu(cond)
        mod = self.ada(cond).view(B, N, 6, self.cfg.d_model)
        for blk in self.blocks:
            h = blk(h, mod)
        s, b = self.ada_out(cond).chunk(2, dim=-1)
        return self.out(self.norm_out(h) * (1 + s) + b)

    def to_velocity(self, out: torch.Tensor, x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        if self.cfg.prediction == "v":
            return out
        return (x - out) / k.clamp(min=self.cfg.k_min)[..., None]

    def velocity(self, x: torch.Tensor, k: torch.Tensor, c: torch.Tensor, null: torch.Tensor | None = None) -> torch.Tensor:
        """v = dx/dk (B, N, Dz); Euler step x <- x - v * dk. See ``forward`` for arguments."""
        return self.to_velocity(self(x, k, c, null), x, k)

    def fast_velocity(self, x: torch.Tensor, k: torch.Tensor, c: torch.Tensor, null: torch.Tensor) -> torch.Tensor:
        """``velocity`` for inference: the same network traced and frozen by TorchScript once per
        batch size, which fuses ops and drops the Python dispatch that dominates a network
        this small (about 30% of a CPU forward).
        Only after ``warm_up`` (the graphs hold the weights as constants, so a model whose
        weights are still changing must not use them; ``train()``, ``load_state_dict`` and
        ``.to()`` drop them), and only for the full buffer (``max_tokens``, the steady state):
        the few shorter ones at the start of a stream run eager rather than each paying a
        trace. Eager while training, under autograd, or when tracing fails."""
        null = null.to(torch.bool)
        return self._run_frozen(("velocity", tuple(x.shape), tuple(null.shape), x.dtype),
                                lambda: _Velocity(self), self.velocity, (x, k, c, null))

    def fast_guided_step(self, x: torch.Tensor, k: torch.Tensor, c: torch.Tensor, eps2: torch.Tensor,
                         k_hist: torch.Tensor, guidance: torch.Tensor, dt: torch.Tensor,
                         tg: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``core.model.guidance.guided_euler_step`` on this model: guidance mix, both
        branches' forward and the Euler step as one frozen graph per (streams, mode), under the
        same conditions as ``fast_velocity`` (after ``warm_up``, full buffer, inference);
        otherwise the same function runs eagerly."""
        def eager(*a):
            return guided_euler_step(self.velocity, *a, tg=tg)

        return self._run_frozen(("guided", bool(tg), tuple(x.shape), x.dtype), lambda: GuidedStep(self, bool(tg)),
                                eager, (x, k, c, eps2, k_hist, guidance, dt))

    def _run_frozen(self, key: tuple, module, eager, args: tuple):
        """``eager(*args)``, or the frozen TorchScript graph of ``module()`` traced on ``args``
        (cached under ``key``) when the fast path applies: after ``warm_up``, in inference, on
        the full buffer. A failed trace falls back to ``eager`` for that key."""
        x = args[0]
        if (self._frozen is None or self.training or torch.is_grad_enabled()
                or x.shape[1] != self.cfg.max_tokens):
            return eager(*args)
        fn = self._frozen.get(key)
        if fn is None:
            try:
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fn = torch.jit.freeze(torch.jit.trace(module().eval(), args))
            except Exception:  # pragma: no cover - tracing is an optimisation only
                fn = eager
            self._frozen[key] = fn
        return fn(*args)

    def warm_up(self, batch: int) -> None:
        """Freeze the weights for inference and trace the steady-state graphs for ``batch`` rows
        (and, for an even ``batch``, the guided solver step of ``batch/2`` streams) now
        (~0.1 s each), not on a live tick. In-place weight edits after this are not seen."""
        if self._frozen is None:
            self._frozen = {}
        N, p = self.cfg.max_tokens, next(self.parameters())
        with torch.no_grad():
            self.fast_velocity(torch.zeros(batch, N, self.cfg.latent_dim, dtype=p.dtype), torch.zeros(batch, N, dtype=p.dtype),
                               torch.zeros(batch, N, self.cfg.music_dim, dtype=p.dtype), torch.zeros(batch, dtype=torch.bool))
            if batch % 2 == 0:  # the sampler's guided step for batch/2 streams, both samplers
                S = batch // 2
                x, c = torch.zeros(S, N, self.cfg.latent_dim, dtype=p.dtype), torch.zeros(S, N, self.cfg.music_dim, dtype=p.dtype)
                k, kh, one = torch.zeros(S, N, dtype=p.dtype), torch.zeros(N, dtype=p.dtype), torch.ones((), dtype=p.dtype)
                for tg in (True, False):
                    self.fast_guided_step(x, k, c, x, kh, one, one, tg)

    def train(self, mode: bool = True):
        if mode:
            self._frozen = None  # weights will change: drop the traced graphs
        return super().train(mode)

    def _apply(self, fn, *args, **kwargs):
        self._frozen = None
        return super()._apply(fn, *args, **kwargs)

    def load_state_dict(self, *args, **kwargs):
        self._frozen = None
        return super().load_state_dict(*args, **kwargs)

    def predict_x0(self, x: torch.Tensor, k: torch.Tensor, c: torch.Tensor, null: torch.Tensor | None = None) -> torch.Tensor:
        out = self(x, k, c, null)
        return out if self.cfg.prediction == "x0" else x - k[..., None] * out

    def loss(self, x0: torch.Tensor, c: torch.Tensor, k: torch.Tensor, generator: torch.Generator | None = None,
             null: torch.Tensor | None = None, loss_mask: torch.Tensor | None = None) -> tuple[torch.Tensor, dict[str, float]]:
        """Flow-matching loss in velocity space, masked to tokens with k > 0.

        x0 (B, N, Dz) clean (normalized) latents, c (B, N, Dc), k (B, N). ``null`` (B,) bool;
        when None it is drawn with probability ``cfg.p_uncond`` per sample. ``loss_mask``
        (B, N) bool narrows the loss further (rollout rows: the window only)."""
        B = x0.shape[0]
        eps = torch.randn(tuple(x0.shape), generator=generator, device=x0.device, dtype=x0.dtype)
        if null is None:
            null = torch.rand(B, generator=generator, device=x0.device) < self.cfg.p_uncond
        kk = k[..., None]
        x = (1 - kk) * x0 + kk * eps
        v_target = eps - x0
        v_hat = self.velocity(x, k, c, null)
        mask = (k > 0) if loss_mask is None else (k > 0) & loss_mask.to(torch.bool)
        mask = mask.to(x0.dtype)
        err = (v_hat - v_target).pow(2).mean(-1)
        loss = (err * mask).sum() / mask.sum().clamp(min=1.0)
        return loss, {"loss": loss.item(), "frac_active": mask.mean().item()}


class _Velocity(nn.Module):
    """``Denoiser.velocity`` as a module's forward (what TorchScript traces)."""

    def __init__(self, model: Denoiser):
        super().__init__()
        self.model = model

    def forward(self, x, k, c, null):
        return self.model.velocity(x, k, c, null)
