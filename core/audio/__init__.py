"""Audio in, music features out: loading, sources, the program timeline, clocks, encoders.

Internal audio is mono float32 at ``SR`` = 22050 Hz; one music frame (30 fps) is ``HOP`` =
735 samples; frame t covers samples [t*HOP, (t+1)*HOP) and a feature row t may use audio
up to (t+1)*HOP only. Heavy parts (the VQ-PAE model, the probe) import lazily; the VQ-PAE
trainer is in ``core.train.music``.
"""
from core.audio.io import HOP, SR, AudioClipWarning, AudioError, AudioStream, Resampler, load_audio, open_stream
from core.audio.sources import (
    ArraySource,
    AudioDeviceError,
    AudioSource,
    BytesSource,
    CallableSource,
    FileSource,
    MicSource,
    SilenceSource,
    source_from,
)
from core.audio.program import AudioProgram, ProgramEvent
from core.audio.clock import AudioClock, DeviceClock, MonotonicClock, VirtualClock, frame_of
from core.audio.encoder import EncoderStream, MusicEncoder, make_encoder

from core.timebase import FPS

__all__ = [
    "SR", "HOP", "FPS", "AudioError", "AudioClipWarning", "AudioDeviceError", "AudioStream", "Resampler",
    "load_audio", "open_stream", "AudioSource", "ArraySource", "BytesSource", "CallableSource", "FileSource",
    "MicSource", "SilenceSource", "source_from", "AudioProgram", "ProgramEvent", "AudioClock",
    "DeviceClock", "MonotonicClock", "VirtualClock", "frame_of", "EncoderStream", "MusicEncoder",
    "make_encoder",
]
