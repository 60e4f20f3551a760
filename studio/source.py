"""What the studio needs from a motion source, and ``open_source`` that picks one.

A source is ``core.engine.Engine`` (live generation) or ``studio.playback.MotionPlayback``
(a recorded take); both satisfy ``MotionSource``. When no engine or no trained checkpoint
exists, ``open_source`` falls back to a demo take and says so in ``notes`` (shown on the page).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol, runtime_checkable

from studio.tracks import DEMO_DIR


@runtime_checkable
class MotionSource(Protocol):
    program: Any
    clock: Any
    controls: Any
    control_ranges: dict
    latency_s: float
    errors: list

    def start(self) -> None: ...
    def stop(self) -> None: ...
    def latest(self) -> Any: ...
    def subscribe(self, fn: Callable[[Any], None]) -> None: ...
    def set_controls(self, **changes: Any) -> tuple[Any, list[str]]: ...
    def reset(self) -> None: ...


@dataclass
class Opened:
    source: Any
    kind: str  # "engine" | "playback"
    notes: list[str] = field(default_factory=list)


def _demo_take() -> tuple[Any, str]:
    from core.motion.io import load_motion
    from studio.playback import procedural_take

    for p in sorted(DEMO_DIR.glob("**/*.npz")) if DEMO_DIR.exists() else []:
        try:
            return load_motion(p), p.name
        except Exception:
            continue
    return procedural_take(), "a built-in procedural dance"


def open_source(checkpoint: str | Path | None = None, motion: str | Path | None = None,
                clock: Any = None, program: Any = None, offsets: Any = None, realtime: bool = False) -> Opened:
    """The engine on ``checkpoint`` (default: the shipped one), or a playback of ``motion``.
    ``realtime``: the engine thread asks for real-time scheduling (``core.engine.thread_priority``).

    ``motion`` given: play that take. Otherwise try the engine; if it is not there or has no
    trained checkpoint, play a demo take and explain why in ``notes``.
    """
    from studio.playback import MotionPlayback

    if motion is not None:
        p = Path(motion)
        if not p.exists():
            raise FileNotFoundError(f"--motion {p}: no such file")
        return Opened(MotionPlayback(p, clock=clock, program=program), "playback", [f"Playing the recorded take **{p.name}**."])
    notes: list[str] = []
    try:
        from core.engine import Engine  # type: ignore
    except ImportError as e:
        notes.append(f"The live engine is not available yet ({e}).")
    else:
        try:
            kw = {} if offsets is None else {"offsets": offsets}
            eng = Engine.from_checkpoint(checkpoint_dir=checkpoint, clock=clock, program=program, realtime=realtime, **kw)
            return Opened(eng, "engine", [])
        except FileNotFoundError as e:
            if checkpoint is not None:
                raise
            notes.append("**No checkpoint is trained yet** (train one with `discoforcing train all`).")
        except Exception as e:
            if checkpoint is not None:
                raise RuntimeError(f"--checkpoint {checkpoint}: {e}") from e
            notes.append(f"The engine failed to load: {type(e).__name__}: {e}")
    take, name = _demo_take()
    notes.append(f"Playing {name} instead of live generation (the controls are kept but do not change it).")
    return Opened(MotionPlayback(take, clock=clock, program=program, name=name), "playback", notes)
