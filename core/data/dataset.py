"""Training data: clips of a corpus directory (its index.json as ``core.data.index`` reads it).

- ``load_corpus(data_dir, splits)`` -> list of ``Clip`` (272-D features, audio path).
- ``FrameCrops``: random crops of normalized 272-D features (VAE training).
- ``LatentCrops``: per clip normalized VAE latents + per-frame music features c_t, random
  crops of ``max_tokens`` (diffusion-forcing and AR training).
- ``music_features(...)``: c_t for every clip, computed ONCE with the music encoder's
  ``encode_offline`` on the clip audio and cached to ``<cache_dir>/<encoder>-<hash>/<clip>.npy``
  where the hash covers the encoder checkpoint files (a retrained encoder never hits a stale cache).

Crops are drawn with an explicit ``torch.Generator``: a clip with probability proportional to
its number of crop positions, then a uniform start. Sharding under DDP is done by giving each
rank its own generator stream.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from core.audio.io import HOP, SR
from core.motion.io import load_motion


@dataclass
class Clip:
    id: str
    split: str
    features: np.ndarray  # (T, 272) unnormalized
    audio: Path | None  # absolute path or None
    style: str = ""
    silence: np.ndarray | None = None  # (K, 2) [start, end) frames of silent music, if annotated
    source: str = "synth"  # the index's ``source``: "recorded" for imported songs (data import-music)

    def transitions(self) -> np.ndarray:
        """Frames where the music stops or starts again (silence starts and ends)."""
        if self.silence is None or len(self.silence) == 0:
            return np.zeros(0, dtype=np.int64)
        s = np.asarray(self.silence, dtype=np.int64).reshape(-1, 2)
        ev = np.concatenate([s[:, 0], s[:, 1]])
        return np.unique(ev[(ev > 0) & (ev < len(self.features))])


def load_corpus(data_dir: str | Path, splits: Sequence[str] | None = ("train",)) -> list[Clip]:
    """Read ``index.json`` and the motion files of the clips whose split is in ``splits``
    (None = all). Raises FileNotFoundError / ValueError with a clear message."""
    from core.data.index import corpus_clips, read_index

    data_dir = Path(data_dir)
    if not read_index(data_dir)["clips"]:
        raise ValueError(f"{data_dir}: index.json lists no clips")
    clips = []
    for c in corpus_clips(data_dir, None if splits is None else list(splits), require_audio=False):
        m = load_motion(c.motion)
        clips.append(Clip(c.id, c.split, np.asarray(m.features, np.float32), c.audio, c.style,
                          None if m.silence is None else np.asarray(m.silence, dtype=np.int64).reshape(-1, 2),
                          str(c.entry.get("source") or "synth")))
    return clips


def share_weights(groups: Sequence[str], n: torch.Tensor, shares: dict[str, float]) -> torch.Tensor:
    """Per-clip sampling weights from crop positions ``n``, rescaled so that the clips of each
    group named in ``shares`` draw that share of the crops (the other groups split the rest in
    proportion to their positions). A share for a group with no clip is an error."""
    groups = list(groups)
    w = n.to(torch.float64) / n.sum()
    named = {g: float(v) for g, v in shares.items()}
    if any(not 0.0 <= v <= 1.0 for v in named.values()) or sum(named.values()) > 1.0 + 1e-9:
        raise ValueError(f"crop shares must lie in [0, 1] and sum to at most 1, got {named}")
    missing = [g for g in named if g not in groups]
    if missing:
        raise ValueError(f"crop share for {missing}: no training clip has that source (sources: {sorted(set(groups))})")
    out = torch.zeros_like(w)
    rest = [i for i, g in enumerate(groups) if g not in named]
    for g, v in named.items():
        idx = [i for i, gg in enumerate(groups) if gg == g]
        out[idx] = w[idx] / w[idx].sum() * v
    if rest:
        out[rest] = w[rest] / w[rest].sum() * max(0.0, 1.0 - sum(named.values()))
    return out / out.sum()


class _Crops:
    """Random fixed-length crops from a list of per-clip (T_i, ...) arrays sharing T per clip.
    Clips are drawn in proportion to their crop positions, or, with ``groups`` (one name per
    clip) and ``shares``, so that each named group draws its share (``share_weights``)."""

    def __init__(self, arrays: list[list[np.ndarray]], length: int, what: str,
                 groups: Sequence[str] | None = None, shares: dict[str, float] | None = None):
        ok = [a[0].shape[0] >= length for a in arrays]
        keep = [a for a, k in zip(arrays, ok) if k]
        if not keep:
            longest = max((a[0].shape[0] for a in arrays), default=0)
            raise ValueError(f"no clip is long enough for crops of {length} frames ({what}; longest has {longest})")
        self.length = length
        self.arrays = [[torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)) for x in a] for a in keep]
        n = torch.tensor([a[0].shape[0] - length + 1 for a in keep], dtype=torch.float64)
        self.weights = n / n.sum()
        if shares:
            if groups is None or len(groups) != len(arrays):
                raise ValueError("crop shares need one group name per clip")
            self.weights = share_weights([g for g, k in zip(groups, ok) if k], n, shares)
        self.n_positions = n.long()

    def sample(self, batch: int, generator: torch.Generator | None = None) -> list[torch.Tensor]:
        ci = torch.multinomial(self.weights, batch, replacement=True, generator=generator)
        u = torch.rand(batch, generator=generator, dtype=torch.float64)
        out: list[list[torch.Tensor]] = [[] for _ in self.arrays[0]]
        for i, uu in zip(ci.tolist(), u.tolist()):
            s = min(int(uu * int(self.n_positions[i])), int(self.n_positions[i]) - 1)
            for j, x in enumerate(self.arrays[i]):
                out[j].append(x[s : s + self.length])
        return [torch.stack(o) for o in out]


class FrameCrops(_Crops):
    """Crops (B, L, 272) of normalized features: ``FrameCrops(clips, normalizer, L).sample(B, g)``."""

    def __init__(self, clips: list[Clip], normalizer, length: int):
        super().__init__([[normalizer.normalize(c.features)] for c in clips], length, "VAE frames")

    def sample(self, batch, generator=None) -> torch.Tensor:  # type: ignore[override]
        return super().sample(batch, generator)[0]


class LatentCrops(_Crops):
    """Crops ``(z (B, N, Dz), c (B, N, Dc))`` of normalized latents and raw music features.

    With ``events`` (per clip, frames where the music stops or restarts) and ``p_event`` > 0,
    that share of the rows is a crop whose newest token lies within ``event_span`` frames after
    an event: the moments the model must react to music are rare in a corpus (a second or two
    of silence per half minute), and without this the history alone predicts the window well
    enough that the model keeps dancing into silence."""

    def __init__(self, latents: list[np.ndarray], music: list[np.ndarray], length: int,
                 events: list[np.ndarray] | None = None, p_event: float = 0.0, event_span: int = 45,
                 groups: Sequence[str] | None = None, shares: dict[str, float] | None = None):
        pairs, evs = [], []
        for i, (z, c) in enumerate(zip(latents, music)):
            T = min(len(z), len(c))
            pairs.append([z[:T], c[:T]])
            if T >= length:  # the clips _Crops keeps
                e = np.zeros(0, np.int64) if events is None else np.asarray(events[i], np.int64)
                evs.append(e[(e >= 0) & (e < T)])
        super().__init__(pairs, length, "latents", groups, shares)
        self.p_event, self.event_span = float(p_event), int(event_span)
        self.events = [(ci, int(e)) for ci, es in enumerate(evs) for e in es]

    def sample(self, batch, generator=None) -> tuple[torch.Tensor, ...]:  # type: ignore[override]
        out = super().sample(batch, generator)
        if self.p_event > 0 and self.events:
            pick = torch.rand(batch, generator=generator) < self.p_event
            which = torch.randint(len(self.events), (batch,), generator=generator)
            after = torch.randint(self.event_span, (batch,), generator=generator)
            for b in torch.nonzero(pick).flatten().tolist():
                ci, e = self.events[int(which[b])]
                start = min(max(e + int(after[b]) - self.length + 1, 0), int(self.n_positions[ci]) - 1)
                for o, a in zip(out, self.arrays[ci]):
                    o[b] = a[start : start + self.length]
        return tuple(out)


def load_audio(path: Path | None, n_frames: int) -> np.ndarray:
    """Mono float32 at 22050 Hz; a missing audio file is silence of the clip's length."""
    if path is None:
        return np.zeros(n_frames * HOP, np.float32)
    import soundfile as sf

    if not Path(path).exists():
        raise FileNotFoundError(f"{path}: audio file of a clip is missing")
    a, sr = sf.read(str(path), dtype="float32", always_2d=True)
    a = a.mean(1)
    if sr != SR:
        import librosa

        a = librosa.resample(a, orig_sr=sr, target_sr=SR).astype(np.float32)
    return a


def checkpoint_hash(checkpoint_dir: str | Path | None, kind: str) -> str:
    """Short hash of the music encoder kind + its checkpoint files (music.safetensors/json)."""
    h = hashlib.sha1(kind.encode())
    if checkpoint_dir is not None:
        for name in ("music.json", "music.safetensors"):
            p = Path(checkpoint_dir) / name
            if p.exists():
                h.update(p.read_bytes())
    return h.hexdigest()[:12]


def music_features(clips: list[Clip], encode_offline: Callable[[np.ndarray], np.ndarray], kind: str,
                   checkpoint_dir: str | Path | None, cache_dir: str | Path | None) -> list[np.ndarray]:
    """Per clip (T_i, Dc) float32 music features, computed once and cached as .npy."""
    sub = Path(cache_dir) / f"{kind}-{checkpoint_hash(checkpoint_dir, kind)}" if cache_dir is not None else None
    if sub is not None:
        sub.mkdir(parents=True, exist_ok=True)
    out = []
    for c in clips:
        tag = ""
        if c.audio is not None and Path(c.audio).exists():
            st = Path(c.audio).stat()
            tag = hashlib.sha1(f"{c.audio}:{st.st_size}:{st.st_mtime_ns}".encode()).hexdigest()[:8]
        f = sub / f"{c.id}-{tag or 'silence'}.npy" if sub is not None else None
        if f is not None and f.exists():
            out.append(np.load(f))
            continue
        feats = np.asarray(encode_offline(load_audio(c.audio, len(c.features))), np.float32)
        if feats.ndim != 2:
            raise ValueError(f"music encoder '{kind}' returned shape {feats.shape} for clip {c.id}, expected (T, D)")
        if f is not None:
            np.save(f, feats)
        out.append(feats)
    return out


@torch.no_grad()
def encode_latents(vae, clips: list[Clip], normalizer, device="cpu") -> list[np.ndarray]:
    """VAE mu for every clip (unnormalized latents), (T_i, Dz) float32."""
    vae.eval()
    out = []
    for c in clips:
        m = torch.from_numpy(normalizer.normalize(c.features).astype(np.float32))[None].to(device)
        mu, _ = vae.encode(m)
        out.append(mu[0].cpu().numpy())
    return out
