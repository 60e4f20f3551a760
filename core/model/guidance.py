"""One solver step of the denoising window with temporal guidance (TG) or CFG.

    v_hist = v(x, k_mono, null),  v_cond = v(x_trap, k_trap, c)
    v      = v_hist + omega * (v_cond - v_hist)          (the paper's Algorithm 1; omega = ``guidance``)

TG's conditional branch sees the buffer with its clean history re-noised to the trapezoid
levels ``k_hist`` (the window keeps its own levels); CFG keeps the clean history in both
branches and only drops the music. Both branches run as one batched forward (rows 0..B-1
unconditional, B..2B-1 conditional), then one Euler step x <- x - v * (k - k_next).

A pure function of tensors, so the same code runs eagerly and as one TorchScript graph
(``GuidedStep``, traced by ``Denoiser.fast_guided_step``): on a network this small the
dozen element-wise ops around the forward cost a tenth of a tick in Python dispatch alone.
It lives with the model, below the sampler: the model traces it, the sampler
(``core.sampling.fifo``) calls it, and the model never imports the sampler.
"""
from __future__ import annotations

from typing import Callable

import torch
import torch.nn as nn

Velocity = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def guided_euler_step(velocity: Velocity, x: torch.Tensor, k: torch.Tensor, c: torch.Tensor, eps2: torch.Tensor,
                      k_hist: torch.Tensor, guidance: torch.Tensor, dt: torch.Tensor,
                      tg: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """x (B, N, Dz), k (B, N), c (B, N, Dc); eps2 (B, N, Dz) the noise that re-noises the
    history (TG only); k_hist (N,) trapezoid levels; the guidance scale omega and the step dt as
    0-d tensors.
    Returns the stepped (x, k); k reaching below 1e-5 is snapped to exactly 0."""
    B = x.shape[0]
    if tg:
        k_trap = torch.where(k > 0, k, k_hist.expand_as(k))
        kt = k_trap[..., None]
        x_trap = torch.where((k == 0)[..., None], (1 - kt) * x + kt * eps2, x)
        xs = torch.cat([x, x_trap], 0)
        ks = torch.cat([k, k_trap], 0)
    else:
        xs = torch.cat([x, x], 0)
        ks = torch.cat([k, k], 0)
    cs = torch.cat([c, c], 0)
    null = torch.cat([torch.ones(B, dtype=torch.bool), torch.zeros(B, dtype=torch.bool)])
    v = velocity(xs, ks, cs, null)
    v_hist, v_cond = v[:B], v[B:]
    v = v_hist + guidance * (v_cond - v_hist)
    k_next = (k - dt).clamp_min(0.0)
    k_next = torch.where(k_next < 1e-5, torch.zeros_like(k_next), k_next)
    return x - v * (k - k_next)[..., None], k_next


class GuidedStep(nn.Module):
    """``guided_euler_step`` with a model's ``velocity`` as a module's forward (what TorchScript
    traces)."""

    def __init__(self, model: nn.Module, tg: bool) -> None:
        super().__init__()
        self.model = model
        self.tg = tg

    def forward(self, x, k, c, eps2, k_hist, guidance, dt):
        return guided_euler_step(self.model.velocity, x, k, c, eps2, k_hist, guidance, dt, self.tg)
