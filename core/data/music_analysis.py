"""The offline analysis of a recorded song (non-causal: training labels, not the live path).

``annotate(audio)`` -> :class:`MusicAnalysis`: beats (librosa's ``beat_track`` with its
defaults, the common reference of the recorded-music checks; NOTES.md says why not beat-this /
BeatNet), a beat confidence (how periodic the onset envelope is at the tracked tempo, and how
much stronger onsets are on the beats than between them), downbeats (the bar phase with the
strongest low-frequency onsets), a local tempo per frame, sections (agglomerative segmentation
of beat-synchronous timbre and loudness, cut on downbeats, named by their loudness as the
synthesizer names its sections), silences and a loudness-based energy. A song in which no beat
is found (speech, ambient) gets no beats (the choreographer stands) and a reason.

Each section's move vocabulary comes from what it sounds like (``style_from_hearing``).
``to_annotations`` and ``analyze_audio`` give the choreographer's view of the analysis
(``core.data.choreo.Annotations``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.data.choreo import Annotations, BeatGrid
from core.data.synth import FPS, HOP, SECTION_INDEX, SR, STYLE_INDEX, STYLE_NAMES

SILENCE_DB = -40.0  # below the song's peak loudness
MIN_SILENCE_S = 0.4
# Beat confidence (see ``beat_confidence``); calibrated on the synthesized corpus (all beat)
# and on noise, ambient pads and speech-like bursts (none), docs/experiments/recorded_music.md.
MIN_BEATS = 8
MIN_PULSE = 0.19
MIN_SALIENCE = 1.15
DANCE_BEATS = ("offline", "tracker", "steady")
STEADY_HALF = 4  # beats on either side of the line a steady grid fits


@dataclass
class MusicAnalysis(BeatGrid):
    """Offline annotations of one recording (frames at 30 fps)."""

    frames: int
    bpm: float
    beat_times: np.ndarray  # (B,) s; empty when no beat was found
    beat_in_bar: np.ndarray  # (B,) 0 on downbeats
    meter: int
    tempo: np.ndarray  # (T,) local bpm, 0 outside the beat grid and in silence
    energy: np.ndarray  # (T,) 0..1 loudness
    loudness_db: np.ndarray  # (T,) dB re the song's peak
    silence: np.ndarray  # (K, 2) [start, end) frames
    sections: list[dict[str, Any]]  # start, end (frames), name, energy, style
    section: np.ndarray  # (T,) index into SECTIONS
    style: np.ndarray  # (T,) index into STYLE_NAMES, -1 in silence
    confidence: dict[str, float]
    has_beat: bool
    reason: str = ""  # why there is no beat
    tracker: str = "librosa.beat.beat_track (defaults)"
    extra: dict[str, Any] = field(default_factory=dict)

    def beat_style(self) -> list[str]:
        f = np.clip(self.beats, 0, max(self.frames - 1, 0))
        return [STYLE_NAMES[int(s)] if s >= 0 else "house" for s in self.style[f]] if self.frames else []


def beat_confidence(onset_env: np.ndarray, beat_frames: np.ndarray, fps: float) -> dict[str, float]:
    """How much of a beat there is. ``pulse``: the highest autocorrelation (normalised by lag 0)
    of the onset envelope, less its 1 s moving average (slow swells are not a beat), at a lag
    of one beat between 50 and 200 bpm: ~0.3-0.9 for music with a beat, near 0 for noise and
    ~0.1 for speech. ``salience``: mean onset strength on the tracked beats over its mean
    everywhere (1 = the beats are no stronger than anything else). ``regularity``: 1 - the
    coefficient of variation of the beat intervals."""
    from scipy.ndimage import uniform_filter1d

    env = np.asarray(onset_env, dtype=np.float64)
    out = {"pulse": 0.0, "salience": 0.0, "regularity": 0.0}
    lo, hi = int(np.floor(60.0 / 200.0 * fps)), int(np.ceil(60.0 / 50.0 * fps))
    if len(env) < 4 * hi or len(beat_frames) < 3:
        return out
    x = env - uniform_filter1d(env, size=int(round(fps)), mode="nearest")
    x = x - x.mean()
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(spec * np.conj(spec))[:n]
    if ac[0] <= 0:
        return out
    ac = ac / ac[0] * n / np.maximum(n - np.arange(n), 1)  # unbiased: long lags see fewer pairs
    b = np.clip(np.asarray(beat_frames, dtype=np.int64), 0, len(env) - 1)
    iv = np.diff(b).astype(np.float64)
    out["pulse"] = round(float(ac[lo:hi + 1].max()), 4)
    out["salience"] = round(float(env[b].mean() / max(env.mean(), 1e-9)), 4)
    out["regularity"] = round(float(1.0 - iv.std() / max(iv.mean(), 1e-9)), 4) if len(iv) else 0.0
    return out


def check_dance_beats(dance_beats: str, lag: int | None) -> None:
    """A clear error for a ``dance_beats`` that ``annotate`` does not know, or a tracker without its lag."""
    if dance_beats not in DANCE_BEATS:
        raise ValueError(f"dance_beats must be one of {DANCE_BEATS}, got {dance_beats!r}")
    if dance_beats != "offline" and lag is None:
        raise ValueError(f"dance_beats={dance_beats!r} needs the lag (frames) the tracker's beats are read at")


def steady_beat_grid(times: np.ndarray, half: int = STEADY_HALF) -> np.ndarray:
    """(B,) s: beats on a steady grid, each moved onto the line fitted through it and its
    ``half`` neighbours on either side (a grid cut where an interval is over 1.8 times the local
    median: a gap, not a beat). For the causal tracker's beats as dance labels: its re-placed
    beats (one interval in 23 under three quarters of its neighbours') and whole-frame intervals
    (a 10.5-frame beat alternating 10 and 11) would squeeze a move into a short beat; the line
    keeps its metrical level and, but for the re-placements, its phase."""
    from scipy.ndimage import median_filter

    b = np.sort(np.asarray(times, dtype=np.float64).ravel())
    if len(b) < 3:
        return b
    iv = np.diff(b)
    cut = np.flatnonzero(iv > 1.8 * median_filter(iv, size=9, mode="nearest")) + 1
    out = b.copy()
    for seg in np.split(np.arange(len(b)), cut):
        for k in range(len(seg)):
            w = seg[max(0, k - half):k + half + 1]
            if len(w) >= 3:
                out[seg[k]] = np.polyval(np.polyfit(w, b[w], 1), seg[k])
    return out


def annotate(audio: np.ndarray, sr: int = SR, meter: int = 4, dance_beats: str = "offline",
             lag: int | None = None) -> MusicAnalysis:
    """Offline annotations of a recording (mono float32; resampled to SR if ``sr`` differs).

    ``dance_beats``: the beats everything else is laid on (downbeats, local tempo, sections, the
    choreographer's dance): ``"offline"``, librosa's; ``"tracker"``, the causal beat tracker's
    as the live stream's beat lock hears them (``causal_beat_times`` read ``lag`` frames behind
    the audio head: the engine's latency, ``core.eval.recorded.tracker_lag``); ``"steady"``, the
    tracker's on a steady grid (``steady_beat_grid``),
    so that a training clip's dance agrees with the beat a causal music encoder can hear. Whether
    the song has a beat at all is librosa's call either way."""
    check_dance_beats(dance_beats, lag)
    import librosa
    from scipy.ndimage import gaussian_filter1d, median_filter

    y = np.asarray(audio, dtype=np.float32)
    if y.ndim != 1:
        raise ValueError(f"annotate needs mono audio (N,), got shape {y.shape}")
    if sr != SR:
        y = librosa.resample(y, orig_sr=sr, target_sr=SR).astype(np.float32)
    T = len(y) // HOP
    if T < 2 * FPS:
        raise ValueError(f"the recording is too short to annotate ({len(y) / SR:.2f} s < 2 s)")
    y = y[: T * HOP]
    if not np.all(np.isfinite(y)):
        raise ValueError("the recording contains NaN or infinite samples")
    rms = librosa.feature.rms(y=y, frame_length=2048, hop_length=HOP, center=True)[0][:T]
    rms = np.pad(rms, (0, max(0, T - len(rms))))
    peak = float(rms.max())
    loud = 20 * np.log10(np.maximum(rms, 1e-7) / max(peak, 1e-7))
    quiet = (loud < SILENCE_DB) | (rms < 1e-4)
    silence = _runs(quiet, int(MIN_SILENCE_S * FPS))
    sil_mask = np.zeros(T, bool)
    for a, b in silence:
        sil_mask[a:b] = True
    # beats: librosa's offline tracker, defaults (its own 512-sample hop)
    env = librosa.onset.onset_strength(y=y, sr=SR)
    tempo, bt = librosa.beat.beat_track(onset_envelope=env, sr=SR, units="time")
    bpm = float(np.atleast_1d(tempo)[0])
    bt = np.asarray(bt, dtype=np.float64)

    def outside_silence(times: np.ndarray) -> np.ndarray:
        return times[~sil_mask[np.clip(np.round(times * FPS).astype(np.int64), 0, T - 1)]] if len(times) else times

    bt = outside_silence(bt)
    env_fps = SR / 512.0
    conf = beat_confidence(env, np.round(bt * env_fps).astype(np.int64), env_fps)
    music_frames = int((~sil_mask).sum())
    reason = ""
    if music_frames < 2 * FPS:
        reason = "silent (less than 2 s above -40 dB)"
    elif len(bt) < MIN_BEATS:
        reason = f"the tracker found {len(bt)} beats (< {MIN_BEATS})"
    elif conf["pulse"] < MIN_PULSE:
        reason = f"no periodic pulse (onset autocorrelation {conf['pulse']:.2f} < {MIN_PULSE} at any beat period)"
    elif conf["salience"] < MIN_SALIENCE:
        reason = f"the tracked beats are no stronger than the rest (salience {conf['salience']:.2f} < {MIN_SALIENCE})"
    has_beat = not reason
    tracker, offline_bt = "librosa.beat.beat_track (defaults)", None
    if not has_beat:
        bt = np.zeros(0)
    elif dance_beats != "offline":
        from core.audio.beat_tracker import causal_beat_times

        offline_bt, bt = bt, outside_silence(causal_beat_times(y, lag))
        tracker = f"core.audio.beat_tracker.causal_beat_times (lag {lag} frames)"
        if dance_beats == "steady":
            bt = steady_beat_grid(bt)
            tracker += f", on a steady grid (a line through +-{STEADY_HALF} beats)"
    # downbeats: the bar phase whose beats carry the strongest low-frequency onsets
    low = librosa.onset.onset_strength(y=y, sr=SR, hop_length=HOP, fmax=250, n_mels=32)
    low = np.pad(low, (0, max(0, T - len(low))))[:T]
    bfr = np.clip(np.round(bt * FPS).astype(np.int64), 0, T - 1)
    k0 = int(np.argmax([low[bfr[k::meter]].mean() if len(bfr[k::meter]) else 0.0 for k in range(meter)])) if len(bt) else 0
    bib = ((np.arange(len(bt)) - k0) % meter).astype(np.int64)
    # local tempo: median of the nearest 8 beat intervals, held between beats
    tempo_f = np.zeros(T, np.float32)
    if len(bt) >= 3:
        iv = np.diff(bt)
        loc = 60.0 / median_filter(iv, size=min(9, len(iv) | 1), mode="nearest")
        for j in range(len(iv)):
            a, b = int(round(bt[j] * FPS)), int(round(bt[j + 1] * FPS))
            if b - a <= int(2.5 * np.median(iv) * FPS):  # not across a gap in the grid
                tempo_f[a:b] = loc[j]
        tempo_f[sil_mask] = 0.0
    # energy: loudness between the song's 10th and 95th percentile of non-silent frames
    ok = ~sil_mask
    lo, hi = np.percentile(loud[ok], [10, 95]) if ok.any() else (-60.0, 0.0)
    energy = np.clip((gaussian_filter1d(loud, 3.0) - lo) / max(hi - lo, 1e-3), 0.0, 1.0)
    energy[sil_mask] = 0.0
    # sections
    sections = _sections(y, T, bt, bib, energy, sil_mask, has_beat)
    section = np.zeros(T, np.int8)
    style = np.full(T, -1, np.int8)
    percuss = conf["salience"]
    for s in sections:
        a, b = s["start"], s["end"]
        section[a:b] = SECTION_INDEX[s["name"]]
        t_here = tempo_f[a:b][tempo_f[a:b] > 0]
        s_bpm = float(np.median(t_here)) if len(t_here) else bpm
        s["bpm"] = round(s_bpm, 2)
        if s["name"] != "silence":
            s["style"] = style_from_hearing(s_bpm if has_beat else 0.0, s["energy"], percuss)
            style[a:b] = STYLE_INDEX[s["style"]]
    section[sil_mask] = SECTION_INDEX["silence"]
    style[sil_mask] = -1
    return MusicAnalysis(frames=T, bpm=round(bpm, 2) if has_beat else 0.0, beat_times=bt, beat_in_bar=bib,
                         meter=meter, tempo=tempo_f, energy=energy.astype(np.float32),
                         loudness_db=loud.astype(np.float32), silence=silence, sections=sections,
                         section=section, style=style, confidence=conf, has_beat=has_beat, reason=reason,
                         tracker=tracker, extra={"tracker_bpm": round(bpm, 2),
                                                 **({} if offline_bt is None else {"offline_beat_times": offline_bt})})


def _sections(y: np.ndarray, T: int, bt: np.ndarray, bib: np.ndarray, energy: np.ndarray, sil: np.ndarray,
              has_beat: bool) -> list[dict[str, Any]]:
    """Sections: agglomerative segmentation of per-bar timbre (MFCC) and loudness, one section
    per ~20 s; boundaries on downbeats (or every 2 s without a beat), silences their own
    sections. Named by loudness: the loud ones "drop", a rise into one "build", a quiet one in
    the middle "breakdown", the first and last "intro"/"outro" when quieter, the rest "verse"."""
    import librosa

    if has_beat and (bib == 0).sum() >= 4:
        cuts = np.unique(np.r_[0, np.round(bt[bib == 0] * FPS).astype(np.int64), T])
    else:
        cuts = np.unique(np.r_[np.arange(0, T, 2 * FPS), T])
    cuts = cuts[(cuts >= 0) & (cuts <= T)]
    mf = librosa.feature.mfcc(y=y, sr=SR, hop_length=HOP, n_mfcc=13)[:, :T]
    feats = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        seg = mf[:, a:max(b, a + 1)]
        feats.append(np.r_[seg.mean(1), 8.0 * energy[a:max(b, a + 1)].mean()])
    F = np.asarray(feats).T
    F = (F - F.mean(1, keepdims=True)) / (F.std(1, keepdims=True) + 1e-6)
    k = int(np.clip(round(T / FPS / 20.0), 1, min(12, F.shape[1])))
    bounds = [0] if k == 1 else list(librosa.segment.agglomerative(F, k))
    starts = sorted({int(cuts[i]) for i in bounds} | {0})
    ends = starts[1:] + [T]
    # silences split sections and are sections of their own
    pieces: list[tuple[int, int, bool]] = []
    for a, b in zip(starts, ends):
        i = a
        while i < b:
            j = i
            while j < b and sil[j] == sil[i]:
                j += 1
            pieces.append((i, j, bool(sil[i])))
            i = j
    pieces = [p for p in pieces if p[1] > p[0]]
    e_mean = [float(energy[a:b].mean()) for a, b, _ in pieces]
    music_e = [e for e, p in zip(e_mean, pieces) if not p[2]]
    hi = np.percentile(music_e, 70) if music_e else 1.0
    med = np.median(music_e) if music_e else 0.5
    out = []
    n = len(pieces)
    for i, ((a, b, is_sil), e) in enumerate(zip(pieces, e_mean)):
        if is_sil:
            name = "silence"
        elif e >= hi and e > 0.45:
            name = "drop"
        elif i + 1 < n and not pieces[i + 1][2] and e_mean[i + 1] >= hi and energy[a:b][-FPS:].mean() > e + 0.03:
            name = "build"
        elif i == 0 and e < med:
            name = "intro"
        elif i == n - 1 and e < med:
            name = "outro"
        elif e < 0.6 * med:
            name = "breakdown"
        else:
            name = "verse"
        out.append({"start": int(a), "end": int(b), "name": name, "energy": round(e, 4)})
    return out


def _runs(mask: np.ndarray, min_len: int) -> np.ndarray:
    out, i, T = [], 0, len(mask)
    while i < T:
        if mask[i]:
            j = i
            while j < T and mask[j]:
                j += 1
            if j - i >= min_len:
                out.append((i, j))
            i = j
        else:
            i += 1
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def to_annotations(an: MusicAnalysis) -> Annotations:
    """The choreographer's view of an analysis (``core.data.choreo.Annotations``)."""
    return Annotations(frames=an.frames, beat_times=an.beat_times.copy(), beat_in_bar=an.beat_in_bar.copy(),
                       meter=np.full(len(an.beat_times), an.meter, dtype=np.int64), beat_style=an.beat_style(),
                       energy=an.energy.astype(np.float64), silence=an.silence.copy(), tempo=an.tempo.copy(),
                       source="recorded", extra={"bpm": an.bpm, "has_beat": an.has_beat})




def analyze_audio(audio: np.ndarray, sr: int = SR, meter: int = 4) -> Annotations:
    """Annotations of a real track, offline: ``annotate`` (librosa's beat
    tracker, downbeats, sections, silences, loudness energy), with the style of each section
    chosen from what it sounds like (``style_from_hearing``). A track without a beat gets no
    beats (the dancer stands); ``extra`` says why."""
    y = np.asarray(audio, dtype=np.float32)
    if y.ndim > 1:
        y = y.mean(axis=-1) if y.shape[-1] <= 8 else y.mean(axis=0)
    an = annotate(y, sr, meter)
    ann = to_annotations(an)
    ann.source = "librosa"
    styles = [s["style"] for s in an.sections if s.get("style")]
    ann.extra.update(bpm=an.bpm, style_guess=max(set(styles), key=styles.count) if styles else "ballad",
                     no_beat_reason=an.reason, sections=an.sections)
    return ann


def style_from_hearing(bpm: float, energy: float, percussive: float) -> str:
    """The move vocabulary for a stretch of recorded music, from what it sounds like: its tempo
    (bpm; 0 = no beat), its loudness within the song (``energy`` 0..1) and how strongly its beats
    stand out of the onsets (``percussive``: beat salience, ~1 for none, 2+ for a drum kit).
    Quiet or beatless stretches get the calm vocabulary; a clear steady beat at club tempo the
    house one; fast music dnb (danced in half time, ``core.data.choreo.HALF_TIME_BPM``)."""
    if bpm <= 0 or bpm < 80 or (energy < 0.3 and percussive < 1.6):
        return "ballad"
    if bpm < 106:
        return "hiphop" if energy >= 0.45 or percussive >= 1.6 else "reggaeton"
    if bpm < 135:
        return "house" if percussive >= 1.5 else "breakbeat"
    if bpm < 150:
        return "breakbeat"
    return "dnb"

