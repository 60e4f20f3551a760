"""Rhythm probe: how much beat phase and tempo a linear map can read from c_t.

Ridge regression fitted on the corpus's train-split rows predicts (cos 2pi phase,
sin 2pi phase, log2 bpm) per frame; scored on the test split (val if there is no test).
Targets come from each clip's ``beats`` (frame indices at 30 fps): between consecutive
beats b_i <= t < b_{i+1}, phase = (t - b_i)/(b_{i+1} - b_i) and bpm = 1800/(b_{i+1} - b_i);
frames outside the first and last beat are not scored. Where a clip carries its annotated
per-frame ``tempo`` (the synthesizer's ground truth), that is the tempo target instead: beats
sit on whole frames, so single intervals jitter by a frame (+-7 % at 140 bpm) around the
music's tempo, an error no encoder should be asked to reproduce. The same probe runs on any
``MusicEncoder``, so librosa and VQ-PAE are compared on equal terms.

Reported: ``phase_err`` mean circular error in beats (0..0.5; chance 0.25),
``phase_err_deg``, ``tempo_within_4pct`` share of frames after the first 2 s whose bpm is
within 4 %, ``tempo_mae_bpm``, the same two for the linear map fitted with a robust loss
(``_fit_robust``: least squares pays for octave errors by shrinking every prediction towards the
mean tempo), frame counts; and, for encoders with a ``tempo_readout``, the
same share for that readout (not a linear probe: the frequency of the VQ-PAE's beat-anchored,
else strongest, periodic channel, or the librosa stream's tempo channel) and its octave errors.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from core.audio.io import load_audio

from core.timebase import FPS


def beat_targets(beats: np.ndarray, T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(phase in [0,1), bpm, valid) per frame from beat frame indices."""
    b = np.unique(np.asarray(beats, dtype=np.int64))
    phase = np.zeros(T)
    bpm = np.zeros(T)
    valid = np.zeros(T, dtype=bool)
    for b0, b1 in zip(b[:-1], b[1:]):
        lo, hi = max(0, b0), min(T, b1)
        if hi <= lo or b1 <= b0:
            continue
        t = np.arange(lo, hi)
        phase[lo:hi] = (t - b0) / (b1 - b0)
        bpm[lo:hi] = 60.0 * FPS / (b1 - b0)
        valid[lo:hi] = True
    return phase, bpm, valid


def clip_beat_targets(beats: np.ndarray, tempo: np.ndarray | None, T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``beat_targets`` of a corpus clip: where the clip carries its annotated per-frame
    ``tempo`` (the synthesizer's ground truth; 0 in silence), that is the bpm target and silent
    frames are not valid."""
    phase, bpm, valid = beat_targets(beats, T)
    if tempo is not None and np.ndim(tempo) == 1:
        annotated = np.zeros(T)
        n = min(T, len(tempo))
        annotated[:n] = np.asarray(tempo, dtype=np.float64)[:n]
        valid &= annotated > 0
        bpm = np.where(annotated > 0, annotated, bpm)
    return phase, bpm, valid


def _split_rows(encoder: Any, corpus_dir: Path, splits: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    index = json.loads((corpus_dir / "index.json").read_text())
    X, P, BPM, TT = [], [], [], []
    for c in index.get("clips", []):
        if c.get("split") not in splits or not c.get("audio") or not c.get("motion"):
            continue
        npz = corpus_dir / c["motion"]
        if not npz.exists():
            continue
        with np.load(npz, allow_pickle=False) as z:
            if "beats" not in z.files:
                continue
            beats = z["beats"]
            tempo = np.asarray(z["tempo"], dtype=np.float64) if "tempo" in z.files else None
        ap = Path(c["audio"])
        audio = load_audio(ap if ap.is_absolute() else corpus_dir / ap)
        feats = encoder.encode_offline(audio)
        phase, bpm, valid = (clip_beat_targets(beats, tempo, len(feats)) if tempo is not None and len(tempo) >= len(feats)
                             else beat_targets(beats, len(feats)))
        X.append(feats[valid]); P.append(phase[valid]); BPM.append(bpm[valid])
        TT.append(np.arange(len(feats))[valid])
    if not X:
        return None
    return {"x": np.concatenate(X).astype(np.float64), "phase": np.concatenate(P),
            "bpm": np.concatenate(BPM), "t": np.concatenate(TT)}


def _fit_ridge(x: np.ndarray, y: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mu, sd = x.mean(0), x.std(0) + 1e-6  # standardise so one lambda suits every feature scale
    xs = np.hstack([(x - mu) / sd, np.ones((len(x), 1))])
    reg = lam * np.eye(xs.shape[1])
    reg[-1, -1] = 0.0  # do not shrink the bias
    w = np.linalg.solve(xs.T @ xs + reg, xs.T @ y)
    return w, mu, sd


def _fit_robust(x: np.ndarray, y: np.ndarray, lam: float, iters: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear least squares with Tukey's biweight (IRLS from the ridge fit): a tempo feature
    that is right most of the time and an octave off sometimes gets its coefficient of ~1,
    where plain least squares shrinks it towards the mean to pay for the octave outliers."""
    w, mu, sd = _fit_ridge(x, y, lam)
    xs = np.hstack([(x - mu) / sd, np.ones((len(x), 1))])
    reg = lam * np.eye(xs.shape[1])
    reg[-1, -1] = 0.0
    for _ in range(iters):
        r = y - xs @ w
        scale = 1.4826 * np.median(np.abs(r - np.median(r))) + 1e-9
        u = r / (4.685 * scale)
        q = np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
        w_new = np.linalg.solve(xs.T @ (xs * q[:, None]) + reg, xs.T @ (q * y))
        if np.allclose(w_new, w, atol=1e-9):
            break
        w = w_new
    return w, mu, sd


def probe_encoder(encoder: Any, corpus_dir: str | Path, ridge: float = 1.0, skip_seconds: float = 2.0) -> dict:
    """Fit on train rows, score on test rows (val if no test); returns the metrics dict."""
    corpus_dir = Path(corpus_dir)
    if not (corpus_dir / "index.json").exists():
        raise FileNotFoundError(f"{corpus_dir / 'index.json'}: no corpus index")
    train = _split_rows(encoder, corpus_dir, ("train",))
    test = _split_rows(encoder, corpus_dir, ("test",)) or _split_rows(encoder, corpus_dir, ("val",))
    if train is None or test is None:
        raise ValueError(f"{corpus_dir}: the probe needs train and test (or val) clips with audio and beats")
    return score_rows(encoder, train, test, ridge, skip_seconds)


def score_rows(encoder: Any, train: dict[str, np.ndarray], test: dict[str, np.ndarray], ridge: float = 1.0,
               skip_seconds: float = 2.0) -> dict:
    """The probe fitted on ``train`` rows and scored on ``test`` rows (``_split_rows`` dicts; they
    may come from different corpora, e.g. fit on synthesized music, score on recorded songs)."""

    def targets(d: dict) -> np.ndarray:
        ang = 2 * np.pi * d["phase"]
        return np.stack([np.cos(ang), np.sin(ang), np.log2(d["bpm"])], axis=1)

    w, mu, sd = _fit_ridge(train["x"], targets(train), ridge)
    xs = np.hstack([(test["x"] - mu) / sd, np.ones((len(test["x"]), 1))])
    pred = xs @ w
    wr, mur, sdr = _fit_robust(train["x"], targets(train)[:, 2], ridge)
    bpm_robust = 2.0 ** (np.hstack([(test["x"] - mur) / sdr, np.ones((len(test["x"]), 1))]) @ wr)
    ph = (np.arctan2(pred[:, 1], pred[:, 0]) / (2 * np.pi)) % 1.0
    err = np.abs((ph - test["phase"] + 0.5) % 1.0 - 0.5)
    bpm_pred = 2.0 ** pred[:, 2]
    late = test["t"] >= skip_seconds * FPS
    rel = np.abs(bpm_pred / test["bpm"] - 1.0)
    rel_robust = np.abs(bpm_robust / test["bpm"] - 1.0)
    readout = {}
    if callable(getattr(encoder, "tempo_readout", None)) and late.any():
        # Not a linear probe: the encoder's own tempo readout (what the studio plots).
        ratio = encoder.tempo_readout(test["x"])[late] / test["bpm"][late]
        octaves = np.log2(np.maximum(ratio, 1e-6))
        readout = {"readout_tempo_within_4pct": float((np.abs(ratio - 1.0) < 0.04).mean()),
                   # within 4 % of half or double the tempo
                   "readout_tempo_octave_errors": float(((np.abs(octaves - np.round(octaves)) < 0.057)
                                                         & (np.round(octaves) != 0)).mean())}
    return {
        "encoder": getattr(encoder, "name", type(encoder).__name__),
        "dim": int(train["x"].shape[1]),
        "phase_err": float(err.mean()),
        "phase_err_deg": float(err.mean() * 360.0),
        "phase_within_0.1": float((err < 0.1).mean()),
        "tempo_within_4pct": float((rel[late] < 0.04).mean()) if late.any() else float("nan"),
        "tempo_mae_bpm": float(np.abs(bpm_pred - test["bpm"])[late].mean()) if late.any() else float("nan"),
        # The same linear map fitted with a robust loss (Tukey biweight) instead of squares.
        "tempo_within_4pct_robust": float((rel_robust[late] < 0.04).mean()) if late.any() else float("nan"),
        "tempo_median_err_pct_robust": float(100 * np.median(rel_robust[late])) if late.any() else float("nan"),
        **readout,
        "n_train_frames": int(len(train["x"])),
        "n_test_frames": int(len(test["x"])),
        "chance_phase_err": 0.25,
    }


def compare_encoders(corpus_dir: str | Path, checkpoint_dir: str | Path | None = None,
                     kinds: tuple[str, ...] = ("librosa", "vqpae")) -> dict[str, dict]:
    """The same probe on several encoders; VQ-PAE without a checkpoint is random-init (seed 0)."""
    from core.audio.encoder import make_encoder

    out = {}
    for k in kinds:
        enc = make_encoder(k, checkpoint_dir if k == "vqpae" else None)
        out[k] = probe_encoder(enc, corpus_dir)
        out[k]["checkpoint"] = str(checkpoint_dir) if (k == "vqpae" and checkpoint_dir) else None
    return out
