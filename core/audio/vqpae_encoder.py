"""The VQ-PAE as a ``MusicEncoder``: its checkpoint files (``music.safetensors`` + ``music.json``)
and the encoder object the engine and the data pipeline use (offline on the torch model,
live on its NumPy twin)."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import torch

from core.audio.io import HOP, SR
from core.audio.vqpae import FPS, VQPAE, VQPAEConfig
from core.audio.vqpae_stream import VQPAEStream
from core.jsonfile import read_json

CONFIG_NAME = "music.json"
WEIGHTS_NAME = "music.safetensors"


def save_checkpoint(model: VQPAE, out_dir: str | Path, extra: dict | None = None) -> Path:
    """Write ``music.safetensors`` (weights + codebooks) and ``music.json`` (config, extra)."""
    from safetensors.torch import save_file

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(state, str(out / WEIGHTS_NAME))
    meta = {"kind": "vqpae", "version": 1, "sr": SR, "hop": HOP, "dim": model.cfg.dim,
            "config": model.cfg.to_dict(), **(extra or {})}
    (out / CONFIG_NAME).write_text(json.dumps(meta, indent=2, default=float))
    return out


def load_checkpoint(ckpt_dir: str | Path, device: str = "cpu") -> VQPAE:
    """Load a VQ-PAE; raises ValueError naming every missing/unexpected/mis-shaped tensor."""
    from safetensors.torch import load_file

    d = Path(ckpt_dir)
    cfg_path, w_path = d / CONFIG_NAME, d / WEIGHTS_NAME
    for p in (cfg_path, w_path):
        if not p.exists():
            raise FileNotFoundError(f"{p}: missing (a VQ-PAE checkpoint is {CONFIG_NAME} + {WEIGHTS_NAME})")
    meta = read_json(cfg_path)
    if meta.get("kind") != "vqpae" or "config" not in meta:
        raise ValueError(f"{cfg_path}: not a VQ-PAE config (kind={meta.get('kind')!r})")
    if meta.get("sr", SR) != SR or meta.get("hop", HOP) != HOP:
        raise ValueError(f"{cfg_path}: trained for sr={meta.get('sr')} hop={meta.get('hop')}, need {SR}/{HOP}")
    cfg = VQPAEConfig.from_dict(meta["config"])
    model = VQPAE(cfg)
    try:
        state = load_file(str(w_path))
    except Exception as e:
        raise ValueError(f"{w_path}: unreadable safetensors ({e})") from e
    expect = model.state_dict()
    problems = [f"missing {k}" for k in expect if k not in state]
    problems += [f"unexpected {k}" for k in state if k not in expect]
    problems += [f"{k}: checkpoint {tuple(state[k].shape)} vs config {tuple(v.shape)}"
                 for k, v in expect.items() if k in state and state[k].shape != v.shape]
    if problems:
        raise ValueError(f"{d}: weights do not match {CONFIG_NAME}: " + "; ".join(problems[:8])
                         + (f" (+{len(problems) - 8} more)" if len(problems) > 8 else ""))
    model.load_state_dict(state)
    return model.to(device).eval()


class VQPAEEncoder:
    """``MusicEncoder`` around a VQ-PAE model (trained, or random with a fixed seed)."""

    name = "vqpae"
    fps = FPS

    def __init__(self, model: VQPAE | None = None, seed: int = 0, checkpoint_dir: str | Path | None = None) -> None:
        if model is None:
            if checkpoint_dir is not None:
                model = load_checkpoint(checkpoint_dir)
            else:
                torch.manual_seed(seed)
                model = VQPAE(VQPAEConfig())
        self.model = model.cpu().eval()
        # float64 twin for inference (see VQPAEStream); training never touches it.
        self._model64 = copy.deepcopy(self.model).double().eval()
        self.dim = self.model.cfg.dim
        self.checkpoint_dir = None if checkpoint_dir is None else str(checkpoint_dir)

    def encode_offline(self, audio: np.ndarray) -> np.ndarray:
        return self._model64.encode_audio(audio)

    def stream(self) -> VQPAEStream:
        return VQPAEStream(self.model)

    def tempo_readout(self, rows: np.ndarray) -> np.ndarray:
        """bpm per row from the beat-anchored periodic channel 0 (``beat_weight`` > 0), else the
        strongest one: what the stream's readout shows."""
        cfg = self.model.cfg
        pae = np.asarray(rows, dtype=np.float64)[:, cfg.vq_dim: cfg.vq_dim + 4 * cfg.pae_channels]
        pae = pae.reshape(len(rows), cfg.pae_channels, 4)
        amp = np.hypot(pae[..., 0], pae[..., 1])
        k = np.zeros(len(rows), dtype=np.int64) if cfg.beat_weight > 0 else amp.argmax(1)
        fq = pae[np.arange(len(rows)), k, 2]
        hz = 2.0 * 2.0 ** fq if cfg.pae_log_freq else 4.0 * fq
        return hz * 60.0

    def config(self) -> dict:
        return {"kind": "vqpae", "checkpoint": self.checkpoint_dir, **self.model.cfg.to_dict(), "dim": self.dim}
