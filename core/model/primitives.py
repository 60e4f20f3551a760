"""Motion-primitive tokens: one diffusion token per R consecutive frames.

The VAE keeps one latent per 30 Hz frame (its causal decoder turns each into the frame shown at
that tick). The diffusion model may instead work on tokens that stack R consecutive frame
latents, ``token_j = [z_{jR}, ..., z_{jR+R-1}]`` (R x Dz values), with the music features of the
same R frames stacked the same way (``DenoiserConfig.frames_per_token``). The idea: at one
token per frame, the 18 history tokens of the live buffer hold 0.6 s of motion, less than one
beat at most tempi, and free-running the small model drifts towards the mean latent
(``discoforcing eval energy``); with R = 4 the same 28-token buffer sees 3.7 s, each token is a
short motion primitive whose frames are denoised together, and the sampler runs once per R
frames. The price is latency: a token is emitted ``window`` solver steps after its last music
frame, so the engine delays output by ``window * R`` frames (``Engine.latency_frames``).
Measured (``docs/experiments/motion-primitives.md``): R = 4 drifts just as much, jolts at the token
rate and scores a lower BAS, so the shipped model keeps R = 1.

These helpers are the one place the stacking is defined; training (``core.train.train``), the
engine and the energy diagnostic all go through them.
"""
from __future__ import annotations

import numpy as np
import torch


def stack_frames(x, frames_per_token: int, phase: int = 0):
    """Per-frame rows (T, D) -> tokens (T', R*D): token j holds frames ``phase + jR .. phase +
    jR + R - 1`` (a trailing partial token is dropped). Works on numpy arrays and tensors."""
    R = int(frames_per_token)
    if R < 1 or not 0 <= phase < R:
        raise ValueError(f"need frames_per_token >= 1 and 0 <= phase < frames_per_token, got {R}, {phase}")
    x = x[phase:]
    n = (x.shape[0] // R) * R
    return x[:n].reshape(n // R, R * x.shape[1])


def unstack_token(tok, frames_per_token: int):
    """Tokens (..., R*D) -> per-frame rows (..., R, D), oldest frame first."""
    R = int(frames_per_token)
    return tok.reshape(*tok.shape[:-1], R, tok.shape[-1] // R)


def stack_clips(latents: list[np.ndarray], music: list[np.ndarray], frames_per_token: int,
                events: list[np.ndarray] | None = None, all_phases: bool = True):
    """Stack per-clip latents and music into tokens of R frames. With ``all_phases`` every clip
    appears R times, once per phase of the token grid (a stream's grid starts wherever its
    music starts, so training sees every alignment); event frames move to their token index.
    Returns (latents, music, events) lists of equal length."""
    R = int(frames_per_token)
    zs, cs, es = [], [], []
    for i, (z, c) in enumerate(zip(latents, music)):
        T = min(len(z), len(c))
        for p in range(R if all_phases else 1):
            zs.append(np.ascontiguousarray(stack_frames(z[:T], R, p)))
            cs.append(np.ascontiguousarray(stack_frames(c[:T], R, p)))
            if events is not None:
                e = np.asarray(events[i], np.int64) - p
                es.append(np.unique(e[e >= 0] // R))
    return zs, cs, (es if events is not None else None)


def tile_token(x: torch.Tensor, frames_per_token: int) -> torch.Tensor:
    """One frame's vector (..., D) repeated as a token of R identical frames (..., R*D)."""
    return x.repeat(*([1] * (x.dim() - 1)), int(frames_per_token))
