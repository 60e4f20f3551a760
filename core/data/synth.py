"""The project's music synthesizer: full tracks with ground-truth annotations.

A track is a list of segments (music in one style and tempo, or silence). Each music
segment is a section (intro, verse, build, drop, breakdown, outro) with an energy level;
the boundaries between segments are where the transitions happen: a tempo change, a
style change, a drop, a cut to silence. Drums, bass, chords/pads and a lead are rendered
with numpy (impulse trains convolved with one-shots; notes as short vectorised tones).

Every track carries its ground truth: beat and downbeat times (seconds and 30 fps frame
indices), tempo, meter, style, section and energy per frame, silence intervals [start, end)
in frames and a list of transition events. Beats are made audible on purpose: a kick or a
snare (or, in a waltz, the "oom" and the "pah-pah") sits on every beat instant, so an
offline beat tracker finds them.

>>> tr = synthesize_track(3, seconds=20)
>>> tr.audio.shape == (20 * SR,), tr.beats[:3]
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy.signal import fftconvolve

try:  # the audio room owns these; the fallback keeps this module standalone
    from core.audio import HOP, SR  # type: ignore
except Exception:  # pragma: no cover - depends on what else is installed
    SR, HOP = 22050, 735
from core.timebase import FPS
assert SR == HOP * FPS

SECTIONS: tuple[str, ...] = ("silence", "intro", "verse", "build", "drop", "breakdown", "outro")
SECTION_INDEX = {s: i for i, s in enumerate(SECTIONS)}
# Nominal energy (0..1) of each section; a build ramps from its first to its second value.
SECTION_ENERGY = {"intro": (0.3, 0.3), "verse": (0.55, 0.55), "build": (0.5, 0.85), "drop": (0.95, 0.95),
                  "breakdown": (0.25, 0.25), "outro": (0.4, 0.35), "silence": (0.0, 0.0)}


@dataclass(frozen=True)
class Style:
    """Groove of one style: tempo range, meter, swing and one bar of each drum part (in beats)."""

    name: str
    bpm: tuple[float, float]
    meter: int
    swing: float  # where the off-8th falls inside a beat (0.5 straight, ~0.62 swung)
    kick: tuple[float, ...]
    snare: tuple[float, ...]
    clap: tuple[float, ...]
    hat: tuple[float, ...]
    open_hat: tuple[float, ...]
    bass: tuple[float, ...]
    bass_len: float  # beats
    chord_hits: tuple[float, ...]  # chord stabs (empty: a sustained pad per bar)
    kick_tone: tuple[float, float, float]  # start Hz, end Hz, decay s
    mode: str  # "minor" | "major"
    drum_gain: float = 1.0
    lead_density: float = 0.5
    snare_gain: float = 0.55


STYLES: dict[str, Style] = {s.name: s for s in (
    Style("house", (118, 128), 4, 0.5, (0, 1, 2, 3), (), (1, 3), (0, .5, 1, 1.5, 2, 2.5, 3, 3.5), (.5, 1.5, 2.5, 3.5),
          (.5, 1.5, 2.5, 3.5), 0.4, (), (150, 48, 0.32), "minor", 1.0, 0.5),
    Style("hiphop", (85, 100), 4, 0.62, (0, 2, 2.5), (1, 3), (), (0, .5, 1, 1.5, 2, 2.5, 3, 3.5), (),
          (0, 2, 2.5), 0.8, (), (120, 42, 0.3), "minor", 1.0, 0.35, 0.9),
    Style("dnb", (160, 175), 4, 0.5, (0, 2.5), (1, 3), (), (0, .5, 1, 1.5, 2, 2.5, 3, 3.5), (),
          (0, 2.5), 1.2, (), (170, 52, 0.22), "minor", 1.0, 0.4),
    Style("waltz", (84, 108), 3, 0.5, (0,), (), (), (1, 2), (), (0,), 0.9, (1, 2), (110, 50, 0.3), "major", 0.7, 0.6),
    Style("ballad", (60, 78), 4, 0.5, (0, 2), (1, 3), (), (0, 1, 2, 3), (), (0, 2), 1.8, (0, 1, 2, 3),
          (100, 45, 0.35), "major", 0.55, 0.4),
    Style("breakbeat", (125, 140), 4, 0.5, (0, 1.75, 2.5), (1, 3), (), (0, .5, 1, 1.5, 2, 2.5, 3, 3.5), (3.5,),
          (0, 1.75, 2.5), 0.5, (), (140, 50, 0.28), "minor", 1.0, 0.45),
    Style("reggaeton", (88, 100), 4, 0.5, (0, 1, 2, 3), (.75, 1.5, 2.75, 3.5), (), (0, .5, 1, 1.5, 2, 2.5, 3, 3.5), (),
          (0, 1, 2, 3), 0.5, (), (130, 45, 0.3), "minor", 1.0, 0.4, 0.25),
)}
STYLE_NAMES: tuple[str, ...] = tuple(STYLES)
STYLE_INDEX = {s: i for i, s in enumerate(STYLE_NAMES)}
SCALES = {"minor": (0, 2, 3, 5, 7, 8, 10), "major": (0, 2, 4, 5, 7, 9, 11)}
PROGRESSIONS = {"minor": ((0, 5, 2, 6), (0, 3, 4, 0), (0, 6, 5, 6), (0, 2, 3, 4)),
                "major": ((0, 4, 5, 3), (0, 3, 4, 4), (0, 5, 3, 4), (0, 3, 0, 4))}


@dataclass
class Segment:
    """A stretch of a track: music (one style, tempo, section) or silence."""

    kind: str  # "music" | "silence"
    seconds: float = 0.0  # silence length (music: derived from beats and bpm)
    style: str = ""
    bpm: float = 0.0
    beats: int = 0
    section: str = "silence"
    energy: tuple[float, float] = (0.0, 0.0)

    def duration(self) -> float:
        return self.beats * 60.0 / self.bpm if self.kind == "music" else self.seconds


@dataclass
class TrackSpec:
    """Everything that defines a track; ``synthesize_track(spec)`` renders it."""

    seed: int
    seconds: float
    segments: list[Segment]
    key: int = 45  # MIDI note of the tonic (bass octave)
    progression: int = 0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return d


@dataclass
class Track:
    """A rendered track and its ground truth (frames are 30 fps; frame t = samples [t*HOP, (t+1)*HOP))."""

    audio: np.ndarray  # (N,) float32 mono at SR
    sr: int
    spec: TrackSpec
    beat_times: np.ndarray  # (B,) float64 seconds
    downbeat_times: np.ndarray  # (D,) float64 seconds
    beats: np.ndarray  # (B,) int64 frames
    downbeats: np.ndarray  # (D,) int64 frames
    beat_in_bar: np.ndarray  # (B,) int64, 0 = downbeat
    tempo: np.ndarray  # (T,) float32 bpm, 0 in silence
    meter: np.ndarray  # (T,) int8 beats per bar, 0 in silence
    style: np.ndarray  # (T,) int8 index into STYLE_NAMES, -1 in silence
    section: np.ndarray  # (T,) int8 index into SECTIONS
    energy: np.ndarray  # (T,) float32 0..1
    silence: np.ndarray  # (K, 2) int64 [start, end) frames
    events: list[dict[str, Any]] = field(default_factory=list)

    @property
    def seconds(self) -> float:
        return len(self.audio) / self.sr

    @property
    def frames(self) -> int:
        return len(self.tempo)

    @property
    def main_style(self) -> str:
        s = self.style[self.style >= 0]
        if len(s) == 0:
            return self.spec.segments[0].style or "house"
        return STYLE_NAMES[int(np.bincount(s).argmax())]

    @property
    def bpm(self) -> float:
        t = self.tempo[self.tempo > 0]
        return float(np.median(t)) if len(t) else 0.0


# --------------------------------------------------------------------------- track specs

_SECTION_PLAN = (("intro", (2, 4)), ("verse", (4, 8)), ("build", (2, 4)), ("drop", (4, 8)),
                 ("breakdown", (2, 4)), ("verse", (4, 4)), ("build", (2, 2)), ("drop", (4, 8)), ("outro", (2, 4)))


def _silence_seconds(rng: np.random.Generator) -> float:
    """A gap's length: half are short breaks (0.8-3 s), half long pauses (3-9 s). The long ones
    matter: a music window of a few seconds that holds nothing but silence (what the model hears
    when a user mutes) must occur in training, or a long mute is out of distribution and the
    model starts dancing again after a few seconds."""
    lo, hi = (0.8, 3.0) if rng.random() < 0.5 else (3.0, 9.0)
    return float(np.round(rng.uniform(lo, hi), 2))


def random_spec(seed: int, seconds: float = 30.0, style: str | None = None, *, p_tempo: float = 0.12,
                p_style: float = 0.1, p_silence: float = 0.12, p_cut: float = 0.08) -> TrackSpec:
    """A random track of ``seconds``: sections of one style with occasional tempo changes,
    style changes and gaps of silence (some cut in the middle of a bar)."""
    rng = np.random.default_rng([int(seed), 0x5EED])
    style = style or STYLE_NAMES[int(rng.integers(len(STYLE_NAMES)))]
    if style not in STYLES:
        raise ValueError(f"unknown style '{style}' (known: {', '.join(STYLE_NAMES)})")
    bpm = float(np.round(rng.uniform(*STYLES[style].bpm), 1))
    segs: list[Segment] = []
    total = 0.0
    i = int(rng.integers(0, 4))  # start somewhere in the song, not always at the intro
    while total < seconds:
        name, (lo, hi) = _SECTION_PLAN[i % len(_SECTION_PLAN)]
        i += 1
        meter = STYLES[style].meter
        bars = int(rng.integers(lo, hi + 1))
        e0, e1 = SECTION_ENERGY[name]
        jit = float(rng.uniform(-0.05, 0.05))
        seg = Segment("music", style=style, bpm=bpm, beats=bars * meter, section=name,
                      energy=(float(np.clip(e0 + jit, 0.1, 1)), float(np.clip(e1 + jit, 0.1, 1))))
        if segs and rng.random() < p_cut:  # abrupt cut to silence after a random beat
            seg.beats = int(rng.integers(meter + 1, seg.beats + 1))
            segs.append(seg)
            segs.append(Segment("silence", seconds=_silence_seconds(rng)))
        else:
            segs.append(seg)
        total = sum(s.duration() for s in segs)
        if total >= seconds:
            break
        u = rng.random()
        if u < p_silence and segs[-1].kind == "music":
            segs.append(Segment("silence", seconds=_silence_seconds(rng)))
        elif u < p_silence + p_tempo:
            lo_b, hi_b = STYLES[style].bpm
            new = bpm * float(rng.choice([0.8, 0.88, 1.12, 1.25]))
            bpm = float(np.round(np.clip(new, max(60, lo_b * 0.8), min(180, hi_b * 1.2)), 1))
        elif u < p_silence + p_tempo + p_style:
            others = [s for s in STYLE_NAMES if s != style]
            style = others[int(rng.integers(len(others)))]
            bpm = float(np.round(rng.uniform(*STYLES[style].bpm), 1))
        total = sum(s.duration() for s in segs)
    mode = STYLES[segs[0].style].mode
    return TrackSpec(seed=int(seed), seconds=float(seconds), segments=segs, key=int(rng.integers(40, 48)),
                     progression=int(rng.integers(len(PROGRESSIONS[mode]))))


def spec_from_plan(seed: int, seconds: float, plan: list[tuple], key: int = 45, progression: int = 0) -> TrackSpec:
    """A spec from an explicit plan: items ``("silence", secs)`` or
    ``(style, bpm, bars, section)`` (bars may be fractional to cut mid-bar)."""
    segs = []
    for item in plan:
        if item[0] == "silence":
            segs.append(Segment("silence", seconds=float(item[1])))
        else:
            style, bpm, bars, section = item
            e0, e1 = SECTION_ENERGY[section]
            segs.append(Segment("music", style=style, bpm=float(bpm), beats=int(round(bars * STYLES[style].meter)),
                                section=section, energy=(e0, e1)))
    return TrackSpec(seed=int(seed), seconds=float(seconds), segments=segs, key=key, progression=progression)


# --------------------------------------------------------------------------- sounds

def _kick(f0: float, f1: float, decay: float, rng) -> np.ndarray:
    n = int(SR * min(0.5, decay * 2.2))
    t = np.arange(n) / SR
    f = f1 + (f0 - f1) * np.exp(-t / 0.035)
    ph = 2 * np.pi * np.cumsum(f) / SR
    body = np.sin(ph) * np.exp(-t / decay)
    click = rng.standard_normal(n) * np.exp(-t / 0.002) * 0.5
    return (body + click).astype(np.float64)


def _noise(n: int, rng, hp: int = 1) -> np.ndarray:
    x = rng.standard_normal(n + hp)
    for _ in range(hp):  # first differences: a crude high-pass
        x = np.diff(x)
    return x / (np.abs(x).max() + 1e-9)


def _snare(rng, tone: float = 190.0) -> np.ndarray:
    n = int(SR * 0.25)
    t = np.arange(n) / SR
    return 0.5 * np.sin(2 * np.pi * tone * t) * np.exp(-t / 0.05) + 0.8 * _noise(n, rng, 1) * np.exp(-t / 0.09)


def _clap(rng) -> np.ndarray:
    n = int(SR * 0.3)
    t = np.arange(n) / SR
    env = np.exp(-t / 0.12)
    for k in range(3):
        env += 1.5 * np.exp(-np.maximum(t - 0.01 * k, 0) / 0.004) * (t >= 0.01 * k)
    return _noise(n, rng, 2) * env / 3


def _hat(rng, decay: float) -> np.ndarray:
    n = int(SR * decay * 5)
    t = np.arange(n) / SR
    return _noise(n, rng, 3) * np.exp(-t / decay)


def _midi_hz(m: np.ndarray | float) -> np.ndarray:
    return 440.0 * 2.0 ** ((np.asarray(m, dtype=np.float64) - 69.0) / 12.0)


def _tone(freqs, dur: float, harm: tuple[float, ...], attack: float, decay: float, detune: float = 0.0) -> np.ndarray:
    """Sum of notes (one or several frequencies), with harmonics and an attack/decay envelope."""
    n = max(int(SR * dur), 16)
    t = np.arange(n) / SR
    out = np.zeros(n)
    for f in np.atleast_1d(freqs):
        for k, a in enumerate(harm, start=1):
            out += a * np.sin(2 * np.pi * f * k * t)
            if detune:
                out += a * np.sin(2 * np.pi * f * k * (1 + detune) * t)
    env = (1 - np.exp(-t / attack)) * np.exp(-t / decay)
    rel = min(n, int(0.01 * SR))
    env[-rel:] *= np.linspace(1, 0, rel)
    return out * env


def _add(buf: np.ndarray, start: int, x: np.ndarray, gain: float = 1.0) -> None:
    if start >= len(buf) or start + len(x) <= 0:
        return
    s0 = max(start, 0)
    e = min(len(buf), start + len(x))
    buf[s0:e] += gain * x[s0 - start:e - start]


def _swung(pos: float, swing: float) -> float:
    b = np.floor(pos)
    f = pos - b
    if abs(f - 0.5) < 1e-6:
        f = swing
    elif abs(f - 0.25) < 1e-6:
        f = swing / 2
    elif abs(f - 0.75) < 1e-6:
        f = swing + (1 - swing) / 2
    return float(b + f)


# --------------------------------------------------------------------------- rendering

def synthesize_track(spec: TrackSpec | int, seconds: float = 30.0, style: str | None = None) -> Track:
    """Render a track from a spec (or from a seed, via ``random_spec``); ``seconds`` is exact
    (rounded to whole 30 fps frames)."""
    if not isinstance(spec, TrackSpec):
        spec = random_spec(int(spec), seconds, style)
    T = int(round(spec.seconds * FPS))
    N = T * HOP
    rng = np.random.default_rng([spec.seed, 0xA0D10])
    tail = SR * 3
    mix = np.zeros(N + tail)
    # one-shots per style (kits differ by style)
    kits = {}
    for name, st in STYLES.items():
        krng = np.random.default_rng([spec.seed, STYLE_INDEX[name], 7])
        kits[name] = {"kick": _kick(*st.kick_tone, krng), "snare": _snare(krng, 170 + 40 * krng.random()),
                      "clap": _clap(krng), "hat": _hat(krng, 0.012), "open": _hat(krng, 0.07)}
    mode_scale = SCALES
    tempo = np.zeros(T, np.float32)
    meter = np.zeros(T, np.int8)
    style_f = np.full(T, -1, np.int8)
    section = np.zeros(T, np.int8)
    energy = np.zeros(T, np.float32)
    beat_times, beat_in_bar, silence, events = [], [], [], []
    lead_motif = rng.integers(0, 7, size=16)  # scale degrees, 2 bars of 8ths
    lead_on = rng.random(16)
    t0 = 0.0
    prev: Segment | None = None
    for si, seg in enumerate(spec.segments):
        if t0 >= spec.seconds:
            break
        dur = seg.duration()
        f0, f1 = int(round(t0 * FPS)), min(T, int(round((t0 + dur) * FPS)))
        if prev is not None:
            ev = _event(prev, seg, t0)
            if ev:
                events.append(ev)
        if seg.kind == "silence":
            silence.append((f0, f1))
            section[f0:f1] = SECTION_INDEX["silence"]
            prev, t0 = seg, t0 + dur
            continue
        st = STYLES[seg.style]
        spb = 60.0 / seg.bpm
        tempo[f0:f1], meter[f0:f1], style_f[f0:f1] = seg.bpm, st.meter, STYLE_INDEX[seg.style]
        section[f0:f1] = SECTION_INDEX[seg.section]
        energy[f0:f1] = np.linspace(seg.energy[0], seg.energy[1], max(f1 - f0, 1))[: f1 - f0]
        for k in range(seg.beats):
            beat_times.append(t0 + k * spb)
            beat_in_bar.append(k % st.meter)
        _render_segment(mix, seg, st, t0, spb, kits[seg.style], spec, rng, lead_motif, lead_on, mode_scale)
        prev, t0 = seg, t0 + dur
    audio = mix[:N]
    for a, b in silence:  # cuts to silence are hard cuts
        audio[a * HOP:b * HOP] = 0.0
    peak = np.abs(audio).max()
    if peak > 0:
        audio = np.tanh(1.2 * audio / peak) / np.tanh(1.2) * 0.89
    bt = np.asarray(beat_times, dtype=np.float64)
    keep = bt < N / SR - 1e-9
    bt, bib = bt[keep], np.asarray(beat_in_bar, dtype=np.int64)[keep]
    db = bt[bib == 0]
    events = [e for e in events if e["time"] < spec.seconds]
    return Track(audio=audio.astype(np.float32), sr=SR, spec=spec, beat_times=bt, downbeat_times=db,
                 beats=np.round(bt * FPS).astype(np.int64), downbeats=np.round(db * FPS).astype(np.int64),
                 beat_in_bar=bib, tempo=tempo, meter=meter, style=style_f, section=section, energy=energy,
                 silence=np.asarray(silence, dtype=np.int64).reshape(-1, 2), events=events)


def _event(prev: Segment, seg: Segment, t: float) -> dict[str, Any] | None:
    base = {"time": round(float(t), 4), "frame": int(round(t * FPS))}
    if seg.kind == "silence":
        return {**base, "type": "silence"} if prev.kind == "music" else None
    if prev.kind == "silence":
        return {**base, "type": "resume", "style": seg.style, "bpm": seg.bpm}
    if seg.style != prev.style:
        return {**base, "type": "style_change", "from": prev.style, "to": seg.style, "bpm_from": prev.bpm, "bpm_to": seg.bpm}
    if abs(seg.bpm - prev.bpm) > 1e-6:
        return {**base, "type": "tempo_change", "from": prev.bpm, "to": seg.bpm}
    if seg.section == "drop" and prev.section in ("build", "breakdown"):
        return {**base, "type": "drop"}
    return None


def _render_segment(mix, seg: Segment, st: Style, t0: float, spb: float, kit: dict, spec: TrackSpec, rng,
                    lead_motif, lead_on, scales) -> None:
    sec = seg.section
    meter = st.meter
    nb = seg.beats
    n_bars = int(np.ceil(nb / meter))
    e0, e1 = seg.energy

    def energy_at(beat: float) -> float:
        return e0 + (e1 - e0) * beat / max(nb, 1)

    def pos_list(pattern) -> list[float]:
        out = []
        for b in range(n_bars):
            for p in pattern:
                q = b * meter + _swung(p, st.swing)
                if q < nb - 1e-9:
                    out.append(q)
        return out

    def place(name: str, positions, gain_fn) -> None:
        if not positions:
            return
        x = kit[name]
        idx = np.round((t0 + np.asarray(positions) * spb) * SR).astype(np.int64)
        lo, hi = int(idx.min()), int(idx.max()) + 1
        imp = np.zeros(hi - lo)
        np.add.at(imp, idx - lo, [gain_fn(p) for p in positions])
        y = fftconvolve(imp, x)
        end = min(len(mix), lo + len(y))
        mix[lo:end] += y[: end - lo]

    dg = st.drum_gain
    g = lambda base: (lambda p: dg * base * (0.55 + 0.45 * energy_at(p)))  # noqa: E731
    kick_gain = {"intro": 0.8, "verse": 1.0, "build": 1.0, "drop": 1.1, "breakdown": 0.5, "outro": 0.9}[sec]
    onb = lambda p: 1.0 if abs(p - round(p)) < 1e-6 else 0.6  # noqa: E731 - syncopated hits softer
    place("kick", pos_list(st.kick), lambda p: g(kick_gain)(p) * onb(p))
    backbeat = sec in ("verse", "drop", "outro", "build")
    if backbeat:
        place("snare", pos_list(st.snare), g(st.snare_gain))
        place("clap", pos_list(st.clap), g(0.5))
    # a soft kick on every beat instant that no kick (or backbeat) covers, so the pulse is audible
    covered = set(st.kick) | ((set(st.snare) | set(st.clap)) if backbeat else set())
    pulse = [float(b) for b in range(meter) if float(b) not in covered and (meter != 3)]
    place("kick", pos_list(pulse), g(0.45 * kick_gain))
    if st.meter == 3 or st.name == "ballad":  # the "pah" of a waltz / soft backbeat of a ballad
        place("snare", pos_list(st.hat if st.meter == 3 else ()), g(0.35 if sec != "breakdown" else 0.2))
    hat_gain = {"intro": 0.25, "verse": 0.22, "build": 0.25, "drop": 0.3, "breakdown": 0.12, "outro": 0.2}[sec]
    place("hat", pos_list(st.hat), lambda p: g(hat_gain)(p) * (1.0 if abs(p - round(p)) < 1e-6 else 0.55))
    if sec in ("drop", "verse"):
        place("open", pos_list(st.open_hat), g(0.22))
    if sec == "build":  # snare roll getting denser towards the drop
        rolls = [p for p in np.arange(0, nb, 0.25) if (p / max(nb, 1)) > 0.5 or p % 1 == 0]
        place("snare", rolls, lambda p: dg * 0.2 * (0.3 + 0.7 * p / max(nb, 1)))
    # pitched parts ----------------------------------------------------------------------
    scale = np.asarray(scales[st.mode])
    prog = PROGRESSIONS[st.mode][spec.progression % len(PROGRESSIONS[st.mode])]

    def chord_notes(bar: int, octave: int) -> np.ndarray:
        d = prog[bar % len(prog)]
        degs = np.array([d, d + 2, d + 4])
        return spec.key + octave * 12 + scale[degs % 7] + 12 * (degs // 7)

    for b in range(n_bars):
        tb = t0 + b * meter * spb
        if b * meter >= nb:
            break
        eb = energy_at(b * meter)
        bar_beats = min(meter, nb - b * meter)
        root = chord_notes(b, 0)[0]
        # bass
        if sec not in ("intro", "breakdown"):
            for p in st.bass:
                if p >= bar_beats:
                    continue
                q = _swung(p, st.swing)
                x = _tone(_midi_hz(root), st.bass_len * spb, (1, .5, .3, .2), 0.004, 0.25 + 0.3 * st.bass_len * spb)
                _add(mix, int(round((tb + q * spb) * SR)), x, 0.35 * (0.6 + 0.4 * eb) * (1.0 if p == int(p) else 0.7))
        # chords: a pad per bar, or stabs on chord_hits
        notes = _midi_hz(chord_notes(b, 2))
        if st.chord_hits:
            for p in st.chord_hits:
                if p < bar_beats:
                    x = _tone(notes, 0.9 * spb, (1, .3, .1), 0.003, 0.35 * spb + 0.1)
                    _add(mix, int(round((tb + p * spb) * SR)), x, 0.12 * (0.7 + 0.3 * eb))
        else:
            x = _tone(notes, bar_beats * spb, (1, .2), 0.15, 4.0, detune=0.004)
            _add(mix, int(round(tb * SR)), x, 0.05 + 0.05 * (sec in ("breakdown", "intro")))
        # lead: a two-bar motif in 8ths, in the drop and the breakdown
        if sec in ("drop", "breakdown") or (sec == "verse" and st.lead_density > 0.45):
            for k in range(meter * 2):
                p = k / 2
                if p >= bar_beats:
                    continue
                m = (b % 2) * 8 + k % 8
                if lead_on[m] > st.lead_density + 0.2 * (sec == "drop"):
                    continue
                deg = int(lead_motif[m])
                note = spec.key + 36 + scale[deg % 7]
                q = _swung(p, st.swing)
                x = _tone(_midi_hz(note), 0.45 * spb, (1, 0, .33, 0, .2), 0.005, 0.2 * spb + 0.05)
                _add(mix, int(round((tb + q * spb) * SR)), x, 0.07 * (0.6 + 0.4 * eb))
    if sec == "build":  # noise riser
        a = int(round(t0 * SR))
        n = int(nb * spb * SR)
        ramp = np.linspace(0, 1, n) ** 2
        mix[a:a + n] += (0.06 * _noise(n, rng, 2) * ramp)[: len(mix) - a]
