"""Small synthetic rhythm tracks (clicks, kicks, hats, tones) with known beats, for tests.

Stand-in until the corpus synthesizer (``core.data.synth``) lands: ``click_track`` makes
one signal, ``write_click_corpus`` a tiny corpus directory in the corpus layout of CONTRIBUTING.md
(index.json + audio WAVs + per-clip ``.npz``). Those ``.npz`` hold only ``beats``,
``downbeats`` and ``tempo`` (no motion): enough for music training and the rhythm probe.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import soundfile as sf

from core.audio.io import SR

from core.timebase import FPS


def click_track(bpm: float, seconds: float, seed: int = 0, offset: float | None = None,
                level: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(audio float32 at SR, beat times in seconds): kick on beats, hats off-beat, a bass tone."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * SR))
    x = np.zeros(n, dtype=np.float64)
    period = 60.0 / bpm
    t0 = rng.uniform(0.0, period) if offset is None else offset
    beats = np.arange(t0, seconds, period)
    k = np.arange(int(0.12 * SR)) / SR
    kick = np.sin(2 * np.pi * (50 + 100 * np.exp(-k * 30)) * k) * np.exp(-k * 25)
    h = np.arange(int(0.04 * SR)) / SR
    hat = rng.standard_normal(len(h)) * np.exp(-h * 120) * 0.3
    notes = 110.0 * 2 ** (rng.integers(0, 12, size=len(beats) + 1) / 12)
    for i, b in enumerate(beats):
        j = int(b * SR)
        seg = kick[: n - j]
        x[j : j + len(seg)] += seg * (1.0 if i % 4 == 0 else 0.7)
        jh = int((b + period / 2) * SR)
        if jh < n:
            seg = hat[: n - jh]
            x[jh : jh + len(seg)] += seg
        # a held tone per beat gives the chroma/mel something tonal
        e = min(n, j + int(period * SR))
        tt = np.arange(e - j) / SR
        x[j:e] += 0.15 * np.sin(2 * np.pi * notes[i] * tt) * np.exp(-tt * 3)
    x += rng.standard_normal(n) * 0.002
    x = x / max(1e-9, np.abs(x).max()) * level
    return x.astype(np.float32), beats


def write_click_corpus(out_dir: str | Path, n_clips: int = 6, seconds: float = 8.0, seed: int = 0,
                       bpm_range: tuple[float, float] = (80.0, 160.0)) -> Path:
    """A tiny corpus: clips split train/val/test (at least one each when n_clips >= 3)."""
    out = Path(out_dir)
    (out / "audio").mkdir(parents=True, exist_ok=True)
    (out / "motion").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    clips = []
    for i in range(n_clips):
        bpm = float(rng.uniform(*bpm_range))
        audio, beat_t = click_track(bpm, seconds, seed=seed * 1000 + i)
        cid = f"click_{i:03d}"
        sf.write(out / "audio" / f"{cid}.wav", audio, SR, subtype="PCM_16")
        beats = np.round(beat_t * FPS).astype(np.int64)
        T = int(round(seconds * FPS))
        np.savez(out / "motion" / f"{cid}.npz", beats=beats, downbeats=beats[::4],
                 tempo=np.full(T, bpm, np.float32), fps=FPS)
        split = "test" if i % 3 == 2 else ("val" if i % 3 == 1 else "train")
        if n_clips >= 3 and i == n_clips - 1 and not any(c["split"] == "test" for c in clips):
            split = "test"
        clips.append({"id": cid, "motion": f"motion/{cid}.npz", "audio": f"audio/{cid}.wav", "split": split,
                      "style": "click", "seconds": seconds, "licence": "CC0 (generated)", "bpm": bpm})
    index = {"version": 1, "fps": FPS, "sr": SR, "source": "synth", "clips": clips}
    (out / "index.json").write_text(json.dumps(index, indent=2))
    return out
