"""Where samples come from: one ``AudioSource`` interface for files, uploads, microphone, arrays.

Every source hands out mono float32 at ``SR`` in exactly the size asked for; after its end it
pads with silence and sets ``finished``. Sources may raise from ``read`` (a corrupt block, a
device that vanished); ``AudioProgram`` catches that, records it and falls back to silence,
so a source never has to be defensive about the engine.
"""
from __future__ import annotations

import os
import threading
from abc import ABC, abstractmethod
from collections import deque
from typing import Any, Callable, Protocol

import numpy as np

from core.audio.io import SR, AudioError, AudioStream, PathOrBytes, Resampler, open_stream


class AudioDeviceError(RuntimeError):
    """No usable audio device (no PortAudio, no sound card, no input device)."""


class AudioSource(ABC):
    """Base class: subclasses implement ``_produce(n)`` returning at most n samples.

    ``read(n)`` always returns n float32 samples: what the source produced, then zeros. A
    source is ``finished`` once ``_produce`` has returned fewer than asked (its end).
    """

    name: str = "source"

    def __init__(self, name: str | None = None) -> None:
        if name is not None:
            self.name = name
        self.finished = False

    @abstractmethod
    def _produce(self, n: int) -> np.ndarray:
        """Up to n samples at SR; fewer means the source has ended."""

    def read(self, n: int) -> np.ndarray:
        """Exactly ``n`` mono float32 samples at ``SR`` (silence once the source has ended)."""
        n = int(n)
        out = np.zeros(n, dtype=np.float32)
        if n <= 0 or self.finished:
            return out
        got = np.asarray(self._produce(n), dtype=np.float32).ravel()
        if len(got) > n:
            raise AudioError(f"{self.name}: produced {len(got)} samples when {n} were asked for")
        if not np.isfinite(got).all():
            raise AudioError(f"{self.name}: produced NaN or infinite samples")
        out[: len(got)] = got
        if len(got) < n:
            self.finished = True
        return out

    def close(self) -> None:
        """Release files or devices; reading afterwards is not allowed."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, finished={self.finished})"


class SilenceSource(AudioSource):
    """Zeros, forever or for ``seconds``."""

    def __init__(self, seconds: float | None = None, name: str = "silence") -> None:
        super().__init__(name)
        self._left = None if seconds is None else int(round(seconds * SR))

    def _produce(self, n: int) -> np.ndarray:
        if self._left is None:
            return np.zeros(n, dtype=np.float32)
        k = min(n, self._left)
        self._left -= k
        return np.zeros(k, dtype=np.float32)


class ArraySource(AudioSource):
    """An in-memory signal (e.g. from ``core.data.synth``); resampled once if ``sr != SR``."""

    def __init__(self, audio: np.ndarray, sr: int = SR, name: str = "array", loop: bool = False) -> None:
        super().__init__(name)
        a = np.asarray(audio, dtype=np.float32)
        if a.ndim == 2:  # (samples, channels): average the channels, as files are
            a = a.mean(axis=1)
        if a.ndim != 1:
            raise AudioError(f"{name}: expected a 1-D (or samples x channels) array, got shape {a.shape}")
        if not np.isfinite(a).all():
            raise AudioError(f"{name}: contains NaN or infinite samples")
        if int(sr) != SR:
            a = Resampler(int(sr), SR).process(a, final=True)
        if loop and len(a) == 0:
            raise AudioError(f"{name}: cannot loop an empty array")
        self.audio = a
        self.loop = loop
        self.pos = 0

    def _produce(self, n: int) -> np.ndarray:
        if not self.loop:
            out = self.audio[self.pos : self.pos + n]
            self.pos += len(out)
            return out
        idx = (self.pos + np.arange(n)) % len(self.audio)
        self.pos += n
        return self.audio[idx]


class CallableSource(AudioSource):
    """Samples from a function ``fn(n) -> array of <= n samples`` (None or short = the end).

    Lets a generator of audio (a live synthesizer) plug in without knowing the interface.
    """

    def __init__(self, fn: Callable[[int], np.ndarray | None], name: str = "callable") -> None:
        super().__init__(name)
        self._fn = fn

    def _produce(self, n: int) -> np.ndarray:
        got = self._fn(n)
        return np.zeros(0, dtype=np.float32) if got is None else got


class FileSource(AudioSource):
    """A file streamed block by block (``open_stream``): a 1-hour file never loads whole."""

    def __init__(self, path: str | os.PathLike, name: str | None = None, blocksize: int = 16384) -> None:
        super().__init__(name or os.path.basename(str(path)))
        self.path = str(path)
        self.stream: AudioStream = open_stream(path, name=self.path, blocksize=blocksize)

    def _produce(self, n: int) -> np.ndarray:
        return self.stream.read(n)

    def close(self) -> None:
        self.stream.close()


class BytesSource(AudioSource):
    """An uploaded file's bytes (the studio's upload button), decoded incrementally."""

    def __init__(self, data: bytes, name: str = "upload") -> None:
        super().__init__(name)
        self.stream = open_stream(bytes(data), name=name)

    def _produce(self, n: int) -> np.ndarray:
        return self.stream.read(n)

    def close(self) -> None:
        self.stream.close()


class InputStreamLike(Protocol):
    """What MicSource needs from a sounddevice.InputStream (and what a test fake provides)."""

    def start(self) -> None: ...
    def stop(self) -> None: ...
    def close(self) -> None: ...


# factory(samplerate, channels, callback) -> stream; callback(indata (frames, ch), frames, time, status)
StreamFactory = Callable[[int, int, Callable[..., None]], InputStreamLike]


def _sounddevice_factory(device: int | str | None) -> tuple[StreamFactory, int]:
    """The real microphone, or ``AudioDeviceError`` naming why there is none."""
    try:
        import sounddevice as sd  # imported here: without PortAudio the import itself fails
    except OSError as e:
        raise AudioDeviceError(
            f"no audio input device: the PortAudio library is missing ({e}); install libportaudio2"
        ) from e
    try:
        info = sd.query_devices(device, kind="input")
    except Exception as e:  # PortAudioError, ValueError: no such device / none at all
        raise AudioDeviceError(f"no audio input device available ({e})") from e
    if int(info.get("max_input_channels", 0)) < 1:
        raise AudioDeviceError(f"no audio input device: {info.get('name', device)!r} has no input channels")
    rate = int(info.get("default_samplerate") or 48000)

    def factory(samplerate: int, channels: int, callback: Callable[..., None]) -> InputStreamLike:
        try:
            return sd.InputStream(device=device, samplerate=samplerate, channels=channels,
                                  dtype="float32", callback=callback)
        except Exception as e:
            raise AudioDeviceError(f"cannot open audio input device {info.get('name', device)!r}: {e}") from e

    return factory, rate


class MicSource(AudioSource):
    """Live input: a device callback fills a bounded ring; ``read`` drains and resamples it.

    The callback runs on PortAudio's thread and only copies (resampling there could overrun
    the device); ``read`` resamples on the engine's thread. If the engine asks for more than
    has arrived, the shortfall is silence (counted in ``underruns``); if the engine stalls,
    the oldest input is dropped (``overruns``) so latency stays bounded by ``ring_seconds``.
    Pass ``stream_factory`` (and ``samplerate``) to drive the same code without a device.
    """

    def __init__(
        self,
        device: int | str | None = None,
        samplerate: int | None = None,
        channels: int = 1,
        ring_seconds: float = 2.0,
        stream_factory: StreamFactory | None = None,
        name: str = "microphone",
    ) -> None:
        super().__init__(name)
        if stream_factory is None:
            stream_factory, default_rate = _sounddevice_factory(device)
            samplerate = samplerate or default_rate
        self.rate = int(samplerate or SR)
        self.channels = int(channels)
        self._lock = threading.Lock()
        self._chunks: deque[np.ndarray] = deque()
        self._queued = 0
        self._cap = int(ring_seconds * self.rate)
        self._rs = Resampler(self.rate, SR)
        self._pending = np.zeros(0, dtype=np.float32)
        self.underruns = 0
        self.overruns = 0
        self.status_flags: list[str] = []
        self._stream = stream_factory(self.rate, self.channels, self._callback)
        try:
            self._stream.start()
        except Exception as e:
            raise AudioDeviceError(f"{name}: cannot start audio input: {e}") from e

    def _callback(self, indata: Any, frames: int, time_info: Any, status: Any) -> None:
        if status:
            self.status_flags.append(str(status))
        a = np.asarray(indata, dtype=np.float32)
        mono = a.mean(axis=1) if a.ndim == 2 else a.ravel()
        mono = np.nan_to_num(mono.copy(), nan=0.0, posinf=0.0, neginf=0.0)
        with self._lock:
            self._chunks.append(mono)
            self._queued += len(mono)
            while self._queued > self._cap and self._chunks:
                old = self._chunks.popleft()
                self._queued -= len(old)
                self.overruns += 1

    def available(self) -> int:
        """Input frames (device rate) waiting in the ring."""
        with self._lock:
            return self._queued

    def _produce(self, n: int) -> np.ndarray:
        with self._lock:
            chunks = list(self._chunks)
            self._chunks.clear()
            self._queued = 0
        if chunks:
            out = self._rs.process(np.concatenate(chunks))
            self._pending = np.concatenate([self._pending, out])
        got, self._pending = self._pending[:n], self._pending[n:]
        if len(got) < n:
            self.underruns += 1
            got = np.concatenate([got, np.zeros(n - len(got), dtype=np.float32)])
        return got  # a microphone never "ends"

    def close(self) -> None:
        for fn in (self._stream.stop, self._stream.close):
            try:
                fn()
            except Exception:
                pass


def source_from(spec: "AudioSource | PathOrBytes | np.ndarray | None", name: str | None = None) -> AudioSource:
    """Convenience: a source from a path, bytes, an array at SR, None (silence) or a source."""
    if isinstance(spec, AudioSource):
        return spec
    if spec is None:
        return SilenceSource()
    if isinstance(spec, np.ndarray):
        return ArraySource(spec, name=name or "array")
    if isinstance(spec, (bytes, bytearray, memoryview)):
        return BytesSource(bytes(spec), name=name or "upload")
    return FileSource(spec, name=name)
