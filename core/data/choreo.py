"""The choreographer: music annotations in, SMPL 22-joint dancing out (30 fps).

Given beats, downbeats, meter, style, energy and silences (from the synthesizer's ground
truth, or from ``core.data.music_analysis.analyze_audio`` on a recorded song), it

1. turns beat times into a beat phase per frame (integer phase on each beat),
2. picks a move from the style's move distribution every 1-2 bars, on downbeats, with the
   energy choosing calm or energetic moves, mirrored and varied per dancer,
3. crossfades consecutive moves over one beat (eased, so nothing moves on the beat itself),
4. scales the moves with the energy and fades to idle standing (breathing, weight shift)
   within ~0.33 s of a silence starting,
5. plans the feet in the world (a planted foot is held where it landed, a swinging foot
   travels from lift-off to its landing spot), lowers the pelvis where a leg could not
   reach, and solves each leg with analytic 2-bone IK, feet flat on the floor y = 0,
6. writes parent-relative rotations + root translation as a :class:`core.motion.io.Motion`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from core.data import moves as mv
from core.data.synth import FPS, STYLE_NAMES, Track
from core.motion.io import Motion
from core.motion.skeleton import rest_joints, rest_offsets

HALF_TIME_BPM = 135.0  # above this tempo dancers move in half time (every key still on a beat)
OFFBEAT_SHARPNESS = 1.3  # keys between beats are passed through, not dwelt on
L_HIP, R_HIP, L_KNEE, R_KNEE, L_ANKLE, R_ANKLE = 1, 2, 4, 5, 7, 8
LEGS = ((L_HIP, L_KNEE, L_ANKLE, 10), (R_HIP, R_KNEE, R_ANKLE, 11))


@dataclass(frozen=True)
class Dancer:
    """One dancer's body and manner."""

    height: float = 1.72  # metres, 1.55-1.9
    amp: float = 1.0  # overall amplitude
    arm_lift: float = 0.0  # degrees added to arm elevation
    sharp: float = 1.0  # multiplies the style's accent sharpness
    bend: float = 0.025  # base knee bend (pelvis drop, metres)
    stance: float = 0.0  # extra half-width of the stance, metres
    lean: float = 2.0  # forward torso lean, degrees
    toe_out: float = 8.0  # degrees
    facing: float = 0.0  # initial heading, radians
    mirror: float = 0.5  # probability a move is mirrored (handedness)
    seed: int = 0


def random_dancer(seed: int) -> Dancer:
    r = np.random.default_rng([int(seed), 0xDA2CE])
    return Dancer(height=float(np.round(r.uniform(1.55, 1.9), 3)), amp=float(np.round(r.uniform(0.8, 1.2), 3)),
                  arm_lift=float(np.round(r.uniform(-8, 12), 2)), sharp=float(np.round(r.uniform(0.8, 1.25), 3)),
                  bend=float(np.round(r.uniform(0.015, 0.035), 4)), stance=float(np.round(r.uniform(-0.01, 0.04), 4)),
                  lean=float(np.round(r.uniform(-1, 5), 2)), toe_out=float(np.round(r.uniform(3, 14), 2)),
                  facing=float(np.round(r.uniform(-0.4, 0.4), 3)), mirror=float(np.round(r.uniform(0.3, 0.7), 3)),
                  seed=int(seed))


class BeatGrid:
    """The beats of music annotations that hold ``beat_times`` (seconds) and ``beat_in_bar``
    (0 on downbeats): as frame indices at FPS, and the downbeats."""

    @property
    def beats(self) -> np.ndarray:
        return np.round(self.beat_times * FPS).astype(np.int64)

    @property
    def downbeat_times(self) -> np.ndarray:
        return self.beat_times[self.beat_in_bar == 0]

    @property
    def downbeats(self) -> np.ndarray:
        return np.round(self.downbeat_times * FPS).astype(np.int64)


@dataclass
class Annotations(BeatGrid):
    """What the choreographer needs to know about the music (frames at 30 fps)."""

    frames: int
    beat_times: np.ndarray  # (B,) seconds
    beat_in_bar: np.ndarray  # (B,) 0 on downbeats
    meter: np.ndarray  # (B,) beats per bar
    beat_style: list[str]  # (B,) style name at each beat
    energy: np.ndarray  # (T,) 0..1
    silence: np.ndarray  # (K, 2) [start, end) frames
    tempo: np.ndarray | None = None  # (T,) bpm
    source: str = "synth"
    extra: dict[str, Any] = field(default_factory=dict)

    @staticmethod
    def from_track(tr: Track) -> "Annotations":
        bf = np.clip(tr.beats, 0, tr.frames - 1)
        meters = tr.meter[bf].astype(np.int64)
        styles = [STYLE_NAMES[int(s)] if s >= 0 else tr.main_style for s in tr.style[bf]]
        return Annotations(frames=tr.frames, beat_times=tr.beat_times.copy(), beat_in_bar=tr.beat_in_bar.copy(),
                           meter=np.maximum(meters, 1), beat_style=styles, energy=tr.energy.astype(np.float64),
                           silence=tr.silence.copy(), tempo=tr.tempo.copy(), source="synth")


@dataclass
class Choreography:
    motion: Motion
    contact: np.ndarray  # (T, 2) 1 = foot planted (left, right)
    moves: list[dict[str, Any]]  # schedule: start frame, move, mirrored, style
    dance_weight: np.ndarray  # (T,) 1 dancing, 0 idle


# --------------------------------------------------------------------------- rotations

def euler(e: np.ndarray) -> np.ndarray:
    """(..., 3) Euler (a, b, c) to Ry(b) @ Rx(a) @ Rz(c), (..., 3, 3)."""
    a, b, c = e[..., 0], e[..., 1], e[..., 2]
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    o, z = np.ones_like(a), np.zeros_like(a)
    Rx = np.stack([o, z, z, z, ca, -sa, z, sa, ca], -1).reshape(a.shape + (3, 3))
    Ry = np.stack([cb, z, sb, z, o, z, -sb, z, cb], -1).reshape(a.shape + (3, 3))
    Rz = np.stack([cc, -sc, z, sc, cc, z, z, z, o], -1).reshape(a.shape + (3, 3))
    return Ry @ Rx @ Rz


def _ry(t: np.ndarray) -> np.ndarray:
    c, s, o, z = np.cos(t), np.sin(t), np.ones_like(t), np.zeros_like(t)
    return np.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(t.shape + (3, 3))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _frame(a: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Orthonormal frame with columns (a, n orthogonalized, a x n)."""
    a = _unit(a)
    n = _unit(n - np.sum(n * a, -1, keepdims=True) * a)
    return np.stack([a, n, np.cross(a, n)], -1)


# --------------------------------------------------------------------------- phase and schedule

def _regions(ann: Annotations) -> list[tuple[int, int]]:
    """Runs of beats [j0, j1] (inclusive) not broken by a silence or a long gap."""
    bt = ann.beat_times
    if len(bt) == 0:
        return []
    sil_starts = ann.silence[:, 0] / FPS if len(ann.silence) else np.zeros(0)
    out, j0 = [], 0
    for j in range(1, len(bt)):
        gap = bt[j] - bt[j - 1]
        med = np.median(np.diff(bt[max(0, j - 8):j + 1])) if j >= 2 else gap
        broken = np.any((sil_starts > bt[j - 1]) & (sil_starts < bt[j])) or gap > 2.5 * med
        if broken:
            out.append((j0, j - 1))
            j0 = j
    out.append((j0, len(bt) - 1))
    return [(a, b) for a, b in out if b - a >= 1]


def choreograph(ann: Annotations, dancer: Dancer | int = 0, seed: int = 0) -> Choreography:
    """Dance to ``ann``; the same annotations, dancer and seed give the same frames."""
    if not isinstance(dancer, Dancer):
        dancer = random_dancer(int(dancer))
    rng = np.random.default_rng([int(seed), dancer.seed, 0xC0])
    T = int(ann.frames)
    t = np.arange(T, dtype=np.float64)
    bf = ann.beat_times * FPS
    dance = mv.Ch(T)
    wsum = np.zeros(T)
    wd = np.zeros(T)  # dance weight (vs idle)
    contact_and = np.ones((T, 2))
    yaw_total = np.zeros(T)
    heading = 0.0
    schedule: list[dict[str, Any]] = []
    regions = _regions(ann)
    sil = ann.silence
    prev_name = None
    for ri, (j0, j1) in enumerate(regions):
        intervals = np.diff(bf[j0:j1 + 1])
        last_iv = float(intervals[-1])
        # end of the region: the next silence, the next region, or the end of the track
        nxt = bf[regions[ri + 1][0]] if ri + 1 < len(regions) else T
        s_after = sil[:, 0][sil[:, 0] > bf[j1]] if len(sil) else np.zeros(0)
        fe = float(min(s_after.min() if len(s_after) else T, nxt, T, bf[j1] + 4 * last_iv if ri + 1 < len(regions) else T))
        fade = 10.0  # frames to come to rest after the music stops
        f_lo = int(np.floor(bf[j0]))
        f_hi = int(min(T, np.ceil(fe + fade)))
        fr = np.arange(max(f_lo, 0), f_hi)
        ph = np.interp(t[fr], bf[j0:j1 + 1], np.arange(j0, j1 + 1, dtype=np.float64))
        after = t[fr] > bf[j1]
        ph[after] = j1 + (t[fr][after] - bf[j1]) / last_iv
        before = t[fr] < bf[j0]
        ph[before] = j0 + (t[fr][before] - bf[j0]) / float(intervals[0])
        # dance weight: fade in over the first beat, out over `fade` frames after fe
        w_in = mv.ease((ph - j0) / 1.0, 2.0)
        w_out = 1.0 - mv.ease((t[fr] - fe) / fade, 2.0)
        wd[fr] = np.maximum(wd[fr], np.minimum(w_in, w_out))
        # move boundaries: region start, then downbeats every 1-2 bars
        starts = [j0]
        j = j0 + 1
        while j <= j1:
            if ann.beat_in_bar[j] == 0:
                m = int(ann.meter[j])
                cur = starts[-1]
                if j - cur >= m * int(rng.integers(1, 3)) or (j - cur >= m and ann.beat_style[j] != ann.beat_style[cur]):
                    starts.append(j)
            j += 1
        ends = starts[1:] + [np.inf]
        for k, (js, je) in enumerate(zip(starts, ends)):
            style = ann.beat_style[js]
            meter = int(ann.meter[js])
            n_beats = (je - js) if np.isfinite(je) else None
            e_here = float(np.mean(ann.energy[int(bf[js]):int(bf[min(int(je) if np.isfinite(je) else j1, j1)]) + 1]))
            bpm_here = 60.0 / float(np.median(intervals[max(0, js - j0 - 2):js - j0 + 3] / FPS))
            feel = 2 if bpm_here > HALF_TIME_BPM else 1  # fast music: dance in half time
            name = _pick_move(rng, style, meter, n_beats, e_here, prev_name, feel)
            prev_name = name
            mirror = bool(rng.random() < dancer.mirror)
            sel = (ph >= js - 1) & (ph < (je + 1 if np.isfinite(je) else np.inf))
            f = fr[sel]
            lp = ph[sel] - js
            p_on = float(np.clip(mv.STYLE_SHARPNESS.get(style, 2.0) * dancer.sharp, 1.4, 2.8))
            sharp = (p_on, p_on) if feel > 1 else (p_on, OFFBEAT_SHARPNESS)
            ch = mv.MOVES[name](np.maximum(lp, 0.0) / feel, sharp, meter)
            if mirror:
                ch = ch.mirrored()
            w = np.ones(len(f))
            if k > 0:
                w = np.where(lp < 1, mv.ease(lp, 2.0), w)
                w[lp < 0] = 0.0
            else:
                w[lp < 0] = 0.0
            if np.isfinite(je):
                w = np.where(lp >= je - js, 1.0 - mv.ease(lp - (je - js), 2.0), w)
            dance.eul[f] += w[:, None, None] * ch.eul
            dance.pelvis[f] += w[:, None] * ch.pelvis
            dance.feet[f] += w[:, None, None] * ch.feet
            yaw_total[f] += w * (heading + ch.yaw)
            wsum[f] += w
            active = w > 1e-4
            contact_and[f[active]] = np.minimum(contact_and[f[active]], ch.contact[active])
            if name == "turn":
                heading += 2 * np.pi if not mirror else -2 * np.pi
            schedule.append({"frame": int(max(0, np.ceil(bf[js]))), "beat": int(js), "move": name,
                             "mirrored": mirror, "style": style, "feel": feel})
    # normalise (weights sum to 1 inside regions); outside, idle
    inside = wsum > 1e-9
    for arr in (dance.eul, dance.pelvis, dance.feet):
        arr[inside] /= wsum[inside].reshape((-1,) + (1,) * (arr.ndim - 1))
    yaw = np.zeros(T)
    yaw[inside] = yaw_total[inside] / wsum[inside]
    # hold the heading through idle stretches (a turn cut short by a silence stays turned)
    held = 0.0
    for i in range(T):
        if inside[i]:
            if wd[i] >= 0.999:
                held = yaw[i]
            yaw[i] = wd[i] * yaw[i] + (1 - wd[i]) * held
        else:
            yaw[i] = held
    return _realise(ann, dancer, dance, wd, contact_and, yaw, schedule, seed)


def _pick_move(rng, style: str, meter: int, n_beats: int | None, energy: float, prev: str | None,
               feel: int = 1) -> str:
    table = mv.STYLE_MOVES.get(style, mv.STYLE_MOVES["house"])
    names, weights = [], []
    level = 2.0 * float(np.clip(energy, 0, 1))
    for n, w in table.items():
        m = mv.MOVES[n]
        if meter not in m.meters:
            continue
        if not m.anylen and (n_beats is None or n_beats % (feel * m.period_for(meter)) != 0):
            continue  # footwork / turns must finish their cycle before the next move
        if feel > 1 and n_beats is not None and n_beats % feel != 0:
            continue
        pref = np.exp(-((level - m.tier) ** 2) / 0.8)
        weights.append(w * pref * (0.25 if n == prev else 1.0))
        names.append(n)
    if not names:
        return "bounce"
    p = np.asarray(weights) / np.sum(weights)
    return names[int(rng.choice(len(names), p=p))]


# --------------------------------------------------------------------------- realisation

def _realise(ann: Annotations, dancer: Dancer, dance: mv.Ch, wd: np.ndarray, contact: np.ndarray, yaw: np.ndarray,
             schedule, seed) -> Choreography:
    T = ann.frames
    time = np.arange(T) / FPS
    off = rest_offsets(dancer.height).astype(np.float64)
    rj = rest_joints(off)
    ankle_h = float(rj[L_ANKLE, 1] - rj[10, 1])  # ankle height over the toe with the foot flat
    pelvis_h = float(-rj[[7, 8, 10, 11], 1].min())
    l1 = np.linalg.norm(off[[L_KNEE, R_KNEE]], axis=1)
    l2 = np.linalg.norm(off[[L_ANKLE, R_ANKLE]], axis=1)
    # amplitude follows energy (smoothed so it never jumps)
    from scipy.ndimage import gaussian_filter1d
    e = gaussian_filter1d(np.asarray(ann.energy, dtype=np.float64), 6.0, mode="nearest")
    A = dancer.amp * (0.5 + 0.6 * e)
    Af = np.clip(A, 0.7, 1.1)
    # idle: breathing, a slow weight shift, small head drift
    r = np.random.default_rng([int(seed), dancer.seed, 0x1D1E])
    p1, p2, p3 = r.uniform(0, 2 * np.pi, 3)
    idle = mv.Ch(T)
    idle.rot(mv.SPINE3, a=1.2 * np.sin(2 * np.pi * time / 4.2 + p1))
    idle.rot(mv.HEAD, b=2.0 * np.sin(2 * np.pi * time / 9.0 + p2), a=-2.0)
    idle.pelvis[:, 0] = 0.012 * np.sin(2 * np.pi * time / 8.0 + p3)
    idle.rot(mv.PELVIS, c=-1.2 * np.sin(2 * np.pi * time / 8.0 + p3))
    idle.pelvis[:, 1] = 0.03  # stand a little taller than when dancing
    w = wd[:, None]
    eul = w[..., None] * A[:, None, None] * dance.eul + (1 - w[..., None]) * idle.eul
    pel = w * A[:, None] * dance.pelvis + (1 - w) * idle.pelvis
    feet = wd[:, None, None] * Af[:, None, None] * dance.feet
    cont = np.where(wd[:, None] > 1e-6, contact, 1.0)
    feet[..., 1] = np.where(cont > 0.5, 0.0, np.maximum(feet[..., 1], 0.0))
    # base pose
    base = np.zeros((22, 3))
    for sh, el, sg in ((mv.L_SHOULDER, mv.L_ELBOW, 1.0), (mv.R_SHOULDER, mv.R_ELBOW, -1.0)):
        base[sh] = [-mv.BASE_ARM["fwd"] * mv.D, 0.0, sg * (mv.BASE_ARM["elev"] + dancer.arm_lift) * mv.D]
        base[el] = [0.0, -sg * mv.BASE_ARM["elbow"] * mv.D, 0.0]
    base[0, 0] = dancer.lean * 0.5 * mv.D
    base[mv.SPINE2, 0] = dancer.lean * 0.5 * mv.D
    base[mv.HEAD, 0] = -dancer.lean * 0.7 * mv.D
    eul = eul + base
    theta = dancer.facing + yaw
    Ryaw = _ry(theta)
    # root
    home = np.zeros(3)
    root = home + (Ryaw @ np.stack([pel[:, 0], np.zeros(T), pel[:, 2]], -1)[..., None])[..., 0]
    root[:, 1] = pelvis_h - dancer.bend + pel[:, 1]
    G0 = Ryaw @ euler(eul[:, 0])
    # feet in the world
    half = abs(rj[L_ANKLE, 0]) + dancer.stance
    toe_out = dancer.toe_out * mv.D
    ankles = np.zeros((T, 2, 3))
    fyaw = np.zeros((T, 2))
    for fi, sx in enumerate((1.0, -1.0)):
        local = np.stack([sx * half + feet[:, fi, 0], np.zeros(T), feet[:, fi, 2]], -1)
        tgt = home + (Ryaw @ local[..., None])[..., 0]
        tyaw = theta + sx * toe_out
        pos, fy = _plan_foot(tgt[:, [0, 2]], tyaw, cont[:, fi] > 0.5)
        ankles[:, fi, 0], ankles[:, fi, 2] = pos[:, 0], pos[:, 1]
        ankles[:, fi, 1] = ankle_h + feet[:, fi, 1]
        fyaw[:, fi] = fy
    # lower the pelvis wherever a leg could not reach
    hips = root[:, None, :] + np.einsum("tij,kj->tki", G0, off[[L_HIP, R_HIP]])
    reach = 0.975 * (l1 + l2)
    hd = np.linalg.norm((ankles - hips)[..., [0, 2]], axis=-1)
    cap_hip = ankles[..., 1] + np.sqrt(np.maximum(reach ** 2 - hd ** 2, 0.0))
    cap_root = (cap_hip - (hips[..., 1] - root[:, None, 1])).min(1)
    drop = np.maximum(root[:, 1] - cap_root, 0.0)
    if np.any(drop > 0):
        drop = np.maximum(drop, gaussian_filter1d(drop, 2.0))
        root[:, 1] -= drop
        hips[..., 1] -= drop[:, None]
    # rotations
    R = euler(eul)
    R[:, 0] = G0
    fwd_p = G0[:, :, 2]
    for fi, (hip, knee, ankle, toe) in enumerate(LEGS):
        fwd_f = np.stack([np.sin(fyaw[:, fi]), np.zeros(T), np.cos(fyaw[:, fi])], -1)
        pole = _unit(fwd_p + fwd_f + np.array([0.0, 0.0, 0.0]))
        Gh, Gk = _two_bone(hips[:, fi], ankles[:, fi], pole, off[knee], off[ankle])
        Ga = _ry(fyaw[:, fi])
        R[:, hip] = np.swapaxes(G0, -1, -2) @ Gh
        R[:, knee] = np.swapaxes(Gh, -1, -2) @ Gk
        R[:, ankle] = np.swapaxes(Gk, -1, -2) @ Ga
        R[:, toe] = np.eye(3)
    meta = {"generator": "core.data.choreo", "dancer": asdict(dancer), "seed": int(seed), "moves": schedule,
            "source": ann.source}
    motion = Motion(rotations=R.astype(np.float32), root=root.astype(np.float32), offsets=off.astype(np.float32),
                    meta=meta, beats=ann.beats, downbeats=ann.downbeats, silence=ann.silence)
    return Choreography(motion=motion, contact=cont.astype(np.int8), moves=schedule, dance_weight=wd)


def _plan_foot(tgt_xz: np.ndarray, tgt_yaw: np.ndarray, planted: np.ndarray):
    """World foot track: held while planted; while swinging it goes from where it was to
    the target, which it reaches at the landing frame (eased, zero speed at both ends)."""
    T = len(planted)
    pos = tgt_xz.copy()
    yaw = tgt_yaw.copy()
    i = 0
    while i < T:
        j = i
        while j < T and planted[j] == planted[i]:
            j += 1
        if planted[i]:
            pos[i:j] = pos[i]
            yaw[i:j] = yaw[i]
        else:
            p0 = pos[i - 1] if i > 0 else tgt_xz[0]
            y0 = yaw[i - 1] if i > 0 else tgt_yaw[0]
            ref = tgt_xz[i - 1] if i > 0 else tgt_xz[0]
            yref = tgt_yaw[i - 1] if i > 0 else tgt_yaw[0]
            u = (np.arange(i, j) - i + 1) / (j - i + 1)
            s = mv.ease(u, 2.0)[:, None]
            pos[i:j] = tgt_xz[i:j] + (1 - s) * (p0 - ref)
            yaw[i:j] = tgt_yaw[i:j] + (1 - s[:, 0]) * (y0 - yref)
            if j < T:  # landing frame starts the next plant at the target
                pos[j] = tgt_xz[j]
                yaw[j] = tgt_yaw[j]
        i = j
    return pos, yaw


def _two_bone(hip: np.ndarray, ankle: np.ndarray, pole: np.ndarray, off_knee: np.ndarray, off_ankle: np.ndarray):
    """Global rotations of thigh and shin putting the ankle at ``ankle`` (clamped to reach),
    knee bending towards ``pole``."""
    l1, l2 = np.linalg.norm(off_knee), np.linalg.norm(off_ankle)
    d = ankle - hip
    dist = np.clip(np.linalg.norm(d, axis=-1), abs(l1 - l2) + 1e-3, 0.9995 * (l1 + l2))
    dh = _unit(d)
    pp = _unit(pole - np.sum(pole * dh, -1, keepdims=True) * dh)
    cos_a = np.clip((l1 ** 2 + dist ** 2 - l2 ** 2) / (2 * l1 * dist), -1, 1)
    sin_a = np.sqrt(1 - cos_a ** 2)
    knee = hip + l1 * (cos_a[:, None] * dh + sin_a[:, None] * pp)
    end = hip + dist[:, None] * dh
    lat = _unit(np.cross(pp, dh))
    u, v = _unit(knee - hip), _unit(end - knee)
    x = np.array([1.0, 0.0, 0.0])
    Fu0 = _frame(off_knee[None], x[None])[0]
    Fv0 = _frame(off_ankle[None], x[None])[0]
    Gh = _frame(u, lat) @ Fu0.T
    Gk = _frame(v, lat) @ Fv0.T
    return Gh, Gk
