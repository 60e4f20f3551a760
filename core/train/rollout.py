"""Own-history rollouts: training rows whose history the denoiser made itself.

Free-running, the streaming sampler continues its own output, and a model trained only on
corpus histories slowly calms down there (``discoforcing eval energy``: a third of the
corpus's joint speed after 10 s, while the same model continuing real history keeps all of it):
exposure bias. The rollout fine-tune shows the model the histories it will meet. A pool of
corpus crops is streamed by the FIFO sampler exactly as at inference (temporal guidance,
window ``l``), on real history for the first ``forced`` ticks and free after that; each
training row is the last ``history`` tokens of the free stream followed by the corpus's
window at the same music frames.

The corpus window does not continue a history that has drifted, so it is moved to start
where the history ends, ``z_t + (h_last - z_last) * decay^(t+1)``: the target has the corpus's
dynamics from the history's last token on, and the offset to the corpus fades over the window
(experiment runs, all test clips x 20 s against the test split: FID_g 386 without it, 28 with
it, the shipped model 283). The loss covers the window only; the history is the
model's, not a target.

Measured (docs/experiments/x0-vs-v.md): on an x0-prediction model the free-running stream gets back to the corpus's
joint speed, but its motion is kinetically less real (FID_k several times higher, mean joint
acceleration ~2x the corpus's). On a v-prediction model, which keeps its energy but slides and
keeps moving in a mute, it stops both and keeps the body's kinetics (acceleration 1.08x the
corpus's): the shipped df_vqpae is that pair.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import torch

from core.data.dataset import LatentCrops
from core.model.schedules import ScheduleConfig, mono_schedule, trap_schedule
from core.sampling.fifo import SamplerParams, StreamingSampler


@dataclass(frozen=True)
class RolloutConfig:
    rows: int = 8  # rollout rows in each training batch (the rest are corpus rows)
    streams: int = 64  # streams per pool refill (one batched sampler)
    forced: int = 12  # ticks on real history before the stream runs free
    free: int = 60  # free-running ticks per refill
    min_free: int = 27  # the first row's window starts this many tokens into the free stream (>= history: all the model's)
    every: int = 3  # one row every ``every`` tokens of the free stream
    reuse: int = 2  # each row is trained on this many times (fresh noise and levels each time)
    offset_decay: float = 0.9  # per token: how fast the window's offset to the corpus fades
    p_trap: float = 0.5  # rows with trapezoid-noised history (the rest monotonic), as TG sees it


class RolloutPool:
    """Rollout rows for a denoiser, refilled from the current weights when they run out.

    ``take(model, n, g)`` returns ``(z (n, N, Dz), c (n, N, Dc), k (n, N), loss_mask (n, N))``
    for a buffer of ``N = max_tokens`` tokens: history = the model's own free stream, window
    (the last ``window`` tokens) = the offset-corrected corpus window, noised by ``k``; the
    trapezoid's l_ctx / l_hist ranges are the denoiser's training ``schedule``'s."""

    def __init__(self, latents, music, max_tokens: int, window: int, cfg: RolloutConfig = RolloutConfig(),
                 sampler: SamplerParams | None = None, events=None, p_event: float = 0.0,
                 schedule: ScheduleConfig = ScheduleConfig(), groups=None, shares=None) -> None:
        if not 1 <= window < max_tokens:
            raise ValueError(f"window must be in [1, {max_tokens - 1}], got {window}")
        self.N, self.W, self.H = int(max_tokens), int(window), int(max_tokens) - int(window)
        self.cfg, self.schedule = cfg, schedule
        self.params = sampler or SamplerParams(window=self.W)
        # crop = H real tokens before the stream starts + the stream + one window after it
        self.length = self.H + cfg.forced + cfg.free + self.W
        self.crops = LatentCrops(latents, music, self.length, events, p_event, groups=groups, shares=shares)
        self.rows_z: torch.Tensor | None = None
        self.rows_c: torch.Tensor | None = None
        self.next = 0
        self.refills = 0

    @torch.no_grad()
    def refill(self, model, g: torch.Generator) -> None:
        """Stream ``cfg.streams`` corpus crops with a copy of ``model`` (its weights as they are now) and cut rows."""
        cfg, H, W = self.cfg, self.H, self.W
        # Eager, not ``warm_up``: at 64 streams a traced graph is no faster, and every trace of a
        # fresh copy stays in TorchScript's memory (~0.5 GB per refill: a 10-minute fine-tune
        # ran out of 24 GB).
        m = copy.deepcopy(model).cpu().eval()
        z, c = self.crops.sample(cfg.streams, g)
        s = StreamingSampler(m, m.cfg.latent_dim, m.cfg.music_dim, self.N, self.params, batch=cfg.streams,
                             seed=int(torch.randint(1 << 30, (), generator=g)),
                             init_latent=z[:, H - 1], init_music=c[:, H - 1])
        hist = z.clone()  # stream token i sits at crop index H + i
        ticks = cfg.forced + cfg.free
        first_free = cfg.forced - self.params.window + 1  # first token emitted after forcing stops
        for i in range(ticks):
            if i < cfg.forced:
                s.force_history(z, offset=H)
            for j, tok in s.step(c[:, H + i]):
                if j >= first_free:
                    hist[:, H + j] = tok
        zs, cs = [], []
        w = cfg.offset_decay ** torch.arange(1, W + 1, dtype=z.dtype)
        last = ticks - self.params.window  # newest emitted token index
        for e in range(first_free + cfg.min_free, last + 2, cfg.every):  # e: first window token
            b = H + e  # crop index of the window's first token
            a = b - H
            win = z[:, b:b + W] + (hist[:, b - 1] - z[:, b - 1])[:, None] * w[None, :, None]
            zs.append(torch.cat([hist[:, a:b], win], 1))
            cs.append(c[:, a:b + W])
        if not zs:
            raise ValueError(f"rollout config leaves no rows: {cfg}")
        zz, cc = torch.cat(zs), torch.cat(cs)
        order = torch.cat([torch.randperm(len(zz), generator=g) for _ in range(cfg.reuse)])
        self.rows_z, self.rows_c, self.next = zz[order], cc[order], 0
        self.refills += 1

    def levels(self, n: int, g: torch.Generator) -> torch.Tensor:
        """Noise levels of rollout rows: the streaming window at the tail (monotonic), and for
        ``p_trap`` of the rows the history re-noised by the trapezoid schedule too."""
        sc = self.schedule
        t = torch.arange(self.N, dtype=torch.float32)[None]
        tau = float(self.N - 1)
        ctx = torch.randint(sc.l_ctx[0], sc.l_ctx[1] + 1, (n, 1), generator=g).float()
        lh = torch.randint(sc.l_hist[0], sc.l_hist[1] + 1, (n, 1), generator=g).float().clamp(min=1.0)
        km = mono_schedule(t, tau, self.W).expand(n, self.N)
        kt = trap_schedule(t, tau, self.W, ctx, lh)
        return torch.where(torch.rand(n, 1, generator=g) < self.cfg.p_trap, kt, km).contiguous()

    def take(self, model, n: int, g: torch.Generator):
        if self.rows_z is None or self.next + n > len(self.rows_z):
            self.refill(model, g)
        z, c = self.rows_z[self.next:self.next + n], self.rows_c[self.next:self.next + n]
        self.next += n
        mask = torch.zeros(n, self.N, dtype=torch.bool)
        mask[:, self.N - self.W:] = True  # the window only: the history is the model's own
        return z, c, self.levels(n, g), mask
