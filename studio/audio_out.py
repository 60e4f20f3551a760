"""What the listener hears: the program's samples, ``delay_s`` behind the playhead.

The motion for music time ``t`` appears ``latency_s`` after the playhead passes ``t``, so the
sound of ``t`` must come out then too: the output plays sample ``now - delay`` at ``now``.
``open_output`` returns a sounddevice stream when a sound card works, else ``NullOutput``:
the clock (``time.monotonic``) keeps the same timeline and nothing is played.
"""
from __future__ import annotations

import threading
from typing import Any

import numpy as np

from studio.audio import SR, is_paused


class NullOutput:
    """No sound device: the timeline runs on the clock alone and nothing is played."""

    available = False

    def __init__(self, reason: str = "no sound device") -> None:
        self.reason = reason
        self.volume = 1.0
        self.delay_s = 0.0
        self.last_error: str | None = None

    def start(self) -> None:
        pass

    def close(self) -> None:
        pass


class SoundDeviceOutput:
    """A sounddevice ``OutputStream`` pulling from ``program.read`` at ``clock - delay``.

    The stream keeps its own read cursor for click-free playback and re-syncs to the clock
    when the two drift apart by more than 80 ms (pause, track switch, device hiccup).
    """

    available = True

    def __init__(self, program: Any, clock: Any, delay_s: float = 0.0, volume: float = 1.0, blocksize: int = 512,
                 compensate_device: bool = True) -> None:
        import sounddevice as sd

        self.program, self.clock = program, clock
        self.delay_s, self.volume = float(delay_s), float(volume)
        # The device plays what the callback writes some time later (its buffers): that time,
        # from PortAudio's own timestamps, is taken off the delay so the sound is HEARD, not
        # written, ``delay_s`` behind the playhead.
        self.compensate_device = bool(compensate_device)
        self.device_latency_s = 0.0
        self.priority: str | None = None  # the scheduling PortAudio's callback thread got
        self.underruns = 0
        self.reason = ""
        self.last_error: str | None = None
        self._cursor: int | None = None
        self._lock = threading.Lock()
        self._stream = sd.OutputStream(samplerate=SR, channels=1, dtype="float32", blocksize=blocksize, callback=self._cb)

    def _cb(self, outdata, frames, t, status) -> None:  # sounddevice thread: never raise
        if self.priority is None:  # first call, on PortAudio's own thread: ask for audio scheduling
            try:
                from core.engine import thread_priority

                self.priority = thread_priority(11)
            except Exception as e:
                self.priority = f"normal ({e})"
        if status and status.output_underflow:
            self.underruns += 1
        try:
            if is_paused(self.clock):
                outdata[:] = 0
                self._cursor = None
                return
            lat = float(t.outputBufferDacTime - t.currentTime) if t is not None else 0.0
            if 0.0 <= lat < 2.0:
                self.device_latency_s = lat if self.device_latency_s == 0.0 else 0.95 * self.device_latency_s + 0.05 * lat
            ahead = self.device_latency_s if self.compensate_device else 0.0
            target = int(self.clock.now_samples() - (self.delay_s - ahead) * SR)
            if self._cursor is None or abs(self._cursor - target) > 0.08 * SR:
                self._cursor = target
            x = np.asarray(self.program.read(self._cursor, frames), dtype=np.float32)
            self._cursor += frames
            outdata[:, 0] = np.clip(x * self.volume, -1.0, 1.0)
        except Exception as e:
            outdata[:] = 0
            self.last_error = f"audio output: {type(e).__name__}: {e}"

    def start(self) -> None:
        self._stream.start()

    def close(self) -> None:
        try:
            self._stream.stop()
            self._stream.close()
        except Exception:
            pass


def open_output(program: Any, clock: Any, delay_s: float = 0.0, volume: float = 1.0, enable: bool = True) -> Any:
    """A started sounddevice output, or a ``NullOutput`` that says why there is none."""
    if not enable:
        return NullOutput("sound output disabled")
    try:
        import sounddevice as sd

        if not sd.query_devices(kind="output"):
            return NullOutput("no sound device")
        out = SoundDeviceOutput(program, clock, delay_s=delay_s, volume=volume)
        out.start()
        return out
    except Exception as e:
        return NullOutput(f"no sound device ({type(e).__name__})")
