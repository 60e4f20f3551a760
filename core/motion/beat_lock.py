"""Beat lock: the generated stream played on a beat-synchronous clock, and held in silence.

The denoiser hears the beat but moves through it (``docs/experiments/bas.md``), and on
recorded songs its music encoder hears little beat at all (``recorded_music.md``). Beat lock
takes the beat from a causal beat tracker (:mod:`core.audio.beat_tracker`) and re-times the
generated frames so the body slows into each beat and speeds up between beats, the way a
dancer hits a beat: the playback position advances at rate

    r = 1 - depth * cos(2 pi phi) - k * s,      s = position - (shown frame)

where phi is the tracker's beat phase of the shown frame. Over a beat r averages 1, so the
stream neither runs ahead nor falls behind (the ``-k s`` term pulls back any drift from
irregular beats); joint speeds are multiplied by r, lowest on the beat. The position may lead
the shown frame by up to ``delay`` frames, so the shown frame is ``delay`` frames behind the
newest generated one: that is the latency beat lock adds. This is motion time-warping to the
beat, as dance-synthesis systems use to align a dance with music after the fact; here it runs
online and causally.

*Hold*: when the music of the shown frame and of the next ``hold_after`` frames is below
``hold_db`` (the tracker heard them: the audio head is ``lag`` frames ahead of the shown frame),
the body eases over ``ease_in`` frames from wherever the dance was into standing at ease
(:mod:`core.motion.at_ease`: arms down, weight on both feet, breathing) on the spot where it
stopped, and stays; when the music returns it eases back into the generated dance over
``ease_out`` frames.

Depth 0 and hold off is the paper's stream exactly: the stage then passes frames through
unchanged and adds no latency.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.motion.at_ease import at_ease, heading_of
from core.motion.fk import forward_kinematics
from core.timebase import FPS


@dataclass(frozen=True)
class BeatLockParams:
    depth: float = 0.0  # 0 = off; the speed on a beat is (1 - depth) of the dance's mean
    hold: bool = False  # stand still while the music is silent
    delay: int = 3  # frames the shown frame trails the newest generated one (the re-timing's slack)
    min_hit_s: float = 0.4  # hit every m-th beat, the smallest m whose hits are at least this far apart
    pull: float = 0.02  # k: how fast a drift of the position is pulled back
    lock_gain: float = 0.15  # how much of the phase error to the tracker the beat clock takes per frame
    back: int = 12  # frames of generated poses kept behind the shown frame
    hold_db: float = -50.0  # RMS dBFS below which a frame of music counts as silent
    hold_after: int = 4  # frames of silence (from the shown frame on) before the body stops
    ease_in: int = 18  # frames to come to rest (standing at ease): 0.6 s, an ease, not a snap
    ease_out: int = 9  # frames to ease back into the dance
    # for the first fresh_s seconds of a new song (a switch; push's song_age): the beat clock's
    # gain, and m changes at once. None: as in steady state. The engine's default is 1 (the
    # clock takes the tracker's phase as it is; docs/experiments/switch-relock.md)
    fresh_gain: float | None = None
    fresh_s: float = 3.0

    @property
    def active(self) -> bool:
        return self.depth > 0.0 or self.hold

    @property
    def latency_frames(self) -> int:
        return int(self.delay) if self.active else 0


def _orthonormal(m6: np.ndarray) -> np.ndarray:
    """(J, 2, 3) two rows -> (J, 3, 3) rotation, by Gram-Schmidt (the 6D convention)."""
    a = m6[:, 0] / (np.linalg.norm(m6[:, 0], axis=-1, keepdims=True) + 1e-12)
    b = m6[:, 1] - (a * m6[:, 1]).sum(-1, keepdims=True) * a
    b = b / (np.linalg.norm(b, axis=-1, keepdims=True) + 1e-12)
    return np.stack([a, b, np.cross(a, b)], axis=1)


def blend_rotations(r0: np.ndarray, r1: np.ndarray, w: float) -> np.ndarray:
    """Per-joint blend of two (J, 3, 3) rotation sets, ``w`` toward ``r1``: a linear blend of
    the first two rows, re-orthonormalised. For the small steps between neighbouring frames
    (and eases over a few frames) it is within a fraction of a degree of a slerp and cheaper."""
    if w <= 0.0:
        return r0
    if w >= 1.0:
        return r1
    return _orthonormal((1.0 - w) * r0[:, :2] + w * r1[:, :2])


class BeatLock:
    """The stage between the decoder and the published frame; see the module docstring.

    ``push(pose, index, phase, silent_ahead)`` takes the newest generated pose (the engine's
    decoded dict) with its music frame ``index`` and returns the pose to show for frame
    ``index - delay``, or None while the first ``delay`` frames fill the buffer. ``phase`` is
    the tracker's beat phase of that shown frame; ``silent_ahead`` says whether the music of
    the shown frame and the ``hold_after`` frames after it is silent; ``song_age``, frames from
    the start of the song now playing to the shown frame (None: no switch yet)."""

    def __init__(self, params: BeatLockParams = BeatLockParams()) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._buf: deque[tuple[int, dict]] = deque(maxlen=self.params.delay + self.params.back + 2)
        self._s = 0.0  # position - shown frame, in frames
        self._h = 0.0  # the lock's own clock, in hits (a phase-locked loop on the tracker)
        self._H = 0.0  # its hit period, frames (0: none yet)
        self._m = 1  # hit every m-th beat
        self._m_want, self._m_for = 1, 0  # a new m must be wanted for a while before it is taken
        self._gain = 1.0  # 1 = dancing, 0 = held
        self._held: dict | None = None  # the pose the body rests in
        self._anchor: dict | None = None  # the pose shown when the rest began (where, facing where)
        self._last: dict | None = None  # the last pose shown
        self._shown = -1  # the last frame index shown

    def set_params(self, params: BeatLockParams) -> None:
        if params.delay != self.params.delay:
            self.params = params
            self.reset()
        else:
            self.params = params

    def push(self, pose: dict[str, Any], index: int, phase: float, silent_ahead: bool,
             period: float = 15.0, song_age: int | None = None) -> tuple[int, dict] | None:
        p = self.params
        self._buf.append((int(index), pose))
        D = int(p.delay)
        shown = int(index) - D
        if len(self._buf) <= D:
            return None
        # The lock's clock counts hits (every m-th beat), not beats, and follows the tracker's
        # beat phase through a phase-locked loop: a beat the tracker moves by a frame or two
        # bends the clock instead of jumping it, and the clock is locked to the nearest of the
        # tracker's beats. Counting hits keeps the hits in place when the tracker's tempo reads
        # a fast song at its beat and then its half (170 <-> 85 bpm): m doubles as the period
        # halves, the hit period stays and so does the clock.
        fresh = p.fresh_gain is not None and song_age is not None and 0 <= song_age < p.fresh_s * FPS
        T = max(period, 1.0)
        # Hit every m-th beat: at fast tempi a dancer accents every other beat (half time). The
        # tracker's period flickers, so m changes only after a second of wanting to, unless the
        # new m keeps the hit period (an octave reading of the same tempo) or the song is new.
        want = max(1, int(np.ceil(p.min_hit_s * FPS / T - 1e-6)))
        self._m_for = self._m_for + 1 if want == self._m_want else 0
        self._m_want = want
        same_hit = self._H > 0 and abs(want * T - self._H) <= 0.1 * self._H
        if want != self._m and (self._m_for >= FPS or fresh or same_hit):
            self._m = want
        m = self._m
        H = m * T
        since = (self._h % 1.0) * H  # frames since the clock's last hit
        err = (phase * T - since + 0.5 * T) % T - 0.5 * T  # frames to the nearest tracker beat
        self._h += (1.0 + (p.fresh_gain if fresh else p.lock_gain) * err) / H
        self._H = H
        hit_phase = self._h % 1.0
        # The position swings by about depth * hit period / (2 pi) around its centre; the centre
        # sits low enough that the swing never needs a frame not generated yet (s <= D).
        swing = p.depth * H / (2.0 * np.pi)
        centre = min(0.0, D - 1.05 * swing)
        # This push sets the step from the previous shown frame into this one. The slowest step
        # should be the one that leaves the beat's frame (speed is read forward, frame t to
        # t + 1, by the beat-alignment metrics), so the rate reads the phase a frame back.
        back = 1.0 / H
        r = 1.0 - p.depth * np.cos(2.0 * np.pi * (hit_phase - back)) - p.pull * (self._s - centre)
        self._s = float(np.clip(self._s + (r - 1.0), -p.back, D))
        out = self._at(shown + self._s)
        # hold: ease the gain toward 0 in silence, back toward 1 when the music returns; the body
        # rests standing at ease (core.motion.at_ease, breathing) where the dance left it, not
        # frozen in whatever pose the dance was in
        if p.hold and silent_ahead:
            if self._held is None:
                self._anchor = self._last if self._last is not None else out
            self._held = self._at_ease(self._anchor, shown)
            self._gain = max(0.0, self._gain - 1.0 / max(1, p.ease_in))
        else:
            self._gain = min(1.0, self._gain + 1.0 / max(1, p.ease_out))
        if self._gain < 1.0 and self._held is not None:
            out = self._blend(self._held, out, self._smooth(self._gain))
        elif self._gain >= 1.0:
            self._held = None
        self._last = out
        self._shown = shown
        return shown, out

    def flush(self, pose: dict[str, Any], index: int) -> list[tuple[int, dict]]:
        """Switched off: the generated frames not shown yet (those after the last shown one,
        unchanged), then ``pose`` for ``index``, and an empty buffer. Every frame index is shown
        once, in order, and the body catches up the ``delay`` frames in one tick."""
        if not self._buf:
            return [(int(index), pose)]  # the paper's stream: nothing held, nothing to reset
        pending = [(i, q) for i, q in self._buf if i > self._shown and i < int(index)]
        self.reset()
        return pending + [(int(index), pose)]

    @staticmethod
    def _at_ease(anchor: dict, shown: int) -> dict:
        """Standing at ease (breathing at the shown frame's time) on the spot of ``anchor``, facing
        its way; joints are the FK of its rotations and root, as everywhere."""
        rest = at_ease(np.asarray(anchor["offsets"], np.float64), shown / FPS,
                       heading=heading_of(np.asarray(anchor["rotations"][0], np.float64)),
                       xz=np.asarray(anchor["root"], np.float64)[[0, 2]])
        out = dict(anchor)
        out.update(rotations=rest["rotations"].astype(np.float32), root=rest["root"].astype(np.float32),
                   joints=rest["joints"].astype(np.float32))
        if anchor.get("joints_decoded") is not None:
            out["joints_decoded"] = out["joints"]
        return out

    @staticmethod
    def _smooth(g: float) -> float:
        return g * g * (3.0 - 2.0 * g)  # smoothstep: no jolt where the ease starts or ends

    def _at(self, pos: float) -> dict:
        """The pose at fractional generated frame ``pos`` (clamped to the buffer)."""
        idx = [i for i, _ in self._buf]
        pos = min(max(pos, idx[0]), idx[-1])
        k = int(np.floor(pos))
        f = pos - k
        a = self._buf[idx.index(k)][1]
        if f < 1e-9 or k + 1 > idx[-1]:
            return a
        b = self._buf[idx.index(k + 1)][1]
        return self._blend(a, b, f)

    @staticmethod
    def _blend(a: dict, b: dict, w: float) -> dict:
        """Pose ``w`` of the way from ``a`` to ``b``: rotations and root blended, joints by FK
        of them (so joints stay the FK of rotations, root and offsets)."""
        if w <= 0.0:
            return a
        if w >= 1.0:
            return b
        rot = blend_rotations(a["rotations"].astype(np.float64), b["rotations"].astype(np.float64), w)
        root = (1.0 - w) * a["root"].astype(np.float64) + w * b["root"].astype(np.float64)
        offsets = b["offsets"]
        joints = forward_kinematics(rot, root, offsets.astype(np.float64))
        out = dict(b)
        out.update(rotations=rot.astype(np.float32), root=root.astype(np.float32), joints=joints.astype(np.float32),
                   features=((1.0 - w) * a["features"] + w * b["features"]).astype(np.float32))
        if a.get("joints_decoded") is not None and b.get("joints_decoded") is not None:
            out["joints_decoded"] = ((1.0 - w) * a["joints_decoded"] + w * b["joints_decoded"]).astype(np.float32)
        return out
