"""The streams the evaluation runs: a checkpoint's engine on a virtual clock, and its helpers.

``checkpoint`` is everywhere a checkpoint directory, ``None`` (the shipped default) or an
already loaded ``core.model.bundle.Bundle``. A ``StreamFactory(bundle, controls)`` replaces the
Engine by another object with the same streaming surface (the AR baseline runs through it).
"""
from __future__ import annotations

import sys
from typing import Any, Callable, Sequence

import numpy as np

from core.engine import Controls, Engine


def resolve_bundle(checkpoint):
    """A loaded Bundle from a directory, None (the shipped default) or a Bundle."""
    from core.model.bundle import Bundle, load_bundle

    return checkpoint if isinstance(checkpoint, Bundle) else load_bundle(checkpoint)


def checkpoint_name(checkpoint) -> str:
    from core.model.bundle import Bundle

    if isinstance(checkpoint, Bundle):
        return str(checkpoint.checkpoint_dir) if checkpoint.checkpoint_dir is not None else "in-memory bundle"
    return str(checkpoint) if checkpoint is not None else "default"


def make_engine(bundle, controls: Controls | None = None) -> Engine:
    """An Engine on a virtual clock with its own (empty) audio program."""
    from core.audio.clock import VirtualClock
    from core.audio.program import AudioProgram

    return Engine(bundle, program=AudioProgram(), clock=VirtualClock(), controls=controls or Controls())


def check_controls(bundle, controls: Controls) -> None:
    """Refuse (rather than silently replace) an encoder the checkpoint has no model for."""
    if controls.encoder not in bundle.denoisers:
        raise ValueError(f"the checkpoint has no diffusion model for music encoder {controls.encoder!r} "
                         f"(it has {sorted(bundle.denoisers)})")


def warm_up(bundle, ticks: int = 45) -> None:
    """Run each diffusion model and music encoder for ``ticks`` ticks of silence, so that one-off
    costs (first torch calls, librosa's JIT) do not land in the first row's tick times."""
    for kind in bundle.denoisers:
        make_engine(bundle, Controls(encoder=kind)).run_offline(ticks)


StreamFactory = Callable[[Any, Controls], Any]  # (bundle, controls) -> an Engine-like object


def log(verbose: bool, msg: str) -> None:
    """One progress line on stderr (never on stdout, which carries the JSON), when ``verbose``."""
    if verbose:
        print(f"[eval] {msg}", file=sys.stderr, flush=True)


def tick_percentiles(x: Sequence[float]) -> dict[str, float]:
    """``tick_ms_p50`` and ``tick_ms_p99`` of per-tick times (NaN for none)."""
    a = np.asarray(x, dtype=np.float64)
    if a.size == 0:
        return {"tick_ms_p50": float("nan"), "tick_ms_p99": float("nan")}
    return {"tick_ms_p50": float(np.median(a)), "tick_ms_p99": float(np.percentile(a, 99))}
