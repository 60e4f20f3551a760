"""Mean/std normalization of 272-D features, stored beside the model that uses it."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file, save_file


@dataclass(frozen=True)
class Normalizer:
    mean: np.ndarray  # (D,)
    std: np.ndarray  # (D,)

    @classmethod
    def fit(cls, features: np.ndarray, eps: float = 1e-2) -> "Normalizer":
        """Fit on (N, D) frames. Tiny stds are floored at ``eps`` times the median std so
        constant channels (e.g. the frame-0 identity) do not blow up."""
        f = np.asarray(features, dtype=np.float64)
        mean = f.mean(0)
        std = f.std(0)
        std = np.maximum(std, eps * max(float(np.median(std)), 1e-6))
        return cls(mean.astype(np.float32), std.astype(np.float32))

    def normalize(self, x):
        return (x - self.mean) / self.std

    def denormalize(self, x):
        return x * self.std + self.mean

    def save(self, path: str | Path) -> None:
        save_file({"mean": self.mean, "std": self.std}, str(path))

    @classmethod
    def load(cls, path: str | Path) -> "Normalizer":
        d = load_file(str(path))
        return cls(d["mean"], d["std"])
