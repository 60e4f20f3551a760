"""Loading: formats, bit depths, rates, channels, bad input, streaming a long file."""
import io
import struct
import tracemalloc
import warnings

import numpy as np
import pytest
import soundfile as sf

from core.audio import HOP, SR, AudioClipWarning, AudioError, FileSource, load_audio, open_stream


def tone(sr, seconds=0.5, f=440.0, channels=1, amp=0.5):
    t = np.arange(int(sr * seconds)) / sr
    x = amp * np.sin(2 * np.pi * f * t)
    return np.stack([x] * channels, 1) if channels > 1 else x


def dominant_freq(x):
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    return np.fft.rfftfreq(len(x), 1 / SR)[np.argmax(spec)]


@pytest.mark.parametrize("subtype", ["PCM_U8", "PCM_16", "PCM_24", "PCM_32", "FLOAT", "DOUBLE"])
def test_wav_bit_depths(tmp_path, subtype):
    p = tmp_path / f"x_{subtype}.wav"
    sf.write(p, tone(44100), 44100, subtype=subtype)
    x = load_audio(p)
    assert x.dtype == np.float32 and x.ndim == 1
    assert abs(len(x) - SR // 2) <= 1
    assert abs(dominant_freq(x) - 440) < 5
    assert 0.45 < np.abs(x).max() < 0.55


@pytest.mark.parametrize("fmt,ext", [("FLAC", "flac"), ("OGG", "ogg"), ("MP3", "mp3")])
def test_compressed_formats(tmp_path, fmt, ext):
    p = tmp_path / f"x.{ext}"
    sf.write(p, tone(22050, 1.0), 22050, format=fmt)
    x = load_audio(p)
    assert abs(len(x) - SR) < 0.05 * SR  # MP3 may add encoder padding
    assert abs(dominant_freq(x) - 440) < 5


@pytest.mark.parametrize("sr", [8000, 11025, 16000, 32000, 44100, 48000, 96000])
def test_rates_resampled_once(tmp_path, sr):
    p = tmp_path / "r.wav"
    sf.write(p, tone(sr, 0.5, f=300.0), sr, subtype="PCM_16")
    x = load_audio(p)
    assert abs(len(x) - SR // 2) <= 1
    assert abs(dominant_freq(x) - 300) < 5


@pytest.mark.parametrize("channels", [1, 2, 6])
def test_channels_downmixed(tmp_path, channels):
    p = tmp_path / "c.wav"
    sf.write(p, tone(SR, 0.25, channels=channels), SR, subtype="PCM_16")
    x = load_audio(p)
    assert x.ndim == 1 and 0.45 < np.abs(x).max() < 0.55  # averaged, not summed


def test_bytes_and_filelike(tmp_path):
    buf = io.BytesIO()
    sf.write(buf, tone(48000), 48000, format="WAV", subtype="PCM_16")
    a = load_audio(buf.getvalue(), name="song.wav")
    b = load_audio(io.BytesIO(buf.getvalue()))
    assert np.array_equal(a, b) and len(a) == SR // 2


def test_stream_equals_whole_load(tmp_path):
    p = tmp_path / "s.wav"
    sf.write(p, np.random.default_rng(0).uniform(-0.5, 0.5, 48000), 48000, subtype="FLOAT")
    whole = load_audio(p)
    src = FileSource(p, blocksize=1000)
    parts = [src.read(n) for n in [1, 735, 3000, 7, 735 * 30]]
    got = np.concatenate(parts)[: len(whole)]
    assert np.array_equal(got, whole[: len(got)])
    assert src.read(HOP).shape == (HOP,)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.wav"
    p.write_bytes(b"")
    with pytest.raises(AudioError, match=r"empty.wav.*empty"):
        load_audio(p)
    with pytest.raises(AudioError, match="empty"):
        load_audio(b"", name="upload.wav")


def test_text_named_wav(tmp_path):
    p = tmp_path / "notes.wav"
    p.write_text("this is not audio\n" * 20)
    with pytest.raises(AudioError, match=r"notes.wav.*text file"):
        load_audio(p)


def test_garbage_bytes(tmp_path):
    p = tmp_path / "noise.wav"
    p.write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8)))
    with pytest.raises(AudioError, match=r"noise.wav.*not a readable audio file"):
        load_audio(p)


def test_truncated_mp3(tmp_path):
    p = tmp_path / "full.mp3"
    sf.write(p, tone(SR, 2.0), SR, format="MP3")
    cut = tmp_path / "cut.mp3"
    cut.write_bytes(p.read_bytes()[: p.stat().st_size // 3])
    with pytest.raises(AudioError, match=r"cut.mp3.*truncated"):
        load_audio(cut)


def test_nan_samples(tmp_path):
    x = tone(SR).astype(np.float32)
    x[1000] = np.nan
    p = tmp_path / "nan.wav"
    sf.write(p, x, SR, subtype="FLOAT")
    with pytest.raises(AudioError, match=r"nan.wav.*NaN"):
        load_audio(p)


def test_sample_rate_zero(tmp_path):
    p = tmp_path / "sr0.wav"
    sf.write(p, tone(SR), SR, subtype="PCM_16")
    b = bytearray(p.read_bytes())
    b[24:28] = struct.pack("<I", 0)
    p.write_bytes(bytes(b))
    with pytest.raises(AudioError, match=r"sr0.wav.*sample rate is 0"):
        load_audio(p)


def test_header_only(tmp_path):
    p = tmp_path / "hdr.wav"
    sf.write(p, np.zeros(0), SR)
    with pytest.raises(AudioError, match="no audio samples"):
        load_audio(p)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.wav"):
        load_audio(tmp_path / "nope.wav")


def test_clipping_warns(tmp_path):
    x = np.clip(4.0 * tone(SR), -1, 1)  # overdriven: flat tops at full scale
    p = tmp_path / "hot.wav"
    sf.write(p, x, SR, subtype="PCM_16")
    with pytest.warns(AudioClipWarning, match="hot.wav.*clipped"):
        load_audio(p)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sf.write(tmp_path / "ok.wav", tone(SR), SR, subtype="PCM_16")
        load_audio(tmp_path / "ok.wav")


class VirtualWav(io.RawIOBase):
    """A 1-hour 44.1 kHz 16-bit WAV that exists only as a function: bytes made on read."""

    def __init__(self, seconds=3600, sr=44100):
        self.n = seconds * sr
        data_bytes = self.n * 2
        self.header = (b"RIFF" + struct.pack("<I", 36 + data_bytes) + b"WAVE" + b"fmt "
                       + struct.pack("<IHHIIHH", 16, 1, 1, sr, sr * 2, 2, 16)
                       + b"data" + struct.pack("<I", data_bytes))
        self.size = len(self.header) + data_bytes
        self.pos = 0
        self.bytes_served = 0
        self.max_request = 0
        self.sr = sr

    def readable(self):
        return True

    def seekable(self):
        return True

    def tell(self):
        return self.pos

    def seek(self, off, whence=0):
        self.pos = {0: off, 1: self.pos + off, 2: self.size + off}[whence]
        return self.pos

    def readinto(self, b):  # what soundfile's virtual IO calls
        data = self.read(len(b))
        b[: len(data)] = data
        return len(data)

    def read(self, n=-1):
        n = self.size - self.pos if n < 0 else min(n, self.size - self.pos)
        self.max_request = max(self.max_request, n)
        out = bytearray()
        h = len(self.header)
        if self.pos < h:
            out += self.header[self.pos : min(h, self.pos + n)]
        start = max(self.pos, h)
        end = self.pos + n
        if end > start:
            i0, i1 = (start - h) // 2, -(-(end - h) // 2)
            s = (8000 * np.sin(2 * np.pi * 220 * np.arange(i0, i1) / self.sr)).astype("<i2").tobytes()
            off = (start - h) - 2 * i0
            out += s[off : off + (end - start)]
        self.pos += len(out)
        self.bytes_served += len(out)
        return bytes(out)


def test_one_hour_stream_never_loads_whole():
    f = VirtualWav()
    tracemalloc.start()
    s = open_stream(f, name="hour.wav", blocksize=8192)
    assert abs(s.duration_s - 3600) < 1e-6
    got = 0
    for _ in range(300):  # 10 s of 30 fps ticks
        got += len(s.read(HOP))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert got == 300 * HOP
    assert f.bytes_served < 0.01 * f.size  # read ~10 s of a 3600 s file
    assert peak < 8e6  # a whole load would be ~300 MB of float32
    assert s.max_block_frames <= 8192

