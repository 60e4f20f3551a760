"""The studio's bridge to ``core.audio``: decoding, sources, the program and the clock.

``core.audio``'s ``AudioProgram`` is the one timeline the model and the listener share
(``set_source``, ``set_muted``, ``read(start, n)``, ``window(end, length)``); sources are
read sequentially from the moment they are set. This module only adds the few helpers the
studio needs on top (a looping track source, a microphone probe that opens nothing, pause).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from core.audio.clock import MonotonicClock
from core.audio.io import HOP, SR, AudioError, load_audio
from core.audio.program import AudioProgram
from core.audio.sources import ArraySource

__all__ = ["SR", "HOP", "AudioError", "load_audio", "AudioProgram", "MonotonicClock", "file_source",
           "mic_source", "input_device_reason", "make_clock", "make_program", "is_paused"]


def file_source(samples: np.ndarray, name: str) -> Any:
    """A fresh looping source for a decoded track (sources are stateful: one per play)."""
    return ArraySource(np.asarray(samples, np.float32), name=name, loop=True)


def input_device_reason() -> str:
    """'' when a microphone can be opened, else why not (checked without opening it)."""
    try:
        import sounddevice as sd

        dev = sd.query_devices(kind="input")
        return "" if dev else "no input device"
    except Exception as e:
        return f"no input device ({type(e).__name__})"


def mic_source() -> tuple[Any | None, str]:
    """(source, '') when the microphone opens, else (None, the reason)."""
    reason = input_device_reason()
    if reason:
        return None, reason
    try:
        from core.audio.sources import MicSource

        return MicSource(), ""
    except Exception as e:
        return None, f"the input device failed to open ({e})"


def make_clock() -> Any:
    return MonotonicClock()


def make_program(clock: Any = None) -> Any:
    return AudioProgram()


def is_paused(clock: Any) -> bool:
    if hasattr(clock, "running"):
        return not bool(clock.running)
    return bool(getattr(clock, "paused", False))
