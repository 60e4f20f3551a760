"""30 fps retargeted poses -> the 50 Hz robot reference.

Output sample ``k`` sits at time ``k / 50`` s, i.e. at input position ``u = k * 30 / 50``
frames. Root position and the 29 joints are interpolated linearly between input frames
``floor(u)`` and ``floor(u) + 1``; the root orientation by slerp (shortest arc).

``StreamingResampler`` is causal: an output is emitted as soon as the input frame that
follows its time has arrived, so it lags its own time by less than one input frame
(< 33.3 ms) and never looks further ahead. ``resample_offline`` runs the same code over a
whole clip (vectorized, written independently) and agrees with it to rounding.
"""
from __future__ import annotations

import numpy as np


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Shortest-arc spherical interpolation of two wxyz unit quaternions."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + t * (q1 - q0)
    else:
        th = np.arccos(min(d, 1.0))
        s = np.sin(th)
        q = (np.sin((1 - t) * th) * q0 + np.sin(t * th) * q1) / s
    return q / np.linalg.norm(q)


def interpolate_qpos(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """Blend two G1 qpos (36,): linear in position and joints, slerp in root orientation."""
    out = (1.0 - t) * a + t * b
    out[3:7] = slerp(a[3:7], b[3:7], t)
    return out


class StreamingResampler:
    """Causal ``fps_in`` -> ``fps_out`` resampler. ``push(q)`` returns the outputs now due."""

    def __init__(self, fps_in: int = 30, fps_out: int = 50):
        self.fps_in = int(fps_in)
        self.fps_out = int(fps_out)
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None
        self._n_in = 0  # input frames received
        self._k = 0  # next output index

    @property
    def delay_s(self) -> float:
        """Upper bound of the algorithmic delay: one input frame."""
        return 1.0 / self.fps_in

    def output_time(self, k: int) -> float:
        return k / self.fps_out

    def push(self, q: np.ndarray) -> list[np.ndarray]:
        """Feed input frame ``n`` (the n-th push); returns every output whose time is <= n / fps_in."""
        q = np.asarray(q, dtype=np.float64)
        n = self._n_in
        out: list[np.ndarray] = []
        while True:
            num = self._k * self.fps_in  # output position in input frames = num / fps_out
            i0, r = divmod(num, self.fps_out)
            if i0 > n or (i0 == n and r > 0):
                break  # needs input frame n + 1
            if r == 0:
                out.append(q.copy() if i0 == n else self._prev.copy())
            else:  # i0 == n - 1
                out.append(interpolate_qpos(self._prev, q, r / self.fps_out))
            self._k += 1
        self._prev = q.copy()
        self._n_in += 1
        return out


def resample_offline(qpos: np.ndarray, fps_in: int = 30, fps_out: int = 50) -> np.ndarray:
    """Resample a whole (N, 36) clip to (M, 36), M = ``num_outputs(N)``; agrees with
    streaming every frame through ``StreamingResampler.push``."""
    q = np.asarray(qpos, dtype=np.float64)
    n = len(q)
    k = np.arange(num_outputs(n, fps_in, fps_out))
    i0, r = np.divmod(k * fps_in, fps_out)
    i1 = np.minimum(i0 + 1, n - 1)
    t = (r / fps_out)[:, None]
    out = (1.0 - t) * q[i0] + t * q[i1]
    for m in range(len(k)):
        out[m, 3:7] = q[i0[m], 3:7] if r[m] == 0 else slerp(q[i0[m], 3:7], q[i1[m], 3:7], float(t[m, 0]))
    return out


def num_outputs(n_in: int, fps_in: int = 30, fps_out: int = 50) -> int:
    """How many outputs an ``n_in``-frame clip yields: all k with k/fps_out <= (n_in-1)/fps_in."""
    return 0 if n_in <= 0 else (n_in - 1) * fps_out // fps_in + 1
