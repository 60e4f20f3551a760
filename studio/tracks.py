"""The track list: the demo tracks of ``assets/demo/tracks.json`` plus the user's uploads.

``tracks.json`` (made by the corpus synthesizer) lists ``{"name", "style", "bpm", "file",
"events"}``; ``file`` is relative to the JSON. While no demo corpus ships, two small built-in
loops (a slow and a fast one) are synthesized in memory so the studio always has music.
"""
from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from studio.audio import SR, load_audio

DEMO_DIR = Path(__file__).resolve().parents[1] / "assets" / "demo"


@dataclass
class Track:
    """One playable track; ``samples`` is decoded on first use."""

    name: str
    style: str = ""
    bpm: float | None = None
    path: Path | None = None
    uploaded: bool = False
    events: list = field(default_factory=list)
    _samples: np.ndarray | None = None

    @property
    def label(self) -> str:
        bits = [self.name]
        if self.style:
            bits.append(self.style)
        if self.bpm:
            bits.append(f"{self.bpm:.0f} bpm")
        return " · ".join(bits) if not self.uploaded else f"{self.name} (yours)"

    def samples(self) -> np.ndarray:
        if self._samples is None:
            if self.path is None:
                raise ValueError(f"track {self.name}: no audio")
            self._samples = load_audio(self.path)
        return self._samples


class TrackList:
    """Thread-safe, ordered, unique labels (uploads are appended)."""

    def __init__(self, tracks: list[Track]) -> None:
        self._lock = threading.Lock()
        self._tracks = list(tracks)

    def labels(self) -> tuple[str, ...]:
        with self._lock:
            return tuple(t.label for t in self._tracks)

    def get(self, label: str) -> Track:
        with self._lock:
            for t in self._tracks:
                if t.label == label:
                    return t
        raise KeyError(label)

    def all(self) -> list[Track]:
        with self._lock:
            return list(self._tracks)

    def add(self, track: Track) -> Track:
        with self._lock:
            labels = {t.label for t in self._tracks}
            base, k = track.name, 2
            while track.label in labels:
                track.name = f"{base} ({k})"
                k += 1
            self._tracks.append(track)
        return track


def demo_tracks(demo_dir: Path = DEMO_DIR) -> list[Track]:
    """The shipped demo tracks, or the two built-in loops when none ship."""
    index = demo_dir / "tracks.json"
    tracks: list[Track] = []
    if index.exists():
        try:
            data = json.loads(index.read_text())
            items = data["tracks"] if isinstance(data, dict) else data
            for it in items:
                p = (index.parent / it["file"]).resolve()
                if p.exists():
                    tracks.append(Track(name=str(it.get("name", p.stem)), style=str(it.get("style", "")),
                                        bpm=float(it["bpm"]) if it.get("bpm") else None, path=p,
                                        events=list(it.get("events", []))))
        except Exception:
            tracks = []
    if not tracks:
        tracks = [
            Track("built-in groove", "funk", 100.0, _samples=synth_loop(100.0, seconds=9.6, seed=1, bright=0.3)),
            Track("built-in rush", "techno", 140.0, _samples=synth_loop(140.0, seconds=6.86, seed=2, bright=1.0)),
        ]
    return tracks


def synth_loop(bpm: float, seconds: float = 8.0, seed: int = 0, bright: float = 0.5) -> np.ndarray:
    """A small drum-and-bass loop (kick on beats, hats on off-beats, a bass line), float32 at SR."""
    rng = np.random.default_rng(seed)
    n = int(seconds * SR)
    t = np.arange(n) / SR
    beat = 60.0 / bpm
    out = np.zeros(n, np.float32)
    k = 0
    while k * beat < seconds:
        s = int(k * beat * SR)
        m = min(n - s, int(0.25 * SR))
        tt = np.arange(m) / SR
        out[s : s + m] += 0.8 * np.sin(2 * np.pi * (50 + 90 * np.exp(-tt * 30)) * tt) * np.exp(-tt * 12)
        h = int((k + 0.5) * beat * SR)
        if h < n:
            mh = min(n - h, int(0.05 * SR))
            out[h : h + mh] += bright * 0.25 * rng.standard_normal(mh) * np.exp(-np.arange(mh) / SR * 80)
        k += 1
    notes = np.array([55.0, 55.0, 65.4, 73.4])
    idx = (t / (2 * beat)).astype(int) % len(notes)
    out += 0.18 * np.sign(np.sin(2 * np.pi * notes[idx] * t)) * (0.5 + 0.5 * np.cos(2 * np.pi * t / beat))
    return (0.6 * out / max(1e-6, np.abs(out).max())).astype(np.float32)
