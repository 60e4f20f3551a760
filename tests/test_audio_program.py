"""Sources, the program timeline (switch, mute, failures), microphone, clocks."""
import sys
import time
import types

import numpy as np
import pytest

from core.audio import (HOP, SR, ArraySource, AudioDeviceError, AudioProgram, CallableSource, DeviceClock,
                        MicSource, MonotonicClock, SilenceSource, VirtualClock, frame_of)


def sine(f, seconds=2.0, amp=0.5, phase=0.0):
    t = np.arange(int(seconds * SR)) / SR
    return (amp * np.sin(2 * np.pi * f * t + phase)).astype(np.float32)


def max_jump(x):
    return float(np.abs(np.diff(x)).max())


def test_array_source_pads_and_finishes():
    s = ArraySource(np.ones(1000, np.float32))
    a = s.read(800)
    b = s.read(800)
    assert a.sum() == 800 and b[:200].sum() == 200 and not b[200:].any()
    assert s.finished and not s.read(10).any()


def test_array_source_resamples_and_loops():
    s = ArraySource(sine(440, 1.0)[::2], sr=SR // 2)  # 11025 Hz in
    assert len(s.audio) == SR
    loop = ArraySource(np.arange(5, dtype=np.float32), loop=True)
    assert loop.read(12).tolist() == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1]


def test_silence_source():
    s = SilenceSource(seconds=0.1)
    assert not s.read(SR).any() and s.finished


def test_program_absolute_reads_and_window():
    p = AudioProgram(ArraySource(np.arange(1, 10001, dtype=np.float32)))
    assert p.read(-5, 10).tolist() == [0, 0, 0, 0, 0, 1, 2, 3, 4, 5]
    w = p.window(3 * HOP, 2 * HOP)
    assert w[0] == HOP + 1 and w[-1] == 3 * HOP
    assert p.window(10, 20)[:10].sum() == 0  # zero-padded at the start
    assert np.array_equal(p.read(0, 100), p.read(0, 100))  # rendered once, re-readable


def test_program_history_is_bounded():
    p = AudioProgram(ArraySource(np.ones(SR * 3, np.float32)), history_seconds=1.0)
    p.ensure(SR * 2)
    assert p.position == SR * 2
    assert not p.read(0, 10).any()  # gone from the ring: zeros, never stale data
    assert p.read(SR * 2 - 10, 10).all()


def test_switch_crossfades_without_click():
    a, b = ArraySource(np.full(SR, 0.5, np.float32)), ArraySource(np.full(SR, -0.5, np.float32))
    p = AudioProgram(a)
    p.ensure(4000)
    p.set_source(b, crossfade_ms=20)
    x = p.read(0, 8000)
    assert x[3999] == 0.5 and x[-1] == -0.5
    assert max_jump(x) < 1.0 / (0.02 * SR) * 2  # spread over ~441 samples, not a step of 1.0
    ev = p.events()
    assert ev[-1].kind == "switch" and ev[-1].sample == 4000
    # Without a crossfade the same switch is a full-scale step: what the fade prevents.
    p2 = AudioProgram(ArraySource(np.full(SR, 0.5, np.float32)))
    p2.ensure(4000)
    p2.set_source(ArraySource(np.full(SR, -0.5, np.float32)), crossfade_ms=0)
    assert max_jump(p2.read(0, 8000)) == pytest.approx(1.0)


def test_switch_between_sines_is_smooth():
    p = AudioProgram(ArraySource(sine(440)))
    p.ensure(10000)
    p.set_source(ArraySource(sine(660, phase=2.0)))
    x = p.read(0, 20000)
    slope = 2 * np.pi * 660 / SR * 0.5
    assert max_jump(x) < 1.3 * slope


def test_mute_ramps_and_silences_everyone():
    p = AudioProgram(ArraySource(np.full(SR, 0.5, np.float32)))
    p.ensure(1000)
    p.set_muted(True)
    x = p.read(0, 3000)
    assert max_jump(x) <= 0.5 / (0.01 * SR) + 1e-6
    assert not x[1000 + int(0.01 * SR) + 1 :].any()  # the model and the listener both read this
    p.set_muted(False)
    y = p.read(3000, 1000)
    assert y[-1] == pytest.approx(0.5) and max_jump(np.concatenate([x[-1:], y])) < 0.01
    kinds = [(e.kind, e.sample) for e in p.events()]
    assert ("mute", 1000) in kinds and ("unmute", 3000) in kinds


def test_failing_source_falls_back_to_silence():
    calls = {"n": 0}

    def flaky(n):
        calls["n"] += 1
        if calls["n"] > 2:
            raise RuntimeError("decoder exploded")
        return np.full(n, 0.25, np.float32)

    p = AudioProgram(CallableSource(flaky, name="flaky"), max_chunk=1000)
    x = p.read(0, 5000)  # must not raise into the engine
    assert x[:2000].min() == 0.25 and not x[2000:].any()
    assert any("decoder exploded" in e for e in p.errors)
    err = [e for e in p.events() if e.kind == "error"]
    assert err and err[0].sample == 2000 and err[0].name == "flaky"


def test_source_returning_nan_is_an_error():
    p = AudioProgram(CallableSource(lambda n: np.full(n, np.nan, np.float32), name="bad"))
    assert not p.read(0, 100).any() and p.errors


def test_end_event_and_finished():
    p = AudioProgram(ArraySource(np.ones(500, np.float32), name="short"))
    p.ensure(2000)
    assert p.finished and any(e.kind == "end" for e in p.events())


class FakeInput:
    def __init__(self, samplerate, channels, callback):
        self.samplerate, self.channels, self.callback = samplerate, channels, callback
        self.started = self.closed = False

    def start(self):
        self.started = True

    def stop(self):
        self.started = False

    def close(self):
        self.closed = True


def test_mic_with_fake_stream():
    made = {}

    def factory(samplerate, channels, callback):
        made["s"] = FakeInput(samplerate, channels, callback)
        return made["s"]

    mic = MicSource(samplerate=48000, channels=2, stream_factory=factory)
    s = made["s"]
    assert s.started and s.samplerate == 48000
    t = np.arange(48000) / 48000
    x = (0.3 * np.sin(2 * np.pi * 1000 * t)).astype(np.float32)
    for i in range(0, 48000, 480):  # the device thread delivers 10 ms blocks, stereo
        s.callback(np.stack([x[i : i + 480]] * 2, 1), 480, None, None)
    y = mic.read(SR // 2)
    assert y.shape == (SR // 2,)
    spec = np.abs(np.fft.rfft(y[2000:]))
    assert abs(np.fft.rfftfreq(len(y) - 2000, 1 / SR)[spec.argmax()] - 1000) < 5
    assert mic.read(SR).any() and mic.underruns >= 1  # more than arrived: zero-padded
    prog = AudioProgram(mic)
    assert prog.read(0, 100).shape == (100,)
    mic.close()
    assert s.closed


def test_mic_overrun_bounded():
    holder = {}
    mic = MicSource(samplerate=SR, ring_seconds=0.1,
                    stream_factory=lambda sr, ch, cb: holder.setdefault("s", FakeInput(sr, ch, cb)))
    for _ in range(100):
        holder["s"].callback(np.ones((441, 1), np.float32), 441, None, None)
    assert mic.available() <= int(0.1 * SR) and mic.overruns > 0


def test_mic_no_device(monkeypatch):
    fake = types.ModuleType("sounddevice")

    def query_devices(device=None, kind=None):
        raise ValueError("No input device matching")

    fake.query_devices = query_devices
    monkeypatch.setitem(sys.modules, "sounddevice", fake)
    with pytest.raises(AudioDeviceError, match="no audio input device"):
        MicSource()


def test_mic_on_this_machine_is_a_clear_error_or_works():
    """Without an input device: an error that names the problem. With one: samples arrive
    from the device within a second, and ``read`` hands out exactly what was asked."""
    try:
        mic = MicSource()
    except AudioDeviceError as e:
        msg = str(e)
        assert "no audio input device" in msg or "cannot" in msg, msg
        assert len(msg) > len("no audio input device"), "the error says why"
    else:  # a machine with a microphone (or PulseAudio's null-sink monitor)
        try:
            t_end = time.monotonic() + 1.0
            while mic.available() == 0 and time.monotonic() < t_end:
                time.sleep(0.02)
            assert mic.available() > 0, "the open input device delivered no samples in a second"
            x = mic.read(1000)
            assert x.shape == (1000,) and x.dtype == np.float32 and np.isfinite(x).all()
        finally:
            mic.close()


def test_clocks():
    now = [100.0]
    c = MonotonicClock(time_fn=lambda: now[0])
    now[0] += 1.0
    assert c.now_samples() == SR
    c.pause()
    now[0] += 5.0
    assert c.now_samples() == SR
    c.resume()
    now[0] += 0.5
    assert c.now_samples() == SR + SR // 2
    v = VirtualClock()
    v.advance_frames(3)
    assert v.now_samples() == 3 * HOP and frame_of(v.now_samples()) == 2
    with pytest.raises(ValueError):
        v.advance(-1)
    d = DeviceClock(time_fn=lambda: now[0])
    assert d.now_samples() == 0
    d.advance(512)
    d.advance(512)
    assert 512 <= d.now_samples() <= 1024
    now[0] += 1.0
    assert d.now_samples() == 1024  # interpolation never runs past what was handed over

