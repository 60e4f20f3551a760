"""The paper's hand-crafted baseline music features, computed strictly causally at 30 Hz.

Row t uses audio up to (t+1)*HOP only. One per-frame code path (``LibrosaStream.step``)
computes every row; ``encode_offline`` just runs it over the file, so offline and streaming
rows are identical bit for bit by construction, and causality follows from the stream
never seeing the future.

Per frame: the last ``N_FFT`` samples (zeros before the start, i.e. the signal is
left-padded as ``center=False`` on padded audio would be) -> Hann -> power spectrum ->
librosa's mel and chroma filterbanks -> log-mel (dB, fixed reference: a ``ref=np.max``
would look at the whole file) -> MFCC (DCT-II), onset strength (positive log-mel flux, as
``librosa.onset.onset_strength``), a causal peak flag, and a running tempo/phase estimate
from the past onset envelope (autocorrelation with a comb over 4 beat multiples and
librosa's log-normal tempo prior; phase from aligning a beat comb with the recent onsets,
low bands weighted up so kicks rather than off-beat hats define "on the beat").

Layout of a row (``DIM = 38``; scalings bring values to roughly unit range):

    0       onset strength / 10
    1       energy: (RMS dBFS + 60) / 60
    2       onset peak flag (0/1)
    3:23    MFCC 0..19 / 100
    23:35   chroma (12, max-normalised; zero in silence)
    35      log2(bpm / 120)
    36:38   cos, sin of 2*pi*beat phase (phase 0 = on the beat)
"""
from __future__ import annotations

import numpy as np
import librosa
import scipy.fft

from core.audio.io import HOP, SR

N_FFT = 2048
N_MELS = 64
N_MFCC = 20
N_CHROMA = 12
DIM = 3 + N_MFCC + N_CHROMA + 3
from core.timebase import FPS
HISTORY = 8 * FPS  # frames of onset envelope the tempo estimate looks back on
BPM_MIN, BPM_MAX = 60.0, 200.0
_DB_FLOOR = -100.0  # 10*log10(1e-10): what silence maps to

SL_ONSET, SL_ENERGY, SL_PEAK = 0, 1, 2
SL_MFCC = slice(3, 3 + N_MFCC)
SL_CHROMA = slice(3 + N_MFCC, 3 + N_MFCC + N_CHROMA)
SL_TEMPO = 3 + N_MFCC + N_CHROMA
SL_PHASE = slice(SL_TEMPO + 1, SL_TEMPO + 3)


class _Tables:
    """Filterbanks and grids shared by every stream (built once; they are constants)."""

    def __init__(self) -> None:
        self.window = librosa.filters.get_window("hann", N_FFT, fftbins=True).astype(np.float64)
        self.mel = librosa.filters.mel(sr=SR, n_fft=N_FFT, n_mels=N_MELS, fmin=30.0, fmax=SR / 2).astype(np.float64)
        self.chroma = librosa.filters.chroma(sr=SR, n_fft=N_FFT, n_chroma=N_CHROMA).astype(np.float64)
        # Tempo candidates, 1 bpm apart, and their beat periods in frames.
        self.bpms = np.arange(BPM_MIN, BPM_MAX + 0.5, 1.0)
        self.periods = 60.0 * FPS / self.bpms
        self.mult = np.arange(1, 5)[None, :]  # comb over 1..4 beat periods
        # librosa.feature.tempo's prior: log-normal around 120 bpm, one octave wide.
        self.log_prior = -0.5 * ((np.log2(self.bpms) - np.log2(120.0)) / 1.0) ** 2
        # Mel bands centred below 250 Hz: kick/bass, which in most dance music mark the beat.
        centres = librosa.mel_frequencies(n_mels=N_MELS + 2, fmin=30.0, fmax=SR / 2)[1:-1]
        self.n_low = max(1, int((centres < 250.0).sum()))


_TABLES: _Tables | None = None


def _tables() -> _Tables:
    global _TABLES
    if _TABLES is None:
        _TABLES = _Tables()
    return _TABLES


def _interp(x: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Linear interpolation of x at fractional indices (outside: 0)."""
    i = np.floor(pos).astype(np.int64)
    f = pos - i
    ok = (i >= 0) & (i + 1 < len(x))
    i = np.clip(i, 0, len(x) - 2)
    return np.where(ok, x[i] * (1 - f) + x[i + 1] * f, 0.0)


class LibrosaStream:
    """Stateful per-tick feature extractor: ``step(HOP new samples) -> (DIM,)`` float32."""

    dim = DIM
    window_samples = N_FFT  # spectral context; onset history adds HISTORY frames of state

    def __init__(self) -> None:
        self.t = _tables()
        self.reset()

    def reset(self) -> None:
        self._buf = np.zeros(N_FFT, dtype=np.float64)
        self._prev_db = np.full(N_MELS, _DB_FLOOR)
        self._onset = np.zeros(HISTORY)  # ring as a shifting array; newest last
        self._onset_low = np.zeros(HISTORY)
        self._ac_smooth = None
        self._last_peak = -10**9
        self.frame = -1
        self._readout = {"bpm": 120.0, "phase": 0.0, "energy": 0.0, "onset": 0.0, "peak": False}

    def push(self, samples: np.ndarray) -> np.ndarray:
        """Feed any multiple of HOP samples; returns one row per completed frame (k, DIM)."""
        samples = np.asarray(samples, dtype=np.float32).ravel()
        if len(samples) % HOP:
            raise ValueError(f"push needs a multiple of HOP={HOP} samples, got {len(samples)}")
        rows = [self.step(samples[i : i + HOP]) for i in range(0, len(samples), HOP)]
        return np.stack(rows) if rows else np.zeros((0, DIM), np.float32)

    def step(self, new_samples: np.ndarray) -> np.ndarray:
        """Advance one frame with its HOP new samples; returns row t (uses audio < (t+1)*HOP)."""
        x = np.asarray(new_samples, dtype=np.float32).ravel()
        if len(x) != HOP:
            raise ValueError(f"step needs exactly HOP={HOP} new samples, got {len(x)}")
        self.frame += 1
        t = self.t
        self._buf[:-HOP] = self._buf[HOP:]
        self._buf[-HOP:] = x
        frame = self._buf * t.window
        power = np.abs(np.fft.rfft(frame)) ** 2
        db = 10.0 * np.log10(np.maximum(t.mel @ power, 1e-10))
        mfcc = scipy.fft.dct(db, type=2, norm="ortho")[:N_MFCC]
        chroma_raw = t.chroma @ power
        cmax = chroma_raw.max()
        # Silence has no pitch class; max-normalising noise-level energy would invent one.
        chroma = chroma_raw / cmax if cmax > 1e-6 else np.zeros(N_CHROMA)
        flux = np.maximum(0.0, db - self._prev_db)
        onset = float(np.mean(flux))
        onset_low = float(np.mean(flux[: t.n_low]))
        self._prev_db = db
        rms = float(np.sqrt(np.mean(self._buf[-HOP:] ** 2)))
        energy = (20.0 * np.log10(rms + 1e-6) + 60.0) / 60.0

        self._onset[:-1] = self._onset[1:]
        self._onset[-1] = onset
        self._onset_low[:-1] = self._onset_low[1:]
        self._onset_low[-1] = onset_low
        peak = self._peak(onset)
        bpm, phase = self._tempo_phase()

        row = np.empty(DIM, dtype=np.float64)
        row[SL_ONSET] = onset / 10.0
        row[SL_ENERGY] = energy
        row[SL_PEAK] = 1.0 if peak else 0.0
        row[SL_MFCC] = mfcc / 100.0
        row[SL_CHROMA] = chroma
        row[SL_TEMPO] = np.log2(bpm / 120.0)
        row[SL_PHASE] = (np.cos(2 * np.pi * phase), np.sin(2 * np.pi * phase))
        self._readout = {"bpm": float(bpm), "phase": float(phase), "energy": float(energy),
                         "onset": onset, "peak": bool(peak)}
        return row.astype(np.float32)

    def _peak(self, onset: float) -> bool:
        # Causal peak picking: a peak is declared on the frame it happens if it beats the last
        # 3 frames and an adaptive threshold over the last second, with a 4-frame refractory
        # wait. (librosa.util.peak_pick looks ahead; here there is no ahead.)
        recent = self._onset[-FPS - 1 : -1]
        thresh = recent.mean() + 0.5 * recent.std() + 0.5
        is_peak = (onset >= self._onset[-4:-1].max() and onset > thresh
                   and self.frame - self._last_peak >= 4)
        if is_peak:
            self._last_peak = self.frame
        return is_peak

    def _tempo_phase(self) -> tuple[float, float]:
        t = self.t
        o = self._onset - self._onset.mean()
        n = len(o)
        spec = np.fft.rfft(o, 2 * n)
        ac = np.fft.irfft(np.abs(spec) ** 2)[:n]
        ac = ac / (ac[0] + 1e-9)
        # Slow smoothing of the autocorrelation keeps the tempo from flickering between
        # neighbouring candidates frame to frame; it is state, so it is still causal.
        self._ac_smooth = ac if self._ac_smooth is None else 0.9 * self._ac_smooth + 0.1 * ac
        score = _interp(self._ac_smooth, t.periods[:, None] * t.mult).mean(axis=1)
        score = score + 0.1 * t.log_prior
        k = int(np.argmax(score))
        bpm = float(t.bpms[k])
        period = float(t.periods[k])
        # Phase: which offset d (frames since the last beat) puts a beat comb on the onsets.
        d = np.arange(0.0, period, 0.5)
        lags = d[:, None] + period * np.arange(6)[None, :]
        pos = (n - 1) - lags
        w = 0.8 ** np.arange(6)[None, :]  # recent beats count more
        # Align on full-band plus low-band onsets: off-beat hats have large full-band flux
        # and would otherwise pull the phase half a beat off; kicks carry the beat.
        env = self._onset + 2.0 * self._onset_low
        fit = (_interp(env, pos) * w).sum(axis=1)
        since = float(d[int(np.argmax(fit))])
        return bpm, (since / period) % 1.0

    def readout(self) -> dict:
        """Latest tempo (bpm), beat phase in [0,1), energy, onset, peak — for the studio plot."""
        return dict(self._readout)

    def tempo_phase(self) -> tuple[float, float]:
        return self._readout["bpm"], self._readout["phase"]


def encode_offline(audio: np.ndarray) -> np.ndarray:
    """(T, DIM) rows for a whole signal at SR; T = ceil(len/HOP), last partial hop zero-padded."""
    audio = np.asarray(audio, dtype=np.float32).ravel()
    T = -(-len(audio) // HOP)
    padded = np.zeros(T * HOP, dtype=np.float32)
    padded[: len(audio)] = audio
    return LibrosaStream().push(padded)


class LibrosaEncoder:
    """``MusicEncoder`` for the hand-crafted baseline."""

    name = "librosa"
    dim = DIM
    fps = FPS

    def encode_offline(self, audio: np.ndarray) -> np.ndarray:
        return encode_offline(audio)

    def stream(self) -> LibrosaStream:
        return LibrosaStream()

    def tempo_readout(self, rows: np.ndarray) -> np.ndarray:
        """bpm per row from the tempo channel (the stream's running estimate)."""
        return 120.0 * 2.0 ** np.asarray(rows, dtype=np.float64)[:, SL_TEMPO].reshape(len(rows))

    def config(self) -> dict:
        return {"kind": "librosa", "n_fft": N_FFT, "n_mels": N_MELS, "n_mfcc": N_MFCC, "dim": DIM}
