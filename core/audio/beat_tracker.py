"""A causal beat tracker: Ellis's dynamic-programming tracker, run online, read with a lag.

Offline trackers (librosa's ``beat_track``) score every beat path over the whole song and
backtrace from its end. Here the same recursion runs one frame at a time on the onset
envelope of the audio heard so far:

    cum[t] = o[t] + max_{t-2P <= s <= t-P/2} ( cum[s] - alpha * log((t-s)/P)^2 )

with ``P`` the running tempo's beat period. ``cum`` and its back-links depend only on the
past, so updating them is causal. To *read* beats the tracker backtraces from the best recent
frame, which is where an online tracker is uncertain: the last beat or two may move as more
audio comes in. The stream's frames are shown ``lag`` frames behind the audio head (the
sampler's window, :mod:`core.sampling.fifo`), so the tracker answers for the frame being
shown, ``lag`` frames in the past of the audio it has heard: that beat has the music after it
to confirm it and it is still causal in music time.

The onset envelope is librosa's: the positive log-mel flux, averaged over bands, with each
frame's bands floored ``top_db`` (80) below the loudest band heard recently; without that floor
near-silent bands flicker and on some tracks the tempo locked at 2/3 of the beat. Its beats
sit one frame before librosa's offline ones (its frames end where librosa's are centred), on
synthesized and recorded training songs alike, so they are read ``offset`` (1) frame later.

*The tempo* is librosa's estimate run on the past (the autocorrelation of the onset envelope
over the last 8 s, times a log-normal prior around 120 bpm). While a new song's window is
still short it is scored on the comb of 1-3 beat periods rather than at one lag (``comb``): a
pattern that repeats every 1.5 beats then no longer passes for the beat, and the
autocorrelation is divided by the window's own, so a short window does not favour fast tempi.

*A new song* (``new_song``, which the engine calls when the program switches source): the
tempo is then read from the new song's audio only, with the window spanning what has been
heard of it, once ``min_new_s`` (1 s) of it has been heard (the old tempo holds until then);
the beat path starts afresh on the new onsets, and each time the new song's tempo changes the
path over what has been heard of it is recomputed at that tempo (``rescore``), so it does not
keep the beats the old tempo placed. Frames before the switch keep the old song's beats.
Without it the 8-s tempo window holds the old song for seconds after a switch
(``docs/experiments/switch-relock.md``). The stream's start is read the same way
(``fresh_start``): its window is the song heard so far, not 8 s still mostly zeros.

``step(HOP samples)`` returns the beat phase of the shown frame in [0, 1) (0 on a beat) and
whether a beat falls on it. Everything is hand-written numpy because it must run per frame on
the audio heard so far, in well under a millisecond; librosa's own tracker (2-4 ms a call on a
6 s envelope) is the offline reference it is measured against (``docs/experiments/beat-lock.md``).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from core.audio.io import HOP
from core.audio.librosa_features import N_FFT, N_MELS, _interp, _tables
from core.timebase import FPS

HISTORY = 8 * FPS  # frames of onset envelope and DP state kept
BPM_MIN, BPM_MAX = 60.0, 200.0
# Quiet is not silent: a frame counts as silent only this far below the song's own level (its
# loudest recent hop, decaying 0.3 dB/s), as the importer's silences are 40 dB below the song's
# peak; a soft passage or a quiet recording keeps dancing.
SILENCE_REL_DB = 40.0
SILENCE_FLOOR_DB = -70.0  # RMS dBFS below which a frame is silent whatever the song's level (a new song that opens silent)
LEVEL_DECAY_DB = 0.01  # per frame: 0.3 dB/s


@dataclass(frozen=True)
class BeatState:
    """What the tracker says about the shown frame (``lag`` frames behind the audio head)."""

    frame: int  # the shown frame's index
    phase: float  # beat phase of that frame in [0, 1); 0 on a beat
    beat: bool  # a beat falls on that frame
    bpm: float  # the running tempo
    period: float  # frames between the beats around the shown frame
    confidence: float  # 0..1: how much the recent beats stand out of the onset envelope
    loudness_db: float  # RMS dBFS of the newest hop


@lru_cache(maxsize=HISTORY)
def _window_ac(span: int, n: int) -> np.ndarray:
    """Autocorrelation (lag 0 = 1) of a Hann window of ``span`` frames: what a window that short
    does to the envelope's autocorrelation at each lag, divided out so it does not favour fast
    tempi."""
    w = np.hanning(span)
    ac = np.fft.irfft(np.abs(np.fft.rfft(w, 2 * n)) ** 2)[:n]
    return ac / (ac[0] + 1e-9)


class BeatTracker:
    """Online Ellis DP on a log-mel flux onset envelope; see the module docstring."""

    def __init__(self, lag: int = 10, tightness: float = 100.0, low_weight: float = 0.0, top_db: float | None = 80.0,
                 offset: int = 1, min_new_s: float = 1.0,
                 refine: bool = False, settle: int = 0, rescore: bool = True, comb: int = 3,
                 fresh_start: bool = True, comb_steady: int = 0, ac_keep: float = 0.9) -> None:
        if lag < 0:
            raise ValueError(f"lag must be >= 0 frames, got {lag}")
        self.lag = int(lag)
        self.tightness = float(tightness)
        self.low_weight = float(low_weight)
        self.top_db = top_db
        self.offset = int(offset)
        self.min_new = max(1, int(round(min_new_s * FPS)))
        self.refine = bool(refine)
        # settle > 0: after a new song, a tempo is adopted only once this many consecutive
        # estimates (4 frames apart) agree within 4 %; short-window estimates jump between
        # metrical levels for a second or two (docs/experiments/switch-relock.md)
        self.settle = max(0, int(settle))
        # rescore: when a new song's tempo changes, its beat path is recomputed over what has
        # been heard of the song with the new period (the DP so far ran on the old song's)
        self.rescore = bool(rescore)
        # comb > 0: while a new song's window is short, the tempo is scored on the autocorrelation
        # (divided by the window's own, so a short window does not favour fast tempi) at
        # 1..comb beat periods, not at one
        self.comb = max(0, int(comb))
        # fresh_start: the stream's start is a new song too (its tempo read from what has been
        # heard, not from an 8-s window still mostly zeros, which holds 120 bpm for seconds); on
        # the validation songs it locks 0.8 s sooner and raises F / CMLt / AMLt by 0.02-0.03
        # (docs/experiments/beat-tracker-scores.md). Beat lock's new-song gain is left to switches.
        self.fresh_start = bool(fresh_start)
        # comb_steady > 0: the steady-state tempo scored on the comb of 1..comb_steady periods too
        self.comb_steady = max(0, int(comb_steady))
        # ac_keep: the share of the running autocorrelation kept at each estimate (every 4
        # frames) in the steady state; closer to 1 remembers more of the song
        if not 0.0 <= ac_keep < 1.0:
            raise ValueError(f"ac_keep must be in [0, 1), got {ac_keep}")
        self.ac_keep = float(ac_keep)
        self.t = _tables()
        self._hann = np.hanning(HISTORY)
        self._prior = np.exp(self.t.log_prior)
        self.reset()

    def reset(self) -> None:
        self._buf = np.zeros(N_FFT, dtype=np.float64)
        self._prev_db = np.full(N_MELS, -100.0)
        self._ref_db = -100.0
        self._env = np.zeros(HISTORY)  # onset envelope the beats are placed on, newest last
        self._o = np.zeros(HISTORY)  # the same, scaled as the DP took it
        self._env_full = np.zeros(HISTORY)  # full-band envelope the tempo is read from
        self._cum = np.zeros(HISTORY)  # DP cumulative score
        self._link = np.full(HISTORY, -1, dtype=np.int64)  # absolute frame of the previous beat
        self._loud = np.full(HISTORY, -120.0)  # RMS dBFS per frame, newest last
        self._level_now = -120.0
        self._level = np.full(HISTORY, -120.0)  # the song's level per frame (decaying peak of _loud)
        self._beats: list[int] = []  # the last backtrace
        self._ac_smooth: np.ndarray | None = None
        self._fresh = False  # the tempo window is a new song's, shorter than HISTORY
        self._period = 60.0 * FPS / 120.0
        self._scale = 1.0  # running onset scale (the DP wants a unit-free envelope)
        self.frame = -1
        self._last_phase = 0.0  # the shown frame's phase one frame ago
        self._song_start = 0  # first frame of the song now playing (new_song)
        self._switched = False  # reading a song's own tempo window (after new_song, or from the start with fresh_start)
        self._old_beats: list[int] = []  # the previous song's beats, for frames before _song_start
        self._estimates: list[float] = []  # the new song's last tempo estimates (settle)
        self._state = BeatState(-self.lag - 1, 0.0, False, 120.0, self._period, 0.0, -120.0)
        self._told = False  # new_song was called (a switch), not only the fresh start
        if self.fresh_start:
            self.new_song()
            self._told = False

    def new_song(self) -> None:
        """The next frame ``step`` gets starts a new song (a track switch, an upload, the
        microphone): forget the old song's tempo evidence and beat path. Frames before the
        switch (still to be shown, ``lag`` behind) keep the old song's beats."""
        start = self.frame + 1
        self._old_beats = [b for b in self._beats if b < start]
        self._song_start = start
        self._switched = True
        self._told = True
        self._env_full[:] = 0.0
        self._ac_smooth = None
        self._cum[:] = 0.0
        self._link[:] = -1
        self._beats = []
        self._ref_db = -100.0
        self._level_now = -120.0  # a new song's level is its own, not the last song's
        self._estimates = []

    # ----------------------------------------------------------------- per frame
    def step(self, new_samples: np.ndarray) -> BeatState:
        x = np.asarray(new_samples, dtype=np.float64).ravel()
        if len(x) != HOP:
            raise ValueError(f"step needs exactly HOP={HOP} new samples, got {len(x)}")
        self.frame += 1
        t = self.t
        self._buf[:-HOP] = self._buf[HOP:]
        self._buf[-HOP:] = x
        power = np.abs(np.fft.rfft(self._buf * t.window)) ** 2
        db = 10.0 * np.log10(np.maximum(t.mel @ power, 1e-10))
        if self.top_db is not None:
            # the reference decays slowly (0.3 dB/s) so a fade-out lowers it, a pause does not
            self._ref_db = max(self._ref_db - 0.01, float(db.max()))
            db = np.maximum(db, self._ref_db - self.top_db)
        flux = np.maximum(0.0, db - self._prev_db)
        self._prev_db = db
        # low_weight > 0 adds the kick/bass bands once more (the baseline features do); on
        # recorded songs it placed beats worse (docs/experiments/beat-lock.md), so it is 0.
        full = float(flux.mean())
        onset = full + self.low_weight * float(flux[: t.n_low].mean())
        rms = float(np.sqrt(np.mean(x ** 2)))
        loud = 20.0 * np.log10(rms + 1e-6)

        self._scale = 0.995 * self._scale + 0.005 * max(onset, 1e-3)
        o = onset / (self._scale + 1e-6)
        self._env[:-1] = self._env[1:]
        self._env[-1] = onset
        self._o[:-1] = self._o[1:]
        self._o[-1] = o
        self._env_full[:-1] = self._env_full[1:]
        self._env_full[-1] = full
        self._loud[:-1] = self._loud[1:]
        self._loud[-1] = loud
        self._level_now = max(self._level_now - LEVEL_DECAY_DB, loud)
        self._level[:-1] = self._level[1:]
        self._level[-1] = self._level_now
        if self.frame % 4 == 0:
            period = self._adopt(self._tempo_period())
            moved = abs(period / self._period - 1.0) > 0.02
            self._period = period
            heard = self.frame - self._song_start + 1
            if self.rescore and moved and self._switched and heard < HISTORY:
                self._rescore(heard - 1)
        self._dp_step(o)
        self._state = self._read(loud)
        return self._state

    @property
    def song_start(self) -> int | None:
        """First frame of the song now playing, or None before the first ``new_song``."""
        return self._song_start if self._told else None

    @property
    def state(self) -> BeatState:
        return self._state

    # ----------------------------------------------------------------- internals
    def _tempo_period(self) -> float:
        """librosa's tempo estimate, run on the past: the Hann-windowed autocorrelation of the
        full-band envelope (the low-band weighting that places beats well picks the wrong
        octave more often), averaged over time, times its log-normal prior around 120 bpm.
        With ``comb``, each candidate period is scored on the mean autocorrelation at 1..comb
        periods (those within half the window), divided by the window's own autocorrelation."""
        t = self.t
        heard = self.frame - self._song_start + 1  # frames of the song now playing
        if self._switched and heard < min(self.min_new, HISTORY):
            return self._period  # too little of a new song yet: the old tempo holds
        n = len(self._env_full)
        span = n if not self._switched or heard >= n else heard
        o = np.zeros(n)
        seg = self._env_full[n - span:]
        o[n - span:] = (seg - seg.mean()) * (self._hann if span == n else np.hanning(span))
        ac = np.fft.irfft(np.abs(np.fft.rfft(o, 2 * n)) ** 2)[:n]
        ac = ac / (ac[0] + 1e-9)
        # the comb acts while a new song's window is short; the steady state is librosa's
        # estimate as it was (on recorded songs the comb there cost beat lock BAS)
        fresh = self._switched and span < n
        if fresh != self._fresh:
            self._ac_smooth, self._fresh = None, fresh
        comb = self.comb if fresh else self.comb_steady
        if comb:  # longer lags than half the window rest on too few pairs of frames
            ac = np.where(np.arange(n) < span // 2, ac / np.maximum(_window_ac(span, n), 1e-3), 0.0)
        keep = 0.9 if fresh else self.ac_keep
        self._ac_smooth = ac if self._ac_smooth is None else keep * self._ac_smooth + (1.0 - keep) * ac
        ac = np.maximum(self._ac_smooth, 0.0)
        if comb:
            lags = t.periods[:, None] * np.arange(1, comb + 1)[None, :]
            use = lags < span // 2
            use[:, 0] = True
            score = (_interp(ac, lags) * use).sum(axis=1) / use.sum(axis=1) * self._prior
        else:
            score = _interp(ac, t.periods) * self._prior
        k = int(np.argmax(score))
        if not self.refine:
            return float(t.periods[k])
        # refine (off by default): at 30 frames/s a fast beat's period falls between two lags,
        # and the interpolated autocorrelation peaks at the whole lag (185 bpm, 9.7 frames,
        # reads as 180 bpm). The metrical level stays the one chosen above; the period is
        # refined within 6 % of it on the comb of its first four multiples. It raised tempo
        # accuracy on the recorded tuning songs (70 -> 78 % within 4 %) but lowered BAS on the
        # recorded test songs (0.532 -> 0.517): docs/experiments/switch-relock.md.
        near = np.flatnonzero(np.abs(t.periods / t.periods[k] - 1.0) <= 0.06)
        comb = np.mean([_interp(ac, t.periods[near] * m) for m in range(1, 5)], axis=0)
        return float(t.periods[near[int(np.argmax(comb))]])

    def _adopt(self, period: float) -> float:
        """The period to run on: ``period``, except while a new song's window is still short
        and the last ``settle`` estimates disagree (then the running one holds)."""
        heard = self.frame - self._song_start + 1
        if not self.settle or not self._switched or heard >= HISTORY or heard < self.min_new:
            return period
        self._estimates = (self._estimates + [period])[-self.settle:]
        if len(self._estimates) == self.settle and max(self._estimates) <= 1.04 * min(self._estimates):
            return period
        return self._period

    def _dp_step(self, o: float) -> None:
        P = self._period
        n = HISTORY
        lo, hi = int(round(2 * P)), max(1, int(round(P / 2)))
        # candidates s = frame - d for d in [hi, lo], i.e. ring positions n-1-d (after the shift)
        d = np.arange(hi, min(lo, n - 1) + 1)
        self._cum[:-1] = self._cum[1:]
        self._link[:-1] = self._link[1:]
        prev = self._cum[n - 1 - d]
        cand = prev - self.tightness * np.log(d / P) ** 2
        k = int(np.argmax(cand))
        if cand[k] > 0.0:
            self._cum[-1] = o + cand[k]
            self._link[-1] = self.frame - int(d[k])
        else:
            self._cum[-1] = o
            self._link[-1] = -1
        if self._cum[-1] > 1e9:  # keep the running sum bounded over hours; argmax is unchanged
            self._cum -= 1e9

    def _rescore(self, n_song: int) -> None:
        """Recompute the DP over the last ``n_song`` frames (the new song's, before this one)
        at the running period. Called before ``_dp_step`` shifts the ring, so ring position
        ``n - 1`` is frame ``self.frame - 1`` while ``_o``'s last entry is this frame. The
        transition penalties are the same for every frame, so they are computed once (the
        loop runs at most 8 s of frames, once per tempo change of a new song)."""
        n = HISTORY
        P = self._period
        lo, hi = int(round(2 * P)), max(1, int(round(P / 2)))
        d = np.arange(hi, min(lo, n - 1) + 1)
        pen = self.tightness * np.log(d / P) ** 2
        cum, link, o = self._cum, self._link, self._o
        first = self.frame - n  # absolute frame of ring position 0
        for j in range(n - n_song, n):
            if j - d[0] < 0:
                cum[j], link[j] = o[j - 1], -1
                continue
            m = d[d <= j] if j < d[-1] else d
            cand = cum[j - m] - pen[: len(m)]
            k = int(np.argmax(cand))
            if cand[k] > 0.0:
                cum[j], link[j] = o[j - 1] + cand[k], first + j - int(m[k])
            else:
                cum[j], link[j] = o[j - 1], -1
        self._beats = []  # the old period's path no longer earns the continuity bonus

    def _backtrace(self) -> list[int]:
        """Beats (absolute frames, oldest first) on the best path ending in the last period."""
        P = self._period
        n = HISTORY
        span = max(1, int(round(P)))
        tail = self._cum[n - span:].copy()
        frames = self.frame - (span - 1 - np.arange(span))
        if self._beats:  # continuity: where the last path's beats fall next scores a bonus, so
            # two near-equal paths (every odd or every even click at half tempo) do not flip
            last = self._beats[-1]
            k = np.round((frames - last) / P)
            tail += 0.5 * ((np.abs(frames - last - k * P) <= 1.5) & (k >= 0))
        end = int(frames[int(np.argmax(tail))])
        beats = [end]
        oldest = self.frame - n + 1
        while True:
            link = int(self._link[n - 1 - (self.frame - beats[-1])])
            if link < 0 or link < oldest:
                break
            beats.append(link)
        return beats[::-1]

    def phase_at(self, frame: int) -> tuple[float, float]:
        """(beat phase in [0, 1), beat period in frames) of ``frame`` on the last backtrace;
        past its last beat the running tempo extrapolates."""
        P = self._period
        # the path's last beat or two near the audio head are not settled yet; a beat counts
        # once 3 frames of audio after it have been heard
        beats = [b + self.offset for b in self._old_beats + self._beats if b <= self.frame - 3]
        prev = [b for b in beats if b <= frame]
        nxt = [b for b in beats if b > frame]
        if prev:
            b0 = prev[-1]
            if nxt:
                b1 = float(nxt[0])
            else:  # extrapolate whole periods past the last beat
                b0 = b0 + P * np.floor((frame - b0) / P)
                b1 = b0 + P
        else:
            b1 = float(nxt[0]) if nxt else frame + P
            b0 = b1 - P
        period = float(max(1.0, b1 - b0))
        return float(((frame - b0) / period) % 1.0), period

    def silent(self, frame: int, n: int, db: float, relative_db: float | None = SILENCE_REL_DB) -> bool:
        """Whether frames ``frame .. frame + n`` (those heard so far) are all below ``db`` (RMS
        dBFS) and, with ``relative_db``, also ``relative_db`` below the song's own level as it
        was at each frame: so a soft passage of a loud song, or a whole song recorded quietly,
        is not silence; digital silence and a mute are (below ``SILENCE_FLOOR_DB`` a frame is
        silent whatever the level, so a song that opens silent after a switch is)."""
        lo = HISTORY - 1 - (self.frame - frame)
        if lo < 0 or lo >= HISTORY:
            return False
        loud = self._loud[lo:lo + n + 1]
        below = loud < db
        if relative_db is not None:
            below &= (loud < self._level[lo:lo + n + 1] - float(relative_db)) | (loud < SILENCE_FLOOR_DB)
        return bool(np.all(below))

    def _read(self, loud: float) -> BeatState:
        shown = self.frame - self.lag
        P = self._period
        beats = self._beats = self._backtrace()
        phase, period = self.phase_at(shown)
        # A beat is reported on the shown frame where the phase wraps (so once per beat, even when
        # a later backtrace moves that beat by a frame).
        beat = bool(phase < self._last_phase - 0.5)
        self._last_phase = phase
        conf = self._confidence(beats)
        return BeatState(shown, phase, beat, 60.0 * FPS / P, period, conf, loud)

    def _confidence(self, beats: list[int]) -> float:
        """Onset at the recent beats over the envelope's mean, mapped to 0..1."""
        n = HISTORY
        recent = [b for b in beats if b > self.frame - 4 * FPS]
        if len(recent) < 2:
            return 0.0
        idx = np.array([n - 1 - (self.frame - b) for b in recent])
        at = float(self._env[idx].mean())
        mean = float(self._env[-4 * FPS:].mean()) + 1e-6
        return float(np.clip((at / mean - 1.0) / 2.0, 0.0, 1.0))


# ----------------------------------------------------------------- as music features
N_CHANNELS = 3  # the tracker as channels of a music encoder's input (``VQPAEConfig.tracker_input``)


def channels(state: BeatState) -> np.ndarray:
    """(cos 2 pi phase, sin 2 pi phase, log2(bpm / 120)) of a tracker state."""
    a = 2.0 * np.pi * state.phase
    return np.array([np.cos(a), np.sin(a), np.log2(max(state.bpm, 1.0) / 120.0)])


def track_channels(audio: np.ndarray, refine: bool = False) -> np.ndarray:
    """(N_CHANNELS, T) tracker channels of frame t read at the audio head (lag 0) for a stream
    from its start, T = ceil(len / HOP) (the last hop zero-padded): frame t hears samples
    [t*HOP, (t+1)*HOP) last, as the music encoder's frame t does. ``refine``: the tracker's."""
    a = np.asarray(audio, dtype=np.float64).ravel()
    T = -(-len(a) // HOP)
    x = np.zeros(T * HOP)
    x[: len(a)] = a
    tr = BeatTracker(lag=0, refine=refine)
    out = np.empty((N_CHANNELS, T))
    for t in range(T):
        out[:, t] = channels(tr.step(x[t * HOP:(t + 1) * HOP]))
    return out


def causal_beat_times(audio: np.ndarray, lag: int, new_song_at: tuple[int, ...] = (),
                      params: dict | None = None) -> np.ndarray:
    """(B,) s: the beats the tracker gives the frames a stream shows ``lag`` frames behind the
    audio head (beat lock's beats, ``core.engine``), for a stream from the audio's start. A beat
    falls where the shown frame's phase wraps, at the time its phase and period there put it
    (the DP's beat frame: whole frames, so a beat of 10.5 frames alternates 10 and 11). For
    training labels that agree with what the live stream will hear
    (``annotate(..., dance_beats="tracker")``); librosa's offline beats stay the reference.
    ``new_song_at``: frames where a new song starts (the engine's ``new_song`` on a switch);
    ``params``: ``BeatTracker`` arguments other than the lag (a variant under study)."""
    if lag < 0:
        raise ValueError(f"lag must be >= 0 frames, got {lag}")
    a = np.asarray(audio, dtype=np.float64).ravel()
    T = len(a) // HOP
    tr = BeatTracker(lag=lag, **(params or {}))
    switches = set(int(f) for f in new_song_at)
    ph = np.full(T, np.nan)
    per = np.full(T, np.nan)
    for t in range(T):
        if t in switches:
            tr.new_song()
        tr.step(a[t * HOP:(t + 1) * HOP])
        if t - lag >= 0:
            ph[t - lag], per[t - lag] = tr.phase_at(t - lag)
    for f in range(max(0, T - lag), T):  # the last frames, read once the audio has ended
        ph[f], per[f] = tr.phase_at(f)
    f = np.flatnonzero(ph[1:] < ph[:-1]) + 1  # the phase wraps: a beat in (f - 1, f]
    times = np.maximum(f - ph[f] * per[f], 0.0)
    # a re-placed beat can wrap the phase twice within a beat; keep one beat per half period
    keep: list[int] = []
    for i in np.argsort(times, kind="stable"):
        if not keep or times[i] - times[keep[-1]] >= 0.5 * per[f[i]]:
            keep.append(int(i))
    return times[keep] / FPS
