"""A corpus clip's music and ground truth as the evaluation needs them: ``Track``, ``load_track``.

The audio at ``SR``, the GT joints, the music beats (annotated, or tracked from the audio for
imported clips without beats, as EDGE / Lodge do), the annotated silences and any per-frame
music annotations of the motion file (``MOTION_KEYS``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.audio import HOP
from core.data.index import CorpusClip
from core.timebase import FPS

MOTION_KEYS = ("tempo", "energy")

@dataclass
class Track:
    """A clip's music and its ground truth as the evaluation needs them."""

    clip: CorpusClip
    audio: np.ndarray  # mono float32 at SR
    joints: np.ndarray  # (T, 22, 3) GT
    beats: np.ndarray  # (B,) int frames
    downbeats: np.ndarray | None
    silence: np.ndarray  # (K, 2) int [start, end)
    extra: dict[str, np.ndarray]
    beats_source: str = "annotated"  # or the beat tracker that made them (clips without beats)

    @property
    def frames(self) -> int:
        """Frames that have both motion and music."""
        return int(min(len(self.joints), len(self.audio) // HOP))

    @property
    def audio_frames(self) -> int:
        return int(len(self.audio) // HOP)

    @property
    def bpm(self) -> float:
        t = self.extra.get("tempo")
        if t is not None and np.any(t > 0):
            return float(np.median(t[t > 0]))
        if len(self.beats) >= 3:
            return float(60.0 * FPS / np.median(np.diff(np.sort(self.beats))))
        return 0.0

    def silent_mask(self, n: int | None = None) -> np.ndarray:
        """(n,) bool per music frame: annotated silence or a (near-)silent hop of audio."""
        n = self.audio_frames if n is None else n
        m = np.zeros(n, dtype=bool)
        for a, b in np.asarray(self.silence).reshape(-1, 2):
            m[max(0, int(a)):max(0, min(n, int(b)))] = True
        k = min(n, self.audio_frames)
        rms = np.sqrt(np.mean(self.audio[: k * HOP].reshape(k, HOP).astype(np.float64) ** 2, axis=1))
        m[:k] |= rms < 1e-4
        return m


def load_track(clip: CorpusClip) -> Track:
    from core.audio import load_audio
    from core.motion.io import load_motion

    if clip.audio is None:
        raise ValueError(f"clip {clip.id!r} has no audio")
    m = load_motion(clip.motion)
    extra = {}
    with np.load(clip.motion, allow_pickle=False) as z:
        for k in MOTION_KEYS:
            if k in z.files:
                extra[k] = np.asarray(z[k])
    beats = np.zeros(0, np.int64) if m.beats is None else np.asarray(m.beats).reshape(-1).astype(np.int64)
    beats_source = "annotated"
    if beats.size == 0:  # imported AIST++ / FineDance clips carry no beats: track them as EDGE / Lodge do
        from core.eval.evaluate import music_beats_from_audio

        beats = music_beats_from_audio(clip.audio)
        beats_source = "librosa beat tracker (EDGE/Lodge get_music_beat_fromwav)"
    sil = np.zeros((0, 2), np.int64) if m.silence is None else np.asarray(m.silence, np.int64).reshape(-1, 2)
    return Track(clip, load_audio(clip.audio), np.asarray(m.joints, np.float32), np.sort(beats),
                 None if m.downbeats is None else np.asarray(m.downbeats).reshape(-1).astype(np.int64), sil, extra,
                 beats_source)
