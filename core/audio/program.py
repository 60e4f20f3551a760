"""``AudioProgram``: the one timeline of what plays, shared by the model and the listener.

Samples are rendered once, in order, into a bounded ring and addressed by absolute sample
index. The encoder reads ``window(end, length)`` and playback reads ``read(start, n)`` from
the same ring, so a mute or a track switch is heard exactly where the model sees it.
Switches and mutes take effect at the current *write* position (the first sample not yet
rendered); callers that want them "now" should only ``ensure`` up to the playhead.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np

from core.audio.io import SR
from core.audio.sources import AudioSource, SilenceSource

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ProgramEvent:
    """Something that happened on the timeline, for the UI and for ``meta`` of a recording."""

    kind: str  # "switch" | "mute" | "unmute" | "error" | "end"
    sample: int  # absolute sample index where it took effect
    name: str  # the source concerned
    detail: str = ""

    @property
    def seconds(self) -> float:
        return self.sample / SR

    def as_dict(self) -> dict:
        return {"kind": self.kind, "sample": self.sample, "seconds": self.seconds,
                "name": self.name, "detail": self.detail}


class AudioProgram:
    """Thread-safe timeline: sources, crossfaded switches, ramped mute, absolute-indexed reads.

    Parameters
    ----------
    source: what plays first (default: silence).
    history_seconds: how much rendered audio stays addressable behind the write position.
    mute_ms: length of the gain ramp for mute/unmute (a step in gain is a click).
    """

    def __init__(self, source: AudioSource | None = None, history_seconds: float = 30.0,
                 mute_ms: float = 10.0, max_chunk: int = 8192) -> None:
        self._lock = threading.RLock()
        self._cap = int(history_seconds * SR)
        self._ring = np.zeros(self._cap, dtype=np.float32)
        self._written = 0
        self._src: AudioSource = source if source is not None else SilenceSource()
        self._old: AudioSource | None = None  # the source fading out during a switch
        self._fade_len = 0
        self._fade_pos = 0
        self._gain = 1.0
        self._target = 1.0
        self._ramp = 1.0 / max(1.0, mute_ms * 1e-3 * SR)
        self._max_chunk = int(max_chunk)
        self._events: list[ProgramEvent] = [ProgramEvent("switch", 0, self._src.name, "initial")]
        self._end_reported = False
        self.errors: list[str] = []

    # -- state ----------------------------------------------------------------------------
    @property
    def position(self) -> int:
        """Absolute index of the next sample to be rendered (= samples rendered so far)."""
        return self._written

    @property
    def source(self) -> AudioSource:
        return self._src

    @property
    def muted(self) -> bool:
        return self._target == 0.0

    @property
    def finished(self) -> bool:
        """The current source has ended (the program keeps rendering silence)."""
        return self._src.finished

    @property
    def history_samples(self) -> int:
        return self._cap

    def events(self, since: int = 0) -> list[ProgramEvent]:
        """Events recorded so far (``since``: skip the first ones, for incremental UIs)."""
        with self._lock:
            return list(self._events[since:])

    # -- control --------------------------------------------------------------------------
    def set_source(self, source: AudioSource, crossfade_ms: float = 20.0) -> None:
        """Switch to ``source`` at the write position, crossfading over ``crossfade_ms``."""
        with self._lock:
            if self._old is not None:
                # A switch during a switch: the oldest source is cut. Its weight is already
                # below the newer one's, so this is a small step, not a full-scale click.
                self._close(self._old)
            self._old = self._src
            self._src = source
            self._fade_len = max(0, int(round(crossfade_ms * 1e-3 * SR)))
            self._fade_pos = 0
            if self._fade_len == 0:
                self._close(self._old)
                self._old = None
            self._end_reported = False
            self._events.append(ProgramEvent("switch", self._written, source.name,
                                             f"crossfade {crossfade_ms:g} ms"))

    def set_muted(self, muted: bool) -> None:
        """Ramp the gain to 0 (muted) or 1 over ~``mute_ms``; the model and listener both hear it."""
        with self._lock:
            target = 0.0 if muted else 1.0
            if target == self._target:
                return
            self._target = target
            self._events.append(ProgramEvent("mute" if muted else "unmute", self._written, self._src.name))

    # -- rendering ------------------------------------------------------------------------
    def _close(self, src: AudioSource) -> None:
        try:
            src.close()
        except Exception as e:  # closing must never take the engine down
            log.warning("closing %s failed: %s", src.name, e)

    def _safe_read(self, src: AudioSource, n: int) -> np.ndarray:
        try:
            out = np.asarray(src.read(n), dtype=np.float32).ravel()
            if len(out) != n or not np.isfinite(out).all():
                raise ValueError(f"read({n}) returned {len(out)} samples or non-finite values")
            return out
        except Exception as e:
            msg = f"{src.name}: {type(e).__name__}: {e}"
            log.warning("audio source failed, playing silence: %s", msg)
            self.errors.append(msg)
            self._events.append(ProgramEvent("error", self._written, src.name, str(e)))
            silence = SilenceSource(name=f"silence (after {src.name} failed)")
            if src is self._src:
                self._src = silence
                self._end_reported = True
            elif src is self._old:
                self._old = silence
            self._close(src)
            return np.zeros(n, dtype=np.float32)

    def _render(self, n: int) -> np.ndarray:
        src = self._src
        block = self._safe_read(src, n)
        if self._old is not None:
            m = min(n, self._fade_len - self._fade_pos)
            old = self._safe_read(self._old, m)
            # Raised-cosine weights: smooth at both ends, so no corner in the waveform.
            x = (self._fade_pos + np.arange(1, m + 1)) / (self._fade_len + 1)
            w = (0.5 - 0.5 * np.cos(np.pi * x)).astype(np.float32)
            block[:m] = block[:m] * w + old * (1.0 - w)
            self._fade_pos += m
            if self._fade_pos >= self._fade_len:
                self._close(self._old)
                self._old = None
        if self._gain != self._target or self._target != 1.0:
            step = self._ramp if self._target > self._gain else -self._ramp
            g = np.clip(self._gain + step * np.arange(1, n + 1), 0.0, 1.0)
            g = np.minimum(g, self._target) if step > 0 else np.maximum(g, self._target)
            block *= g.astype(np.float32)
            self._gain = float(g[-1])
        if self._src.finished and not self._end_reported:
            self._end_reported = True
            self._events.append(ProgramEvent("end", self._written + n, self._src.name))
        return block

    def ensure(self, until_sample: int) -> None:
        """Render (pull from the source) up to absolute sample ``until_sample`` (exclusive)."""
        with self._lock:
            while self._written < until_sample:
                n = min(int(until_sample) - self._written, self._max_chunk)
                block = self._render(n)
                i = self._written % self._cap
                k = min(n, self._cap - i)
                self._ring[i : i + k] = block[:k]
                if k < n:
                    self._ring[: n - k] = block[k:]
                self._written += n

    def read(self, start: int, n: int) -> np.ndarray:
        """Samples [start, start+n) of the timeline; zeros before 0 and beyond the kept history.

        Renders up to start+n first if needed.
        """
        start, n = int(start), int(n)
        out = np.zeros(max(n, 0), dtype=np.float32)
        if n <= 0:
            return out
        with self._lock:
            self.ensure(start + n)
            lo = max(start, 0, self._written - self._cap)
            hi = start + n
            if hi <= lo:
                return out
            idx = np.arange(lo, hi) % self._cap
            out[lo - start :] = self._ring[idx]
        return out

    def window(self, end_sample: int, length: int) -> np.ndarray:
        """The ``length`` samples ending at ``end_sample`` (exclusive), zero-padded before 0."""
        return self.read(int(end_sample) - int(length), int(length))
