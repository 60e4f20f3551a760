"""The FIFO streaming sampler (DiscoForcing, Algorithm 1) with temporal guidance.

A latent buffer of at most ``max_tokens`` tokens (the paper's T) slides over the stream. Its tail is the
denoising window of ``l`` tokens whose noise levels follow the monotonic schedule
(1/l, 2/l, ..., 1 from oldest to newest). Each tick appends one pure-noise token with the
newest music feature, takes one solver step of size 1/l over the window (optionally split
into ``steps``), and emits the oldest window token, which has just reached k = 0.

Temporal guidance (TG) mixes two branches that run in one batched forward pass:

    v = v_hist + omega * (v_cond - v_hist),
    v_hist = v(x, k_mono, null),  v_cond = v(x_trap, k_trap, c)

where ``x_trap`` is the buffer with its distant history re-noised by the trapezoid
schedule. Classifier-free guidance (CFG), the baseline, keeps the clean history in both
branches and only drops the music.

The cost per tick is flat: the buffer never grows past ``max_tokens``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import torch

from core.model.schedules import mono_schedule, trap_schedule
from core.model.guidance import guided_euler_step


class VelocityModel(Protocol):
    def velocity(self, x: torch.Tensor, k: torch.Tensor, c: torch.Tensor, null: torch.Tensor) -> torch.Tensor: ...


@dataclass(frozen=True)
class SamplerParams:
    """Live sampler settings (a snapshot; the engine swaps it between ticks)."""

    window: int = 10  # l: tokens being denoised; also the latency in frames
    guidance: float = 1.0  # omega: the guidance scale
    l_ctx: int = 8  # l_ctx: clean context before the window (trapezoid schedule)
    l_hist: int = 8  # l_hist: ramp length of the noisier distant history
    steps: int = 1  # solver steps per emitted token (network evaluations per token: window x steps)
    sampler: str = "tg"  # "tg" (temporal guidance) or "cfg"


class StreamingSampler:
    """FIFO diffusion-forcing sampler over ``batch`` independent streams.

    ``step(c)`` consumes the music feature of the newest frame for each stream, (B, Dc), and
    returns the emitted clean latent, (B, Dz). Tokens live in the model's normalized latent
    space. Deterministic given ``seed``.
    """

    def __init__(self, model: VelocityModel, latent_dim: int, music_dim: int, max_tokens: int,
                 params: SamplerParams = SamplerParams(), batch: int = 1, seed: int = 0,
                 init_latent: torch.Tensor | None = None, init_music: torch.Tensor | None = None,
                 dtype: torch.dtype = torch.float32) -> None:
        self.model = model
        self.dz, self.dc, self.max_tokens, self.batch, self.dtype = latent_dim, music_dim, max_tokens, batch, dtype
        self.params = self._check(params)
        self.gen = torch.Generator().manual_seed(int(seed))
        self.tau = 0  # tokens emitted so far
        self.nan_resets = 0
        z0 = torch.zeros(batch, latent_dim, dtype=dtype) if init_latent is None else init_latent.to(dtype).expand(batch, latent_dim)
        c0 = torch.zeros(batch, music_dim, dtype=dtype) if init_music is None else init_music.to(dtype).expand(batch, music_dim)
        self._rest = z0.clone()
        # Start from rest: a short clean history of the rest latent, and the window holding the
        # same latent noised to its monotonic levels, so the first frames continue from rest.
        l = self.params.window
        n_hist = min(l, max_tokens - l)
        self.x = z0[:, None].repeat(1, n_hist, 1)
        self.c = c0[:, None].repeat(1, n_hist, 1)
        self.k = torch.zeros(batch, n_hist, dtype=dtype)
        levels = torch.arange(1, l, dtype=dtype) / l  # levels after the next append shifts them
        # The window before the first append: l-1 tokens at levels 1/l .. (l-1)/l.
        eps = self._noise(batch, l - 1)
        xw = (1 - levels)[None, :, None] * z0[:, None] + levels[None, :, None] * eps
        self.x = torch.cat([self.x, xw], 1)
        self.c = torch.cat([self.c, c0[:, None].repeat(1, l - 1, 1)], 1)
        self.k = torch.cat([self.k, levels[None].repeat(batch, 1)], 1)
        self.newest = -1  # index of the newest token: music frame 0 is the first appended
        self.next_emit = -(l - 1)  # the start-up history (rest) counts as already emitted

    # ------------------------------------------------------------------ helpers
    def _noise(self, batch: int, n: int) -> torch.Tensor:
        """(batch, n, Dz) standard normal noise from the stream's generator."""
        return torch.randn((batch, n, self.dz), generator=self.gen, dtype=self.dtype)

    def _check(self, p: SamplerParams) -> SamplerParams:
        if p.sampler not in ("tg", "cfg"):
            raise ValueError(f"sampler must be 'tg' or 'cfg', got {p.sampler!r}")
        if not 1 <= p.window < self.max_tokens:
            raise ValueError(f"window must be in [1, {self.max_tokens - 1}], got {p.window}")
        if p.steps < 1 or p.l_hist < 1 or p.l_ctx < 0:
            raise ValueError(f"invalid sampler parameters: {p}")
        return p

    @property
    def latency_frames(self) -> int:
        """Steps (frames) between the newest music a token hears and the step that emits it."""
        return self.params.window

    def set_params(self, params: SamplerParams) -> None:
        """Swap live parameters. A new window length re-levels the current window through the
        model's clean estimate, so the stream continues without a jump."""
        params = self._check(params)
        old = self.params
        self.params = params
        if params.window != old.window:
            self._relevel(params.window)

    # ------------------------------------------------------------------ core step
    def _solver_step(self, dt: float) -> None:
        """One guided Euler step of the whole buffer (``core.model.guidance``); through the
        model's frozen graph where it has one."""
        p = self.params
        B, N, _ = self.x.shape
        tg = p.sampler == "tg"
        # TG re-noises the clean history to the trapezoid levels; CFG needs neither input.
        k_hist = self._trap_levels(N, p) if tg else self.k[0]
        eps2 = self._noise(B, N) if tg else self.x
        g = torch.tensor(p.guidance, dtype=self.dtype)
        d = torch.tensor(dt, dtype=self.dtype)
        fast = getattr(self.model, "fast_guided_step", None)
        with torch.no_grad():
            if callable(fast):
                self.x, self.k = fast(self.x, self.k, self.c, eps2, k_hist, g, d, tg)
            else:
                self.x, self.k = guided_euler_step(self.model.velocity, self.x, self.k, self.c, eps2, k_hist, g, d, tg)

    def _trap_levels(self, N: int, p: SamplerParams) -> torch.Tensor:
        """Trapezoid levels over a buffer of N tokens (cached: they only change with N and
        the knobs)."""
        key = (N, p.window, p.l_ctx, p.l_hist)
        if getattr(self, "_trap_key", None) != key:
            t = torch.arange(N, dtype=self.dtype)
            self._trap_cache = trap_schedule(t, float(N - 1), p.window, p.l_ctx, p.l_hist)
            self._trap_key = key
        return self._trap_cache

    def step(self, c_new: torch.Tensor) -> list[tuple[int, torch.Tensor]]:
        """Append the newest frame's music feature (B, Dc), take one solver step of 1/l over
        the window, and return the tokens that reached k = 0 as ``[(index, (B, Dz))]``.

        In steady state exactly one token (index = newest - l + 1) is emitted per step.
        Right after the window grows, a few steps emit nothing (latency rises); right after
        it shrinks, one step emits several (latency falls)."""
        p = self.params
        B = self.batch
        c_new = c_new.to(self.dtype).reshape(B, self.dc)
        self._append(self._noise(B, 1), c_new[:, None], torch.ones(B, 1, dtype=self.dtype))
        dt = 1.0 / (p.window * p.steps)
        for _ in range(p.steps):
            self._solver_step(dt)
        if not torch.isfinite(self.x).all():
            self._nan_reset()
        self.tau += 1
        return self._collect()

    def _append(self, x: torch.Tensor, c: torch.Tensor, k: torch.Tensor) -> None:
        self.x = torch.cat([self.x, x], 1)
        self.c = torch.cat([self.c, c], 1)
        self.k = torch.cat([self.k, k], 1)
        self.newest += x.shape[1]
        drop = self.x.shape[1] - self.max_tokens
        if drop > 0:
            self.x, self.c, self.k = self.x[:, drop:], self.c[:, drop:], self.k[:, drop:]

    def _collect(self) -> list[tuple[int, torch.Tensor]]:
        """Clean tokens not yet emitted, oldest first."""
        N = self.x.shape[1]
        first = self.newest - N + 1  # index of buffer position 0
        out = []
        clean = (self.k == 0).all(0)
        for pos in range(max(0, self.next_emit - first), N):
            if not clean[pos]:
                break
            out.append((first + pos, self.x[:, pos].clone()))
        self.next_emit += len(out)
        return out

    def force_history(self, latents: torch.Tensor, offset: int = 0) -> None:
        """Teacher forcing: overwrite the buffer's clean tokens with ``latents`` (stream token i
        <- ``latents[..., offset + i, :]``; (T, Dz) for every stream or (B, T, Dz) per stream).
        Tokens outside ``latents`` and the noisy window are left alone. Used by the energy
        diagnostic and by the rollout fine-tune, which start streams on real history."""
        N = self.x.shape[1]
        first = self.newest - N + 1  # stream index of buffer position 0
        clean = (self.k == 0).all(0)
        T = latents.shape[-2]
        for pos in range(N):
            i = offset + first + pos
            if clean[pos] and 0 <= i < T:
                self.x[:, pos] = latents[..., i, :].to(self.x.dtype)

    # ------------------------------------------------------------------ recovery
    def _nan_reset(self) -> None:
        """Rebuild non-finite tokens from the last finite clean token (or rest) and go on."""
        self.nan_resets += 1
        clean = self.k == 0
        finite = torch.isfinite(self.x).all(-1)
        for b in range(self.batch):
            good = torch.nonzero(clean[b] & finite[b]).flatten()
            last = self.x[b, good[-1]].clone() if len(good) else self._rest[b].clone()
            bad_clean = clean[b] & ~finite[b]
            self.x[b][bad_clean] = last
            noisy = ~clean[b]
            kk = self.k[b][noisy][:, None]
            eps = self._noise(1, int(noisy.sum()))[0]
            self.x[b][noisy] = (1 - kk) * last + kk * eps

    def _relevel(self, new_window: int) -> None:
        """Move the noisy tokens to the monotonic schedule of a new window length through the
        model's clean and noise estimates (a DDIM-like jump). Clean tokens, emitted or not,
        stay as they are: a longer window stalls emission for a few ticks, a shorter one
        makes the oldest noisy tokens clean at once."""
        N = self.x.shape[1]
        t = torch.arange(N, dtype=self.dtype)
        # Before the next append: the newest existing token sits one below k = 1.
        target = mono_schedule(t, float(N), new_window).expand(self.batch, N)
        noisy = self.k > 0
        target = torch.where(noisy, target, torch.zeros_like(target))
        if torch.equal(target, self.k):
            return
        with torch.no_grad():
            v = self.model.velocity(self.x, self.k, self.c, torch.zeros(self.batch, dtype=torch.bool))
        k = self.k[..., None]
        # x = (1-k) x0 + k eps and v = eps - x0  =>  x0 = x - k v, eps = x + (1-k) v
        x0 = self.x - k * v
        eps = self.x + (1 - k) * v
        kn = target[..., None]
        self.x = torch.where(noisy[..., None], (1 - kn) * x0 + kn * eps, self.x)
        self.k = target.contiguous()
