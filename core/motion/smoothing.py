"""Causal jitter filter for streamed 272-D frames: a One Euro filter (Casiez et al., CHI 2012)
with one cutoff per frame for the whole pose.

The streaming sampler emits each token after a single solver step, so consecutive frames
carry a little independent noise: on a standing body it is most of what moves (measured on
the shipped model in silence: 0.019 m/s mean joint speed raw, 0.009 m/s after a 9-frame
moving average, the corpus's idle standing 0.008 m/s). An exponential smoother whose cutoff
rises with the body's speed removes that jitter where it shows, at rest, and adds almost no
lag while dancing (alpha ~0.7 at 0.2 m/s: half a frame).

One cutoff for all 272 channels, driven by the mean speed of the local joint positions, so a
frame stays a convex combination of poses (per-channel filters would lag some joints more
than others and bend the pose). The 6D rotation channels are re-orthonormalised by the
decoder (Gram-Schmidt), so blending them is safe for the small steps between frames.
"""
from __future__ import annotations

import math

import numpy as np

from core.motion.rep272 import FEATURE_DIM, SL_POS

from core.timebase import FPS


def _alpha(cutoff_hz: float, fps: float) -> float:
    """Smoothing factor of a first-order low-pass at ``cutoff_hz`` sampled at ``fps``."""
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau * fps)


class OneEuroPose:
    """``step(frame) -> filtered frame`` over (272,) denormalised features; ``reset()`` forgets.

    cutoff = ``min_cutoff_hz`` + ``beta`` · speed, speed = mean |Δ local joint position| · fps
    (m/s) itself low-passed at ``d_cutoff_hz``. The defaults keep the corpus's idle sway
    (a few tenths of a hertz) and smooth the sampler's frame-to-frame noise at rest; at a
    dancing speed of 0.2 m/s the cutoff is ~10 Hz.
    """

    def __init__(self, min_cutoff_hz: float = 2.0, beta: float = 40.0, d_cutoff_hz: float = 1.0,
                 fps: float = FPS) -> None:
        if min_cutoff_hz <= 0 or d_cutoff_hz <= 0 or beta < 0 or fps <= 0:
            raise ValueError("OneEuroPose needs min_cutoff_hz > 0, d_cutoff_hz > 0, beta >= 0 and fps > 0")
        self.min_cutoff_hz, self.beta, self.d_cutoff_hz, self.fps = float(min_cutoff_hz), float(beta), float(d_cutoff_hz), float(fps)
        self._a_d = _alpha(self.d_cutoff_hz, self.fps)
        self.reset()

    def config(self) -> dict:
        return {"filter": "one-euro", "min_cutoff_hz": self.min_cutoff_hz, "beta": self.beta,
                "d_cutoff_hz": self.d_cutoff_hz}

    def reset(self) -> None:
        self._y: np.ndarray | None = None
        self._speed = 0.0

    def step(self, frame: np.ndarray) -> np.ndarray:
        x = np.asarray(frame, dtype=np.float64)
        if x.shape != (FEATURE_DIM,):
            raise ValueError(f"OneEuroPose filters ({FEATURE_DIM},) frames, got {x.shape}")
        if self._y is None or not np.isfinite(self._y).all():
            self._y = x.copy()
            return x.copy()
        d = (x[SL_POS] - self._y[SL_POS]).reshape(-1, 3)
        raw = float(np.sqrt((d * d).sum(-1)).mean()) * self.fps
        self._speed += self._a_d * (raw - self._speed)
        a = _alpha(self.min_cutoff_hz + self.beta * self._speed, self.fps)
        self._y = self._y + a * (x - self._y)
        return self._y.copy()
