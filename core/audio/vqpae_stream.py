"""The VQ-PAE's live tick in NumPy: one row c_t from HOP new samples.

Why a twin of the torch module: at these sizes (vectors of 64) PyTorch's per-op dispatch
(~5-10 us x ~60 ops) costs more than the arithmetic; NumPy's ~1 us per op keeps a tick well
under its 2 ms budget, which is what lets the whole stream run in real time on a small CPU.
It computes what ``VQPAE.encode_mel`` computes (a test holds the two equal on the shipped
weights), with every layer's inputs cached instead of recomputed over the receptive field.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from scipy.special import erf as _erf

from core.audio.beat_tracker import BeatTracker, channels
from core.audio.io import HOP
from core.audio.vqpae import VQPAE, _freq_grid, _taper, tracker_tempo_hz


class VQPAEStream:
    """Per-tick VQ-PAE: ``step(HOP new samples) -> (dim,)``; conv inputs cached per layer.

    Each dilated conv keeps the last (k-1)*d+1 inputs it needs, so a tick costs one mel
    frame plus one output column per layer, not a recomputation of the receptive field.
    The tick runs in NumPy on float64 copies of the weights (the module docstring says
    why). Inference is float64 on both paths (``VQPAEEncoder`` keeps a float64 copy for ``encode_offline``)
    because the phase is an atan2 of two small numbers early in a stream: in float32 the
    two paths' rounding differs by up to ~1e-4 there; in float64 rows agree to ~1e-12 and
    then round to the same float32 (tested <= 1e-5, typically exact).
    """

    def __init__(self, model: VQPAE) -> None:
        self.model = model.eval()
        self.cfg = cfg = model.cfg
        self.dim = cfg.dim
        self.window_samples = cfg.n_fft + (cfg.receptive_frames - 1) * HOP

        def npy(t: torch.Tensor) -> np.ndarray:
            return t.detach().cpu().numpy().astype(np.float64).copy()

        enc = model.encoder
        self._win = npy(model.mel.window)
        self._fb = npy(model.mel.fb)
        self._w_in, self._b_in = npy(enc.inp.weight[:, :, 0]), npy(enc.inp.bias)
        # A one-column dilated conv is a matmul with the taps' inputs stacked: W as (out, k*in).
        self._convs = [(npy(c.weight.permute(0, 2, 1).reshape(c.out_channels, -1)), npy(c.bias), d)
                       for c, d in zip(enc.convs, cfg.dilations)]
        self._w_out, self._b_out = npy(enc.out.weight[:, :, 0]), npy(enc.out.bias)
        self._ffn = [(npy(model.ffn_vq[0].weight), npy(model.ffn_vq[0].bias)),
                     (npy(model.ffn_vq[2].weight), npy(model.ffn_vq[2].bias))]
        self._codes = npy(model.rvq.embed)
        self._code_sq = (self._codes ** 2).sum(-1)
        self._w_z, self._b_z = npy(model.pae.proj.weight[:, :, 0]), npy(model.pae.proj.bias)
        self._phase_w, self._phase_b = npy(model.pae.phase_w), npy(model.pae.phase_b)
        self._freqs, band = _freq_grid(cfg)
        # F's spectrum is needed on the band's bins only: a DFT restricted to them, with the
        # taper folded in, is one (K, N) @ (N, 2 nb) product instead of a zero-padded rFFT.
        n_fft = cfg.pae_fft or cfg.pae_window
        j = np.arange(1, n_fft // 2 + 1)[band]
        ang = 2.0 * math.pi * np.outer(np.arange(cfg.pae_window), j) / n_fft
        self._band_dft = np.concatenate([np.cos(ang), np.sin(ang)], 1) * _taper(cfg)[:, None]
        self._band_dft_sum = self._band_dft.sum(0)
        self._nyq_sign = (-1.0) ** np.arange(cfg.pae_window)  # DFT bin N/2 of the window
        self._row = np.empty(cfg.dim, dtype=np.float64)
        self._tracker = BeatTracker(lag=0, refine=cfg.tracker_refine) if cfg.tracker_input else None
        self.reset()

    def reset(self) -> None:
        cfg = self.cfg
        self._audio = np.zeros(cfg.n_fft, dtype=np.float64)
        self._caches = [np.zeros(((cfg.kernel - 1) * d + 1, cfg.hidden)) for d in cfg.dilations]
        self._zwin = np.zeros((cfg.pae_channels, cfg.pae_window))
        self.frame = -1
        self._readout: dict[str, Any] = {"bpm": 0.0, "phase": 0.0, "energy": 0.0, "codes": []}
        if self._tracker is not None:
            self._tracker.reset()

    def new_song(self) -> None:
        """The next frame starts a new song (the engine's switch notice): the encoder's beat
        tracker (``tracker_input``) forgets the old song's tempo, as the engine's does."""
        if self._tracker is not None:
            self._tracker.new_song()

    def step(self, new_samples: np.ndarray) -> np.ndarray:
        """Advance one frame with its HOP new samples; returns row t as float32 (dim,)."""
        x = np.asarray(new_samples, dtype=np.float32).ravel()
        if x.size != HOP:
            raise ValueError(f"step needs exactly HOP={HOP} new samples, got {x.size}")
        self.frame += 1
        cfg = self.cfg
        a = self._audio
        a[:-HOP] = a[HOP:]
        a[-HOP:] = x
        spec = np.fft.rfft(a * self._win)
        power = spec.real ** 2 + spec.imag ** 2
        mel = (np.log10(self._fb @ power + 1e-5) + 2.0) / 2.0
        if self._tracker is None:
            h = self._w_in @ mel + self._b_in
        else:
            ch = channels(self._tracker.step(x))
            h = self._w_in @ np.concatenate([mel, ch]) + self._b_in
        for cache, (w, b, d) in zip(self._caches, self._convs):
            cache[:-1] = cache[1:]
            cache[-1] = h
            h = h + _gelu(w @ cache[::d].ravel() + b)
        f = self._w_out @ h + self._b_out
        (w1, b1), (w2, b2) = self._ffn
        r = w2 @ _gelu(w1 @ f + b1) + b2
        total = np.zeros_like(r)
        idx = []
        for e, e2 in zip(self._codes, self._code_sq):
            i = int(np.argmin(e2 - 2.0 * (e @ r)))  # ||r||^2 is common to all codes
            total = total + e[i]
            r = r - e[i]
            idx.append(i)
        z = self._w_z @ f + self._b_z
        zw = self._zwin
        zw[:, :-1] = zw[:, 1:]
        zw[:, -1] = z
        N = cfg.pae_window
        # A and B from Parseval instead of an rFFT: sum over bins 1..N/2 of |Z_j|^2 is
        # (N sum z^2 - Z_0^2 + Z_{N/2}^2) / 2 for a real window of even length N.
        s0 = zw.sum(-1)
        tot = 0.5 * (N * (zw * zw).sum(-1) - s0 * s0 + (zw @ self._nyq_sign) ** 2)
        amp = 2.0 * np.sqrt(np.maximum(tot, 0.0) + 1e-8) / N
        off = s0 / N
        freq = self._frequency(zw, off)
        if cfg.tracker_tempo:
            freq[0] = tracker_tempo_hz(ch[2])
        sxy = np.matmul(zw[:, None, :], self._phase_w)[:, 0] + self._phase_b
        phi = np.arctan2(sxy[:, 1], sxy[:, 0]) / (2.0 * math.pi)
        ang = -2.0 * math.pi * phi
        fq = np.log2(np.maximum(freq, 1e-3) / 2.0) if cfg.pae_log_freq else freq / 4.0
        row, v, K = self._row, cfg.vq_dim, cfg.pae_channels
        row[:v] = total
        pae = row[v: v + 4 * K]
        pae[0::4], pae[1::4], pae[2::4], pae[3::4] = amp * np.cos(ang), amp * np.sin(ang), fq, off
        energy = float(mel.sum()) / mel.size
        if cfg.with_energy:
            row[v + 4 * K] = energy
        k = 0 if cfg.beat_weight > 0 else int(np.argmax(amp))
        # Readout: the beat-anchored channel (else the strongest) -- its F as the tempo, its phase
        # as the beat.
        self._readout = {"bpm": float(freq[k]) * 60.0, "phase": float((-phi[k]) % 1.0),
                         "energy": energy, "codes": idx}
        return row.astype(np.float32)

    def _frequency(self, zw: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """``PeriodicHead.frequency`` in numpy: the same band power P, then softmax(gamma log P).
        ``mean``: each channel's window mean (removed first with the Hann taper, as there)."""
        cfg = self.cfg
        cs = zw @ self._band_dft
        if cfg.pae_hann:  # (z - m) @ D = z @ D - m * colsum(D)
            cs -= mean[:, None] * self._band_dft_sum
        nb = len(self._freqs)
        p = cs[:, :nb] ** 2 + cs[:, nb:] ** 2
        a = cfg.pae_sharpness * np.log(p + 1e-12)
        w = np.exp(a - a.max(-1, keepdims=True))
        return (w @ self._freqs) / w.sum(-1)

    def push(self, samples: np.ndarray) -> np.ndarray:
        samples = np.asarray(samples, dtype=np.float32).ravel()
        if len(samples) % HOP:
            raise ValueError(f"push needs a multiple of HOP={HOP} samples, got {len(samples)}")
        rows = [self.step(samples[i : i + HOP]) for i in range(0, len(samples), HOP)]
        return np.stack(rows) if rows else np.zeros((0, self.dim), np.float32)

    def readout(self) -> dict:
        """Latest bpm / beat phase (the beat-anchored, else the strongest periodic channel), mean
        log-mel energy, codes."""
        return dict(self._readout)


def _gelu(x: np.ndarray) -> np.ndarray:
    # Exact (erf) GELU, as torch.nn.functional.gelu's default.
    return x * 0.5 * (1.0 + _erf(x * (1.0 / math.sqrt(2.0))))
