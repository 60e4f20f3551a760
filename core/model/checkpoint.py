"""Checkpoints: ``<name>.safetensors`` (tensors) + ``<name>.json`` (kind, version, config).

Never pickles. Loading checks everything it can and names what is wrong: a missing or
truncated file, a kind mismatch, a tensor missing from the file or shaped differently
from what the config builds.
"""
from __future__ import annotations

import dataclasses
import json
import typing
from pathlib import Path
from typing import Any

import torch
import torch.nn as nn
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from core.jsonfile import read_json
from core.retired import drop_retired

VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable or does not match its config."""


def _registry() -> dict[str, tuple[type, type]]:
    from core.model.ar_baseline import ARBaseline, ARConfig
    from core.model.denoiser import Denoiser, DenoiserConfig
    from core.model.vae import MotionVAE, VAEConfig

    return {"vae": (MotionVAE, VAEConfig), "denoiser": (Denoiser, DenoiserConfig), "ar": (ARBaseline, ARConfig)}


def _stem(path: str | Path) -> Path:
    p = Path(path)
    return p.with_suffix("") if p.suffix in (".safetensors", ".json") else p


def config_to_dict(cfg: Any) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(cfg).items()}


def config_from_dict(cls: type, d: dict[str, Any]):
    """Build dataclass ``cls`` from JSON, turning lists back into tuples where the field is a tuple;
    unknown keys are an error (a config from another version should not load silently), except
    the fields of retired experiments (``cls.RETIRED``) at their shipped value."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    d = drop_retired(cls, d, CheckpointError)
    unknown = set(d) - set(fields)
    if unknown:
        raise CheckpointError(f"config for {cls.__name__} has unknown keys {sorted(unknown)}")
    hints = typing.get_type_hints(cls)
    kw = {}
    for k, v in d.items():
        if isinstance(v, list) and typing.get_origin(hints.get(k)) is tuple:
            v = tuple(v)
        kw[k] = v
    return cls(**kw)


def save_tensors(path: str | Path, tensors: dict[str, torch.Tensor]) -> Path:
    """Atomic safetensors write (tmp file + rename) so an interrupt never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp))
    tmp.replace(path)
    return path


def load_tensors(path: str | Path) -> dict[str, torch.Tensor]:
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{path}: not a readable safetensors file (truncated or corrupt?): {e}") from e


def write_json(path: str | Path, obj: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=float))
    tmp.replace(path)
    return path


def save_module(path: str | Path, module: nn.Module, kind: str, extra: dict[str, Any] | None = None) -> Path:
    """Write ``<stem>.safetensors`` (module.state_dict()) and ``<stem>.json``
    ({"kind", "version", "config": dataclass as JSON, **extra}). Returns the stem."""
    stem = _stem(path)
    cfg = getattr(module, "cfg")
    save_tensors(stem.with_suffix(".safetensors"), module.state_dict())
    write_json(stem.with_suffix(".json"), {"kind": kind, "version": VERSION, "config": config_to_dict(cfg), **(extra or {})})
    return stem


def read_meta(path: str | Path) -> dict[str, Any]:
    jp = _stem(path).with_suffix(".json")
    if not jp.exists():
        raise CheckpointError(f"{jp}: no such checkpoint config")
    meta = read_json(jp, CheckpointError)
    for key in ("kind", "version", "config"):
        if key not in meta:
            raise CheckpointError(f"{jp}: missing key '{key}'")
    if meta["version"] > VERSION:
        raise CheckpointError(f"{jp}: checkpoint version {meta['version']} is newer than this code ({VERSION})")
    return meta


def load_state_checked(module: nn.Module, state: dict[str, torch.Tensor], name: str) -> None:
    """load_state_dict with errors that name the offending tensor and file."""
    own = module.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    if missing:
        raise CheckpointError(f"{name}: tensor '{missing[0]}' is missing from the file ({len(missing)} missing)")
    if unexpected:
        raise CheckpointError(f"{name}: unexpected tensor '{unexpected[0]}' ({len(unexpected)} not in the model)")
    for k, v in own.items():
        if tuple(state[k].shape) != tuple(v.shape):
            raise CheckpointError(f"{name}: tensor '{k}' has shape {tuple(state[k].shape)} in the file "
                                  f"but the config builds {tuple(v.shape)} (config and weights do not match)")
    module.load_state_dict(state)


def load_module(path: str | Path, kind: str | None = None, map_location: str | torch.device = "cpu") -> nn.Module:
    """Rebuild the module from ``<stem>.json`` and load ``<stem>.safetensors`` into it (eval mode)."""
    stem = _stem(path)
    meta = read_meta(stem)
    if kind is not None and meta["kind"] != kind:
        raise CheckpointError(f"{stem}.json: kind is '{meta['kind']}', expected '{kind}'")
    reg = _registry()
    if meta["kind"] not in reg:
        raise CheckpointError(f"{stem}.json: unknown kind '{meta['kind']}' (known: {sorted(reg)})")
    cls, cfg_cls = reg[meta["kind"]]
    module = cls(config_from_dict(cfg_cls, meta["config"]))
    st = stem.with_suffix(".safetensors")
    load_state_checked(module, load_tensors(st), str(st))
    return module.to(map_location).eval()
