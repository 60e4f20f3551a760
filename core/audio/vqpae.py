"""VQ-PAE: the paper's causal music encoder (Sec. "Causal Music Processing").

    audio --(fixed log-mel, hop 735, window ends at (t+1)*HOP)--> mel_t
          --(dilated causal Conv1D, left padding only)--> f_causal_t  (C channels)
    (a) f_vq_t  = RVQ(FFN_vq(f_causal_t))                  residual VQ, EMA codebooks
    (b) z_t     = W_pae f_causal_t  (K periodic channels); over the causal window z_{t-N+1..t}:
        FFT -> amplitude A, frequency F (power-weighted mean), offset B (DC);
        phase phi = atan2(FC_phase(window)) / 2pi;   f_pae(s) = A sin(2pi(F s - phi)) + B
    decoder (training only): [f_pae curves; f_vq] -> the mel window (autoencoder loss);
    beat anchor (training only, ``beat_weight``): channel 0's F and phase -> the annotated
    tempo and beat phase at the window's end.

Per-frame output c_t (``dim = vq_dim + 4K (+ 1)``; the shipped 32 + 4*8 + 1 = 65):

    [0 : vq_dim]                 f_vq (sum of the RVQ codewords)
    [vq_dim + 4k + 0, + 1]       A_k cos(2 pi phi_k), A_k sin(2 pi phi_k)   (phase at frame t)
    [vq_dim + 4k + 2]            F_k in Hz / 4 (a 120 bpm pulse is 2 Hz -> 0.5)
    [vq_dim + 4k + 3]            B_k
    [vq_dim + 4K]                frame loudness, mean normalised log-mel (``with_energy``)

Time s inside the window is in seconds with s = 0 at frame t (the window's last frame), so
phi is the phase *now*. Row t depends on audio up to (t+1)*HOP only: receptive field
= n_fft samples + (1 + sum (k-1) d) + N - 1 frames (~4.2 s at the defaults).

This module is the torch model (training, and ``encode_mel`` over a whole sequence). Its
NumPy twin for the live tick is ``core.audio.vqpae_stream``; checkpoint files and the
``MusicEncoder`` the engine uses are in ``core.audio.vqpae_encoder``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, ClassVar

import librosa
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from core.audio.io import HOP, SR
from core.retired import drop_retired
from core.timebase import FPS


@dataclass
class VQPAEConfig:
    """The defaults are the shipped encoder (``assets/checkpoints/default/music.json``)."""

    n_fft: int = 1024
    n_mels: int = 64
    hidden: int = 64
    kernel: int = 3
    dilations: tuple[int, ...] = (1, 2, 4, 8, 16)
    latent: int = 32  # channels of f_causal
    vq_dim: int = 32
    n_codebooks: int = 4
    codebook_size: int = 64
    pae_channels: int = 8  # K
    pae_window: int = 128  # N frames (~4.3 s)
    # Frequency F of a periodic channel: a power-weighted mean frequency over the window's
    # spectrum. DeepPhase's plain estimate is pae_fft 0, pae_fmin/fmax 0, pae_sharpness 1, no
    # Hann window; the shipped defaults sharpen it into a sub-bin peak estimate inside the
    # musical pulse band (45-210 bpm: Hann window, zero padding to pae_fft points, weights
    # P^pae_sharpness over [pae_fmin, pae_fmax] Hz), which a linear probe can read tempo from;
    # the plain mean is biased towards mid-band.
    pae_fft: int = 512  # FFT length for F (0: the window length, no padding)
    pae_fmin: float = 0.75  # Hz; 0: no lower limit (DC is always excluded)
    pae_fmax: float = 3.5  # Hz; 0: up to Nyquist
    pae_sharpness: float = 4.0  # exponent of the power weights (1: DeepPhase's mean frequency)
    pae_hann: bool = True
    pae_log_freq: bool = True  # feature log2(F / 2 Hz) instead of F / 4 (tempo is multiplicative)
    # Append the front end's frame loudness (mean normalised log-mel of frame t) to c_t. The
    # learned branches look back 2-4 s (conv receptive field, PAE window), so on their own they
    # tell "the music just stopped" only seconds later; this one fixed number tells it at once.
    with_energy: bool = True
    # Beat anchoring (training only; inference is unchanged): weight of an auxiliary loss that
    # ties periodic channel 0 to the annotated beat at the window's end, its F to the tempo
    # (squared log2 ratio) and its phase to the beat phase (1 - cos). The plain autoencoder
    # leaves each channel free to lock onto the beat, half of it or the bar (octave errors in
    # about a third of the frames); the anchor makes one channel the beat. 0 = autoencoder only;
    # windows without annotations (silence, imported clips without beats) are left out.
    beat_weight: float = 1.0
    # The causal beat tracker (``core.audio.beat_tracker``, no weights) read at frame t -- cos and
    # sin of its beat phase, log2 of its tempo over 120 bpm -- as three more input channels of
    # the causal conv beside the log-mel. On recorded songs the VQ-PAE trained on mel alone does
    # not find the beat (docs/experiments/recorded_music.md); the tracker hears it as well there
    # as on synthesized music. False: the paper's mel-only input.
    tracker_input: bool = False
    # Periodic channel 0's F is the tracker's tempo (its input channel at frame t) instead of the
    # FFT estimate over the window; its phase stays learned. Over a 4.3-s window the FFT's bins
    # are 14 bpm apart, and the sub-bin estimate on a learned channel missed recorded songs'
    # tempo by 4-6 % where the tracker it reads was right (docs/experiments/recorded_music.md).
    # Needs ``tracker_input``.
    tracker_tempo: bool = False
    # The encoder's tracker refines its period within 6 % of the metrical level it chose (the
    # tracker's ``refine``): at 30 frames/s a fast beat's period falls between whole lags. Its
    # own instance only; the tracker that times beat lock does not refine (there it lowered BAS).
    tracker_refine: bool = False
    decoder_hidden: int = 64
    commitment: float = 0.25
    ema_decay: float = 0.95
    dead_usage: float = 0.05  # EMA cluster size below this -> code re-initialised

    # experiments that did not ship (``core.retired``): the beat-phase channel and the silence gate
    RETIRED: ClassVar[dict[str, Any]] = {"beat_phase": False, "beat_phase_amp": None, "silence_gate": False,
                                         "silence_floor": None}

    @property
    def dim(self) -> int:
        return self.vq_dim + 4 * self.pae_channels + int(self.with_energy)

    @property
    def n_in(self) -> int:
        """Input channels of the causal conv: the log-mel, then the tracker's (``tracker_input``)."""
        from core.audio.beat_tracker import N_CHANNELS

        return self.n_mels + N_CHANNELS * int(self.tracker_input)

    @property
    def conv_receptive_frames(self) -> int:
        return 1 + sum((self.kernel - 1) * d for d in self.dilations)

    @property
    def receptive_frames(self) -> int:
        return self.conv_receptive_frames + self.pae_window - 1

    def to_dict(self) -> dict:
        d = asdict(self)
        d["dilations"] = list(self.dilations)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "VQPAEConfig":
        known = {f.name for f in fields(cls)}
        d = drop_retired(cls, d)
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"VQ-PAE config has unknown keys {sorted(unknown)}")
        d = dict(d)
        if "dilations" in d:
            d["dilations"] = tuple(int(x) for x in d["dilations"])
        return cls(**d)


def tracker_tempo_hz(log2_tempo):
    """The tracker's tempo channel, log2(bpm / 120), in Hz (torch or numpy alike)."""
    return 2.0 * 2.0 ** log2_tempo


# ---------------------------------------------------------------------------------------
# Front end
# ---------------------------------------------------------------------------------------
class LogMel(nn.Module):
    """Fixed causal log-mel: frame t = samples [(t+1)*HOP - n_fft, (t+1)*HOP) (zeros before 0)."""

    def __init__(self, n_fft: int, n_mels: int) -> None:
        super().__init__()
        self.n_fft = n_fft
        win = torch.hann_window(n_fft, periodic=True, dtype=torch.float32)
        fb = torch.tensor(librosa.filters.mel(sr=SR, n_fft=n_fft, n_mels=n_mels, fmin=30.0, fmax=SR / 2),
                          dtype=torch.float32)
        # Not persistent: they are functions of the config, not learned.
        self.register_buffer("window", win, persistent=False)
        self.register_buffer("fb", fb, persistent=False)

    def frames(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., n_fft) time frames -> (..., n_mels) normalised log-mel."""
        spec = torch.fft.rfft(frames * self.window, dim=-1)
        power = spec.real.square() + spec.imag.square()
        mel = power @ self.fb.T
        # log10 with a floor; (x + 2) / 2 maps silence (-5) .. loud (3) to about -1.5 .. 2.5.
        return (torch.log10(mel + 1e-5) + 2.0) / 2.0

    def forward(self, audio: torch.Tensor) -> torch.Tensor:
        """(B, S) audio, S a multiple of HOP -> (B, n_mels, S // HOP)."""
        x = F.pad(audio, (self.n_fft - HOP, 0))
        fr = x.unfold(-1, self.n_fft, HOP)  # (B, T, n_fft)
        return self.frames(fr).transpose(1, 2)


# ---------------------------------------------------------------------------------------
# Encoder
# ---------------------------------------------------------------------------------------
class CausalConvEncoder(nn.Module):
    """1x1 in -> residual dilated causal convs (left padding only) -> 1x1 out = f_causal."""

    def __init__(self, cfg: VQPAEConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.inp = nn.Conv1d(cfg.n_in, cfg.hidden, 1)
        self.convs = nn.ModuleList(
            nn.Conv1d(cfg.hidden, cfg.hidden, cfg.kernel, dilation=d) for d in cfg.dilations
        )
        self.out = nn.Conv1d(cfg.hidden, cfg.latent, 1)

    def forward(self, mel: torch.Tensor) -> torch.Tensor:
        h = self.inp(mel)
        for conv, d in zip(self.convs, self.cfg.dilations):
            pad = (self.cfg.kernel - 1) * d
            h = h + F.gelu(conv(F.pad(h, (pad, 0))))
        return self.out(h)


class ResidualVQ(nn.Module):
    """Residual VQ with EMA codebooks, straight-through gradients and dead-code restarts."""

    def __init__(self, cfg: VQPAEConfig) -> None:
        super().__init__()
        self.cfg = cfg
        g = torch.Generator().manual_seed(1234)
        embed = torch.randn(cfg.n_codebooks, cfg.codebook_size, cfg.vq_dim, generator=g) * 0.5
        self.register_buffer("embed", embed)
        self.register_buffer("cluster_size", torch.ones(cfg.n_codebooks, cfg.codebook_size))
        self.register_buffer("embed_sum", embed.clone())
        # 0 until the first training batch replaces the random codebooks with data vectors
        # (k-means++-free "data init": random codes far from the data would all go dead).
        self.register_buffer("initialised", torch.zeros(()))

    def quantize(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(M, vq_dim) -> (sum of codewords (M, vq_dim), indices (M, n_codebooks)); no grad."""
        r = z
        total = torch.zeros_like(z)
        idx_all = []
        for q in range(self.cfg.n_codebooks):
            e = self.embed[q]
            d = (r.square().sum(-1, keepdim=True) - 2.0 * r @ e.T + e.square().sum(-1)[None, :])
            idx = d.argmin(-1)
            code = e[idx]
            total = total + code
            r = r - code
            idx_all.append(idx)
        return total, torch.stack(idx_all, -1)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """Training/eval forward on (M, vq_dim): (straight-through quantised, commit loss, stats)."""
        if self.training and not bool(self.initialised):
            self._data_init(z.detach())
        with torch.no_grad():
            total, idx = self.quantize(z.detach())
        commit = F.mse_loss(z, total)
        stats: dict[str, Any] = {}
        if self.training:
            self._ema_update(z.detach(), idx)
        with torch.no_grad():
            for q in range(self.cfg.n_codebooks):
                p = torch.bincount(idx[:, q], minlength=self.cfg.codebook_size).float()
                p = p / p.sum()
                stats[f"perplexity_{q}"] = float(torch.exp(-(p * torch.log(p + 1e-10)).sum()))
        return z + (total - z).detach(), commit, stats

    @torch.no_grad()
    def _data_init(self, z: torch.Tensor) -> None:
        r = z
        for q in range(self.cfg.n_codebooks):
            pick = r[torch.randint(0, r.shape[0], (self.cfg.codebook_size,), device=r.device)]
            pick = pick + 1e-3 * torch.randn_like(pick) * (r.std() + 1e-6)
            self.embed[q].copy_(pick)
            self.embed_sum[q].copy_(pick)
            self.cluster_size[q].fill_(1.0)
            d = r.square().sum(-1, keepdim=True) - 2.0 * r @ pick.T + pick.square().sum(-1)[None, :]
            r = r - pick[d.argmin(-1)]
        self.initialised.fill_(1.0)

    @torch.no_grad()
    def _ema_update(self, z: torch.Tensor, idx: torch.Tensor) -> None:
        decay = self.cfg.ema_decay
        r = z
        for q in range(self.cfg.n_codebooks):
            onehot = F.one_hot(idx[:, q], self.cfg.codebook_size).type(z.dtype)  # (M, S)
            self.cluster_size[q].mul_(decay).add_(onehot.sum(0), alpha=1 - decay)
            self.embed_sum[q].mul_(decay).add_(onehot.T @ r, alpha=1 - decay)
            n = self.cluster_size[q].sum()
            size = (self.cluster_size[q] + 1e-5) / (n + self.cfg.codebook_size * 1e-5) * n
            self.embed[q].copy_(self.embed_sum[q] / size[:, None])
            # Dead codes (no vector assigned for a long while) restart on random residuals of
            # this batch, so the codebook keeps covering where the data actually is.
            dead = self.cluster_size[q] < self.cfg.dead_usage
            nd = int(dead.sum())
            if nd:
                pick = r[torch.randint(0, r.shape[0], (nd,), device=r.device)]
                self.embed[q][dead] = pick
                self.embed_sum[q][dead] = pick
                self.cluster_size[q][dead] = 1.0
            r = r - self.embed[q][idx[:, q]]


def _freq_grid(cfg: VQPAEConfig) -> tuple[np.ndarray, np.ndarray]:
    """Non-DC bin frequencies (Hz) of the F spectrum inside the band, and the band mask."""
    n_fft = cfg.pae_fft or cfg.pae_window
    if n_fft < cfg.pae_window:
        raise ValueError(f"pae_fft={n_fft} is shorter than pae_window={cfg.pae_window}")
    f = np.fft.rfftfreq(n_fft, d=1.0 / FPS)[1:]
    band = np.ones(len(f), dtype=bool)
    if cfg.pae_fmin > 0:
        band &= f >= cfg.pae_fmin
    if cfg.pae_fmax > 0:
        band &= f <= cfg.pae_fmax
    if not band.any():
        raise ValueError(f"no FFT bin in the PAE band [{cfg.pae_fmin}, {cfg.pae_fmax}] Hz")
    return f[band], band


def _taper(cfg: VQPAEConfig) -> np.ndarray:
    return np.hanning(cfg.pae_window) if cfg.pae_hann else np.ones(cfg.pae_window)


class PeriodicHead(nn.Module):
    """FFT parameters (A, F, B) and FC phase over a causal window of the K periodic channels."""

    def __init__(self, cfg: VQPAEConfig) -> None:
        super().__init__()
        self.cfg = cfg
        K, N = cfg.pae_channels, cfg.pae_window
        self.proj = nn.Conv1d(cfg.latent, K, 1)  # f_causal -> z (K channels)
        # FC_phase: one small linear map per channel from its window to (sx, sy).
        self.phase_w = nn.Parameter(torch.randn(K, N, 2) / math.sqrt(N))
        self.phase_b = nn.Parameter(torch.zeros(K, 2))
        freqs, band = _freq_grid(cfg)
        self.register_buffer("freqs", torch.from_numpy(freqs).float(), persistent=False)
        self.register_buffer("band", torch.from_numpy(band), persistent=False)
        self.register_buffer("taper", torch.from_numpy(_taper(cfg)).float(), persistent=False)
        s = (torch.arange(N, dtype=torch.float32) - (N - 1)) / FPS  # seconds, 0 at the window end
        self.register_buffer("s", s, persistent=False)

    def params(self, win: torch.Tensor, tempo_hz: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        """(M, K, N) windows -> A, F (Hz), B, phi (cycles), each (M, K). ``tempo_hz`` (M,):
        channel 0's F (``tracker_tempo``) in place of its FFT estimate."""
        N = win.shape[-1]
        spec = torch.fft.rfft(win, dim=-1)
        power = (spec.real.square() + spec.imag.square())[..., 1:]
        total = power.sum(-1)
        amp = 2.0 * torch.sqrt(total + 1e-8) / N
        freq = self.frequency(win)
        if tempo_hz is not None:
            freq = torch.cat([tempo_hz.to(freq.dtype)[:, None], freq[:, 1:]], dim=1)
        offset = spec.real[..., 0] / N
        sxy = torch.einsum("mkn,kno->mko", win, self.phase_w) + self.phase_b
        phi = torch.atan2(sxy[..., 1], sxy[..., 0]) / (2.0 * math.pi)
        return amp, freq, offset, phi

    def frequency(self, win: torch.Tensor) -> torch.Tensor:
        """F (Hz) of (M, K, N) windows: softmax(gamma log P) over the band = P^gamma / sum P^gamma."""
        cfg = self.cfg
        n_fft = cfg.pae_fft or win.shape[-1]
        x = win - win.mean(-1, keepdim=True) if cfg.pae_hann else win
        spec = torch.fft.rfft(x * self.taper.to(win.dtype), n=n_fft, dim=-1)
        p = (spec.real.square() + spec.imag.square())[..., 1:][..., self.band]
        w = torch.softmax(cfg.pae_sharpness * torch.log(p + 1e-12), dim=-1)
        return (w * self.freqs.to(win.dtype)).sum(-1)

    def curves(self, amp: torch.Tensor, freq: torch.Tensor, offset: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
        """f_pae over the window: (M, K, N)."""
        arg = 2.0 * math.pi * (freq[..., None] * self.s - phi[..., None])
        return amp[..., None] * torch.sin(arg) + offset[..., None]

    def features(self, amp: torch.Tensor, freq: torch.Tensor, offset: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
        """(M, K) params -> (M, 4K) per-frame features (layout in the module docstring)."""
        # The phase at s = 0 is -phi; encode it on the circle, scaled by A, so a vanishing
        # periodicity fades out smoothly instead of leaving a meaningless angle.
        ang = -2.0 * math.pi * phi
        fq = torch.log2(freq.clamp_min(1e-3) / 2.0) if self.cfg.pae_log_freq else freq / 4.0
        f = torch.stack([amp * torch.cos(ang), amp * torch.sin(ang), fq, offset], dim=-1)
        return f.flatten(-2)


class Decoder(nn.Module):
    """Training-only: [f_pae curves; f_vq] over the window -> the mel window."""

    def __init__(self, cfg: VQPAEConfig) -> None:
        super().__init__()
        c_in = cfg.pae_channels + cfg.vq_dim
        h = cfg.decoder_hidden
        self.net = nn.Sequential(
            nn.Conv1d(c_in, h, 3, padding=1), nn.GELU(),
            nn.Conv1d(h, h, 3, padding=1), nn.GELU(),
            nn.Conv1d(h, cfg.n_mels, 3, padding=1),
        )

    def forward(self, curves: torch.Tensor, fvq: torch.Tensor) -> torch.Tensor:
        x = torch.cat([curves, fvq[..., None].expand(-1, -1, curves.shape[-1])], dim=1)
        return self.net(x)


class VQPAE(nn.Module):
    """The whole model: front end, encoder, RVQ, periodic head, decoder."""

    def __init__(self, cfg: VQPAEConfig) -> None:
        super().__init__()
        for f in ("tracker_tempo", "tracker_refine"):
            if getattr(cfg, f) and not cfg.tracker_input:
                raise ValueError(f"VQ-PAE config: {f} needs tracker_input (the tracker is read as input channels)")
        self.cfg = cfg
        self.mel = LogMel(cfg.n_fft, cfg.n_mels)
        self.encoder = CausalConvEncoder(cfg)
        self.ffn_vq = nn.Sequential(nn.Linear(cfg.latent, cfg.hidden), nn.GELU(), nn.Linear(cfg.hidden, cfg.vq_dim))
        self.rvq = ResidualVQ(cfg)
        self.pae = PeriodicHead(cfg)
        self.decoder = Decoder(cfg)

    # -- training -------------------------------------------------------------------------
    def loss(self, mel: torch.Tensor, ends: torch.Tensor, beat: tuple[torch.Tensor, ...] | None = None
             ) -> tuple[torch.Tensor, dict]:
        """Autoencoder loss on input crops (B, n_in, L) at window end frames ends (B, S): the
        log-mel (the reconstruction target), then any tracker channels (``inputs``).

        Every end must be >= receptive_frames - 1 so no window sees the crop's zero padding
        (then a crop behaves exactly like the same stretch of a causal stream).
        ``beat``: (bpm, phase in [0, 1), valid) at each end, each (B, S), for the beat anchor
        (``cfg.beat_weight``).
        """
        cfg = self.cfg
        N = cfg.pae_window
        f = self.encoder(mel)  # (B, C, L)
        B, S = ends.shape
        bidx = torch.arange(B, device=mel.device)[:, None].expand(B, S).reshape(-1)
        e = ends.reshape(-1)
        f_t = f[bidx, :, e]  # (M, C)
        fvq, commit, stats = self.rvq(self.ffn_vq(f_t))
        z = self.pae.proj(f)  # (B, K, L)
        offs = torch.arange(N, device=mel.device) - (N - 1)
        win_idx = e[:, None] + offs[None, :]  # (M, N)
        zwin = z[bidx[:, None], :, win_idx].transpose(1, 2)  # (M, K, N)
        target = mel[:, : cfg.n_mels][bidx[:, None], :, win_idx].transpose(1, 2)  # (M, n_mels, N)
        amp, freq, off, phi = self.pae.params(zwin, self._tracker_hz(mel[bidx, :, e]))
        recon = self.decoder(self.pae.curves(amp, freq, off, phi), fvq)
        rec = F.mse_loss(recon, target)
        loss = rec + cfg.commitment * commit
        stats.update({"recon": float(rec.detach()), "commit": float(commit.detach())})
        if beat is not None and cfg.beat_weight > 0:
            bpm, phase, valid = (t.reshape(-1).to(mel.device) for t in beat)
            m = valid.to(freq.dtype)
            if float(m.sum()) > 0:
                hz = (bpm.clamp_min(1.0) / 60.0).to(freq.dtype)
                tempo_err = (torch.log2(freq[:, 0].clamp_min(1e-3)) - torch.log2(hz)).square()
                # the channel's phase now is -phi (see ``features``); the beat's is ``phase``
                phase_err = 1.0 - torch.cos(2.0 * math.pi * (-phi[:, 0] - phase.to(phi.dtype)))
                beat_loss = ((tempo_err + phase_err) * m).sum() / m.sum()
                loss = loss + cfg.beat_weight * beat_loss
                stats.update({"beat": float(beat_loss.detach()),
                              "tempo_log2_err": float(((tempo_err * m).sum() / m.sum()).sqrt().detach())})
        return loss, stats

    def _tracker_hz(self, frames: torch.Tensor) -> torch.Tensor | None:
        """(M, n_in) input frames -> the tracker's tempo in Hz (``tracker_tempo``), else None."""
        if not self.cfg.tracker_tempo:
            return None
        return tracker_tempo_hz(frames[:, self.cfg.n_mels + 2])

    # -- inference ------------------------------------------------------------------------
    @torch.no_grad()
    def encode_mel(self, mel: torch.Tensor, chunk: int = 4096) -> torch.Tensor:
        """(n_in, T) inputs of a stream from its start (``inputs``) -> (T, dim) rows."""
        cfg = self.cfg
        f = self.encoder(mel[None])[0]  # (C, T)
        T = f.shape[-1]
        fvq, _ = self.rvq.quantize(self.ffn_vq(f.T))
        z = self.pae.proj(f[None])[0]  # (K, T)
        # Before the stream start the window holds zeros, exactly as the stream's ring does.
        zp = F.pad(z, (cfg.pae_window - 1, 0))
        out = []
        energy = mel[: cfg.n_mels].mean(0).to(fvq.dtype)
        for t0 in range(0, T, chunk):  # chunks bound the (T, K, N) window tensor
            t1 = min(T, t0 + chunk)
            win = zp[:, t0 : t1 + cfg.pae_window - 1].unfold(-1, cfg.pae_window, 1).transpose(0, 1)
            amp, freq, off, phi = self.pae.params(win, self._tracker_hz(mel[:, t0:t1].T))
            out.append(self.pae.features(amp, freq, off, phi))
        parts = [fvq, torch.cat(out, 0)]
        if cfg.with_energy:
            parts.append(energy[:, None])
        return torch.cat(parts, dim=-1)

    @torch.no_grad()
    def encode_audio(self, audio: np.ndarray) -> np.ndarray:
        a = np.asarray(audio, dtype=np.float32).ravel()
        T = -(-len(a) // HOP)
        p0 = next(self.parameters())
        x = torch.zeros(1, T * HOP, dtype=p0.dtype)
        x[0, : len(a)] = torch.from_numpy(a).to(p0.dtype)
        return self.encode_mel(self.inputs(x[0])).cpu().numpy().astype(np.float32)

    @torch.no_grad()
    def inputs(self, audio: torch.Tensor) -> torch.Tensor:
        """(S,) audio of a stream from its start, S a multiple of HOP -> (n_in, S // HOP): the
        normalised log-mel, then (``tracker_input``) the beat tracker's channels of each frame."""
        p0 = next(self.parameters())
        mel = self.mel(audio[None].to(device=p0.device, dtype=p0.dtype))[0]
        if not self.cfg.tracker_input:
            return mel
        from core.audio.beat_tracker import track_channels

        tr = torch.from_numpy(track_channels(audio.detach().cpu().numpy(), refine=self.cfg.tracker_refine))
        return torch.cat([mel, tr.to(device=mel.device, dtype=mel.dtype)], 0)
