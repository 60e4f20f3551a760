"""Noise-level schedules of latent diffusion forcing (paper, "Hybrid Temporal Schedule").

Each token t of a sequence has its own noise level k_t in [0, 1] (0 = clean latent,
1 = pure noise; x^k = (1 - k) x0 + k eps). Positions ``t`` are float tensors of token
indices inside the current buffer; ``tau`` is the "current time" (the newest position
of the denoising window), ``l`` the window length.

    mono:  k = clamp((t - (tau - l)) / l, 0, 1)            clean before tau-l, noise after tau
    hist:  k = clamp(((tau - l_ctx - l) - t) / l_hist, 0, 1)  noise rising into the distant past
    trap:  k = max(hist, mono)

At streaming time (Algorithm 1) the window is the last ``l`` tokens of the buffer, so
``tau`` is the index of the newest token and the window {tau-l+1..tau} has levels
1/l, 2/l, ..., 1 before the step; one Euler step of 1/l cleans the oldest window token.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

RANDOM, MONO, TRAP = 0, 1, 2
KIND_NAMES = ("random", "mono", "trap")


def _f(x, like: torch.Tensor | None = None) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.to(torch.float32) if not x.is_floating_point() else x
    return torch.as_tensor(x, dtype=torch.float32, device=None if like is None else like.device)


def mono_schedule(t, tau, l) -> torch.Tensor:
    """k_t^mono = clamp((t - (tau - l)) / l, 0, 1). Broadcasts over t, tau, l."""
    t = _f(t)
    tau, l = _f(tau, t), _f(l, t)
    return ((t - (tau - l)) / l).clamp(0.0, 1.0)


def hist_schedule(t, tau, l, l_ctx, l_hist) -> torch.Tensor:
    """k_t^hist = clamp(((tau - l_ctx - l) - t) / l_hist, 0, 1); l_hist > 0."""
    t = _f(t)
    tau, l, l_ctx, l_hist = (_f(v, t) for v in (tau, l, l_ctx, l_hist))
    return (((tau - l_ctx - l) - t) / l_hist).clamp(0.0, 1.0)


def trap_schedule(t, tau, l, l_ctx, l_hist) -> torch.Tensor:
    """k_t^trap = max(k_t^hist, k_t^mono)."""
    return torch.maximum(hist_schedule(t, tau, l, l_ctx, l_hist), mono_schedule(t, tau, l))


def random_schedule(shape, generator: torch.Generator | None = None) -> torch.Tensor:
    """k_t ~ U(0, 1) independently per token (vanilla diffusion forcing)."""
    return torch.rand(shape, generator=generator)


@dataclass(frozen=True)
class ScheduleConfig:
    """Categorical over schedule types plus the ranges their parameters are drawn from.

    Ranges are inclusive integer ``(lo, hi)`` pairs drawn uniformly per row. ``tau`` is a
    continuous uniform draw in [min(l, N) - 1, N - 1] so the whole window lies in the crop
    (and fractional levels, which appear when the live window knob changes, are seen).
    ``p_tail`` of the mono/trap rows put tau at the last token exactly, as streaming does.
    """

    p_random: float = 0.2
    p_mono: float = 0.4
    p_trap: float = 0.4
    window: tuple[int, int] = (6, 10)
    l_ctx: tuple[int, int] = (2, 16)
    l_hist: tuple[int, int] = (2, 24)
    p_tail: float = 0.5

    def probs(self) -> torch.Tensor:
        p = torch.tensor([self.p_random, self.p_mono, self.p_trap], dtype=torch.float64)
        if (p < 0).any() or p.sum() <= 0:
            raise ValueError(f"schedule probabilities must be >= 0 with a positive sum, got {p.tolist()}")
        return p / p.sum()


def _randint(lo_hi: tuple[int, int], n: int, g: torch.Generator | None) -> torch.Tensor:
    lo, hi = int(lo_hi[0]), int(lo_hi[1])
    return torch.randint(lo, hi + 1, (n,), generator=g).to(torch.float32)


def sample_hybrid_schedule(batch: int, n_tokens: int, cfg: ScheduleConfig, generator: torch.Generator | None = None):
    """Draw noise levels for a batch of crops: returns ``(k (B, N) float32, kind (B,) long)``.

    The schedule TYPE is drawn PER ROW (each sample of the batch gets its own draw from the
    categorical; the paper draws one per iteration — per row is the same distribution with
    less gradient variance). ``kind`` uses RANDOM=0, MONO=1, TRAP=2.
    """
    g = generator
    kind = torch.multinomial(cfg.probs(), batch, replacement=True, generator=g)
    t = torch.arange(n_tokens, dtype=torch.float32)[None, :]  # (1, N)
    l = _randint(cfg.window, batch, g).clamp(min=1.0)
    lo = torch.minimum(l, torch.tensor(float(n_tokens))) - 1.0
    hi = torch.full((batch,), float(n_tokens - 1))
    tau = lo + (hi - lo) * torch.rand(batch, generator=g)
    tail = torch.rand(batch, generator=g) < cfg.p_tail
    tau = torch.where(tail, hi, tau)
    l_ctx = _randint(cfg.l_ctx, batch, g)
    l_hist = _randint(cfg.l_hist, batch, g).clamp(min=1.0)
    col = lambda v: v[:, None]  # noqa: E731
    k_mono = mono_schedule(t, col(tau), col(l))
    k_trap = trap_schedule(t, col(tau), col(l), col(l_ctx), col(l_hist))
    k_rand = random_schedule((batch, n_tokens), g)
    kk = kind[:, None]
    k = torch.where(kk == RANDOM, k_rand, torch.where(kk == MONO, k_mono, k_trap))
    return k, kind
