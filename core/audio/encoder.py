"""``MusicEncoder``: what the engine needs from a music encoder, and a factory for both kinds.

An encoder turns audio at SR into rows c_t at 30 Hz, row t using audio up to (t+1)*HOP
only. ``encode_offline`` does a whole signal; ``stream()`` gives a per-tick object whose
``step(HOP new samples)`` returns the same row t (librosa: bit for bit; VQ-PAE: to float32
rounding, <= 1e-5). ``window_samples`` on a stream is the spectral window it keeps; the
state reaches further back (see each encoder's receptive field).
"""
from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class EncoderStream(Protocol):
    dim: int
    window_samples: int

    def step(self, new_samples: np.ndarray) -> np.ndarray:
        """HOP new samples (the hop of frame t) -> row t, float32 (dim,)."""
        ...

    def push(self, samples: np.ndarray) -> np.ndarray:
        """k*HOP samples -> (k, dim) rows."""
        ...

    def readout(self) -> dict:
        """Latest {"bpm", "phase" in [0,1), "energy", ...} for the studio plot."""
        ...

    def reset(self) -> None: ...


@runtime_checkable
class MusicEncoder(Protocol):
    name: str
    dim: int

    def encode_offline(self, audio: np.ndarray) -> np.ndarray:
        """Mono float32 at SR -> (ceil(len/HOP), dim) float32."""
        ...

    def stream(self) -> EncoderStream: ...

    def config(self) -> dict: ...


def make_encoder(kind: str = "vqpae", checkpoint_dir: str | Path | None = None, seed: int = 0) -> MusicEncoder:
    """``"librosa"`` (hand-crafted baseline) or ``"vqpae"``.

    For ``vqpae`` a ``checkpoint_dir`` holding ``music.safetensors`` + ``music.json`` is
    loaded (validated against its config); without one the model is randomly initialised
    from ``seed`` (useful for tests and causality checks, not for dancing).
    """
    kind = kind.lower()
    if kind == "librosa":
        from core.audio.librosa_features import LibrosaEncoder

        return LibrosaEncoder()
    if kind == "vqpae":
        from core.audio.vqpae_encoder import VQPAEEncoder

        return VQPAEEncoder(seed=seed, checkpoint_dir=checkpoint_dir)
    raise ValueError(f"unknown music encoder {kind!r} (expected 'vqpae' or 'librosa')")
