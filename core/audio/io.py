"""Audio decoding: any file soundfile reads -> mono float32 at ``SR``, whole or block by block.

Every input is resampled exactly once on entry (DESIGN.md), by one stateful polyphase
resampler. ``load_audio`` is literally ``open_stream(...)`` read to the end, so a file played
through a streaming ``FileSource`` and the same file loaded whole give identical samples.
"""
from __future__ import annotations

import io
import math
import os
import struct
import warnings
from pathlib import Path
from typing import BinaryIO, Union

import numpy as np
import soundfile as sf
from scipy.signal import firwin

SR = 22050
HOP = 735

PathOrBytes = Union[str, os.PathLike, bytes, bytearray, memoryview, BinaryIO]

# Rates we accept: 8-96 kHz is what recordings use; be a little generous on both sides, but a
# rate of a few Hz is a broken header, not audio.
MIN_RATE = 4000
MAX_RATE = 384000


class AudioError(ValueError):
    """Audio that cannot be used; the message names the file and what is wrong with it."""


class AudioClipWarning(UserWarning):
    """The input reaches full scale for several samples in a row (it was clipped)."""


class Resampler:
    """Stateful polyphase FIR resampler (same filter design as ``scipy.signal.resample_poly``).

    Feeding a signal in pieces gives the same output, sample for sample, as feeding it whole,
    because output j always sums the same input samples with the same coefficients. The
    filter is linear-phase and its delay is compensated, so output j sits at time j/out_rate;
    the price is a look-ahead of ``half_len / up`` input samples (a fraction of a ms), which is
    why ``process`` returns slightly fewer samples than a naive ratio until ``final=True``.
    """

    def __init__(self, in_rate: int, out_rate: int = SR) -> None:
        g = math.gcd(int(in_rate), int(out_rate))
        self.up, self.down = int(out_rate) // g, int(in_rate) // g
        self.identity = self.up == self.down
        self._done = False
        if self.identity:
            return
        half_len = 10 * max(self.up, self.down)
        h = firwin(2 * half_len + 1, 1.0 / max(self.up, self.down), window=("kaiser", 5.0)) * self.up
        self._center = half_len
        self.taps = -(-len(h) // self.up)
        hp = np.zeros(self.taps * self.up)
        hp[: len(h)] = h
        # _H[phase, m] = h[phase + m*up]: the coefficient for input floor(p/up) - m.
        self._H = hp.reshape(self.taps, self.up).T.copy()
        # Zeros before the signal start are real history (the stream starts from silence).
        self._buf = np.zeros(self.taps, dtype=np.float64)
        self._base = -self.taps  # absolute input index of _buf[0]
        self._received = 0
        self._next_out = 0

    def process(self, x: np.ndarray, final: bool = False) -> np.ndarray:
        """Push input samples (1-D); return every output sample that is now fully determined."""
        x = np.asarray(x, dtype=np.float64).ravel()
        if self.identity:
            return x.astype(np.float32)
        if self._done:
            raise RuntimeError("Resampler.process called after final=True")
        self._buf = np.concatenate([self._buf, x])
        self._received += len(x)
        if final:
            self._done = True
            end = -(-self._received * self.up // self.down)  # ceil, as resample_poly
            # Past the end the signal is zero; pad enough for the last outputs.
            self._buf = np.concatenate([self._buf, np.zeros(self.taps + 1)])
        else:
            end = (self._received * self.up - 1 - self._center) // self.down + 1
        outs = []
        chunk = 16384  # bounds the (outputs x taps) gather in memory
        m = np.arange(self.taps)
        for j0 in range(self._next_out, max(end, self._next_out), chunk):
            js = np.arange(j0, min(end, j0 + chunk), dtype=np.int64)
            p = js * self.down + self._center
            top = p // self.up
            idx = top[:, None] - m[None, :] - self._base
            outs.append(np.sum(self._buf[idx] * self._H[p % self.up], axis=1))
        if end > self._next_out:
            self._next_out = end
        # Keep only the history the next output can still need.
        keep_from = (self._next_out * self.down + self._center) // self.up - self.taps + 1
        drop = max(0, keep_from - self._base)
        if drop:
            self._buf = self._buf[drop:]
            self._base += drop
        if not outs:
            return np.zeros(0, dtype=np.float32)
        return np.concatenate(outs).astype(np.float32)


def _describe(src: PathOrBytes, name: str | None) -> str:
    if name:
        return name
    if isinstance(src, (str, os.PathLike)):
        return str(src)
    return getattr(src, "name", None) or "<uploaded bytes>"


def _peek(src: PathOrBytes, n: int = 512) -> bytes:
    if isinstance(src, (bytes, bytearray, memoryview)):
        return bytes(src[:n])
    if isinstance(src, (str, os.PathLike)):
        with open(src, "rb") as f:
            return f.read(n)
    pos = src.tell()
    head = src.read(n)
    src.seek(pos)
    return head


def _wav_header_rate(head: bytes) -> int | None:
    """Sample rate from a RIFF/WAVE 'fmt ' chunk, or None if this is not a WAV we can parse.

    libsndfile rejects a zero rate with "SF_INFO struct incomplete"; reading the field
    ourselves lets the error say what is actually wrong.
    """
    if len(head) < 12 or head[:4] not in (b"RIFF", b"RIFX") or head[8:12] != b"WAVE":
        return None
    endian = "<" if head[:4] == b"RIFF" else ">"
    pos = 12
    while pos + 8 <= len(head):
        cid, size = head[pos : pos + 4], struct.unpack(endian + "I", head[pos + 4 : pos + 8])[0]
        if cid == b"fmt " and pos + 16 <= len(head):
            return struct.unpack(endian + "I", head[pos + 12 : pos + 16])[0]
        pos += 8 + size + (size & 1)
    return None


def _looks_like_text(head: bytes) -> bool:
    if not head:
        return False
    printable = sum(32 <= b < 127 or b in (9, 10, 13) for b in head)
    return printable / len(head) > 0.95


class AudioStream:
    """A file decoded block by block: ``read(n)`` gives up to n mono float32 samples at ``SR``.

    Only one input block (``blocksize`` frames) plus the resampler history is in memory at a
    time, so an hour-long file costs the same memory as a second-long one.
    """

    def __init__(self, src: PathOrBytes, name: str | None = None, blocksize: int = 16384) -> None:
        self.name = _describe(src, name)
        if isinstance(src, (str, os.PathLike)):
            p = Path(src)
            if not p.exists():
                raise FileNotFoundError(f"{self.name}: no such audio file")
            if p.is_dir():
                raise AudioError(f"{self.name}: is a directory, not an audio file")
            if p.stat().st_size == 0:
                raise AudioError(f"{self.name}: file is empty (0 bytes)")
            handle: object = str(p)
        else:
            if isinstance(src, (bytes, bytearray, memoryview)):
                if len(src) == 0:
                    raise AudioError(f"{self.name}: file is empty (0 bytes)")
                handle = io.BytesIO(bytes(src))
            else:
                handle = src
        head = _peek(src if not isinstance(handle, io.BytesIO) else handle.getvalue())
        if isinstance(handle, io.BytesIO) or not isinstance(handle, str):
            if len(head) == 0:
                raise AudioError(f"{self.name}: file is empty (0 bytes)")
        rate = _wav_header_rate(head)
        if rate is not None and rate <= 0:
            raise AudioError(f"{self.name}: WAV header says the sample rate is {rate} Hz")
        try:
            self._sf = sf.SoundFile(handle, mode="r")
        except (sf.LibsndfileError, RuntimeError, TypeError) as e:
            if _looks_like_text(head):
                raise AudioError(f"{self.name}: looks like a text file, not audio") from e
            raise AudioError(
                f"{self.name}: not a readable audio file (WAV, FLAC, OGG or MP3 expected): {e}"
            ) from e
        self.source_rate = int(self._sf.samplerate)
        self.channels = int(self._sf.channels)
        self.format = self._sf.format
        self.declared_frames = int(self._sf.frames)
        if not MIN_RATE <= self.source_rate <= MAX_RATE:
            self._sf.close()
            raise AudioError(
                f"{self.name}: sample rate {self.source_rate} Hz is outside {MIN_RATE}-{MAX_RATE} Hz"
            )
        if self.channels < 1:
            self._sf.close()
            raise AudioError(f"{self.name}: has {self.channels} channels")
        self.blocksize = int(blocksize)
        self._rs = Resampler(self.source_rate, SR)
        self._pending = np.zeros(0, dtype=np.float32)
        self._eof = False
        self.frames_in = 0  # source frames decoded so far
        self.samples_out = 0  # output samples handed out so far
        self.blocks_read = 0
        self.max_block_frames = 0
        self._clip_warned = False

    # -- decoding -------------------------------------------------------------------------
    def _pull_block(self) -> None:
        block = self._sf.read(self.blocksize, dtype="float32", always_2d=True)
        n = len(block)
        self.blocks_read += 1
        self.max_block_frames = max(self.max_block_frames, n)
        final = n < self.blocksize
        if n:
            if not np.isfinite(block).all():
                bad = int(np.argmin(np.isfinite(block).all(axis=1)))
                raise AudioError(
                    f"{self.name}: contains NaN or infinite samples (first at "
                    f"{(self.frames_in + bad) / self.source_rate:.3f} s)"
                )
            self._check_clipping(block)
            # Downmix by averaging so a 6-channel file is not 6x louder than mono.
            mono = block.mean(axis=1) if self.channels > 1 else block[:, 0]
            self.frames_in += n
        else:
            mono = np.zeros(0, dtype=np.float32)
        out = self._rs.process(mono, final=final)
        if len(out):
            self._pending = np.concatenate([self._pending, out]) if len(self._pending) else out
        if final:
            self._eof = True
            self._check_complete()

    def _check_clipping(self, block: np.ndarray) -> None:
        if self._clip_warned:
            return
        a = np.abs(block).max(axis=1)
        over = bool((a > 1.0 + 1e-6).any())
        hot = a >= 0.999
        # Three full-scale samples in a row do not happen in mastered audio; they do in clipped.
        run = hot[:-2] & hot[1:-1] & hot[2:] if len(hot) >= 3 else np.zeros(0, bool)
        if over or run.any():
            self._clip_warned = True
            warnings.warn(
                f"{self.name}: audio is clipped (samples at or beyond full scale)",
                AudioClipWarning,
                stacklevel=4,
            )

    def _check_complete(self) -> None:
        # libsndfile pads nothing: a cut MP3 just ends early, while its Xing header still
        # declares the full length. That mismatch is how a truncated upload is spotted.
        if self.frames_in == 0:
            raise AudioError(f"{self.name}: contains no audio samples")
        if self.format in ("MP3", "MPEG") and self.declared_frames > 0:
            if self.frames_in < 0.98 * self.declared_frames:
                raise AudioError(
                    f"{self.name}: MP3 is truncated (decoded {self.frames_in} of "
                    f"{self.declared_frames} declared frames)"
                )

    # -- public ---------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """True once the file is decoded to the end and every sample was handed out."""
        return self._eof and len(self._pending) == 0

    @property
    def duration_s(self) -> float:
        """Duration the header declares (MP3: estimated), in seconds."""
        return self.declared_frames / self.source_rate

    def read(self, n: int) -> np.ndarray:
        """Up to ``n`` samples at ``SR``; fewer only at the end of the file."""
        while len(self._pending) < n and not self._eof:
            self._pull_block()
        out, self._pending = self._pending[:n], self._pending[n:]
        self.samples_out += len(out)
        return out

    def close(self) -> None:
        self._sf.close()

    def __enter__(self) -> "AudioStream":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_stream(path_or_bytes: PathOrBytes, name: str | None = None, blocksize: int = 16384) -> AudioStream:
    """Open an audio file (path, bytes or binary file object) for block-by-block reading.

    Raises ``AudioError`` (with the file named) for empty, non-audio or bad-header input;
    NaN samples and truncated MP3s are reported by ``read`` when decoding reaches them.
    """
    return AudioStream(path_or_bytes, name=name, blocksize=blocksize)


def load_audio(path_or_bytes: PathOrBytes, name: str | None = None) -> np.ndarray:
    """Decode a whole file to mono float32 at ``SR`` (resampled once, channels averaged).

    Accepts WAV (8/16/24/32-bit int, float), FLAC, OGG/Vorbis and MP3 at any rate soundfile
    reads; warns (``AudioClipWarning``) on clipped input; raises ``AudioError`` for empty,
    text, truncated, NaN-containing or zero-rate files.
    """
    with open_stream(path_or_bytes, name=name, blocksize=1 << 18) as s:
        parts = []
        while not s.finished:
            parts.append(s.read(1 << 20))
    return np.concatenate(parts).astype(np.float32, copy=False)
