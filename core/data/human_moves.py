"""Motion-graph choreography from real human dance: people's moves, on any music's beats.

The procedural choreographer (``core.data.choreo``) keys a library of 22 hand-made moves to the
beats. This one uses real dance instead (G1 Moves on the SMPL body, ``discoforcing data
import-g1moves``, or any corpus folder of motion clips): it

1. finds each take's **motion beats** (the local minima of the smoothed mean joint speed, the
   kinematic beats that BAS scores) and cuts the take into **units** of one or two motion beats;
2. indexes every unit, and its mirror image, by its start and end pose and velocity (root-relative
   joints in the body's heading frame), its energy (mean joint speed) and which feet are planted;
3. **walks the graph** for a piece of music: at each music beat it picks a unit whose length
   fits the next one, two or four beats (a time warp of at most ``MAX_WARP``), whose start
   continues the pose and velocity where the dance is, and whose energy fits the music's
   (``Annotations.energy``); the next unit of the same take continues at no cost, so stretches
   of the real dance play out and jumps happen where two poses meet;
4. **time-warps** each unit onto the beats it fills (its motion beats land on the music's),
   carries the root's travel and turns on from where the last unit ended, and hides each join
   by inertialization: the pose difference at the join decays to zero over ``BLEND_FRAMES``;
5. keeps the **feet planted** where the take had them planted (a two-bone leg IK pulls the
   ankle back to where it landed), and comes to **rest** (the procedural idle: standing at ease,
   breathing) within a third of a second of the music stopping.

``MoveLibrary.load(folder, split="train")`` reads the takes; :func:`choreograph_human` dances.
The same annotations, dancer, library and seed give the same frames.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from core.data.choreo import LEGS, Annotations, Choreography, Dancer, _regions, _ry, _two_bone, choreograph, random_dancer
from core.data.synth import FPS
from core.motion.canonical import facing_angle
from core.motion.fk import forward_kinematics, global_rotations
from core.motion.io import Motion, load_motion, read_npz
from core.motion.skeleton import MIRROR_PAIRS, REST_OFFSETS, pelvis_height, rest_offsets

BEAT_SIGMA = 3.0  # frames: the smoothing of the speed curve whose minima are the motion beats (BAS's)
MIN_BEAT_FRAMES = 8  # motion beats closer than this (> 225 bpm) are one beat
MAX_BEAT_FRAMES = 36  # a "beat" longer than 1.2 s is a pause, not a beat: no unit spans it
MAX_WARP = 1.45  # a unit may be stretched or squeezed by at most this factor
BLEND_FRAMES = 12  # inertialization of a join (0.4 s)
REST_BLEND_FRAMES = 10  # the ease into rest after the music stops (0.33 s)
TOP_K = 24  # candidates sampled from at each beat
TEMPERATURE = 0.04  # of the softmin over candidate costs
HALF_TIME_BPM = 135.0
W_TRANSITION, W_WARP, W_ENERGY, W_REPEAT, W_JUMP = 1.0, 0.12, 0.06, 0.15, 0.15
ENERGY_RANGE = (0.2, 0.8)  # the music's energy 0..1 asks for units of these energy quantiles
FOOT_LOCK_MAX_M = 0.12  # a planted foot further than this from where it landed is let go, not pulled
ANKLES = (7, 8)
UNIT_BEATS = (1, 2)  # units of one and of two motion beats


def _mirror_index() -> np.ndarray:
    idx = np.arange(22)
    for a, b in MIRROR_PAIRS:
        idx[a], idx[b] = b, a
    return idx


MIRROR = _mirror_index()
_S = np.diag([-1.0, 1.0, 1.0])


@dataclass
class Take:
    """One real take on the SMPL body, split into heading and the rest (float64)."""

    name: str
    mirrored: bool
    local: np.ndarray  # (T, 22, 3, 3) parent-relative rotations; [:, 0] is the root's with its heading removed
    yaw: np.ndarray  # (T,) heading (facing_angle), unwrapped
    xz: np.ndarray  # (T, 2) root XZ in the take's world
    height: np.ndarray  # (T,) root height
    contact: np.ndarray  # (T, 2) planted left, right
    pose: np.ndarray  # (T, 22, 3) joints relative to the root, in the heading frame
    vel: np.ndarray  # (T, 22, 3) their velocity, m/s
    speed: np.ndarray  # (T,) mean joint speed, m/s (world joints)
    beats: np.ndarray  # (B,) motion beat frames


@dataclass(frozen=True)
class Unit:
    """A stretch of one take from a motion beat to the one or two after it."""

    take: int
    start: int
    end: int  # frame index of the closing motion beat (inclusive endpoint of the warp)
    beats: int  # 1 or 2
    energy: float  # mean joint speed over the unit, m/s
    energy_q: float = 0.0  # its quantile among the library's units

    @property
    def frames(self) -> int:
        return self.end - self.start


def _heading_split(R: np.ndarray, root: np.ndarray, offsets: np.ndarray):
    joints = forward_kinematics(R, root, offsets)
    yaw = np.unwrap(facing_angle(joints))
    local = R.copy()
    local[:, 0] = _ry(-yaw) @ R[:, 0]
    rel = joints - root[:, None, :]
    pose = np.einsum("tij,tkj->tki", _ry(-yaw), rel)
    return joints, yaw, local, pose


def motion_beats(speed: np.ndarray, sigma: float = BEAT_SIGMA, min_gap: int = MIN_BEAT_FRAMES) -> np.ndarray:
    """Frames of the local minima of the smoothed speed curve, the lower of two closer than ``min_gap``."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import argrelextrema

    v = gaussian_filter1d(np.asarray(speed, dtype=np.float64), sigma)
    mins = list(argrelextrema(v, np.less)[0])
    out: list[int] = []
    for m in mins:
        if out and m - out[-1] < min_gap:
            if v[m] < v[out[-1]]:
                out[-1] = int(m)
            continue
        out.append(int(m))
    return np.asarray(out, dtype=np.int64)


def make_take(name: str, rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray,
              contact: np.ndarray | None, mirrored: bool = False) -> Take:
    """A :class:`Take` from a clip's rotations, root and offsets (mirrored left-right if asked)."""
    R = np.asarray(rotations, dtype=np.float64)
    root = np.asarray(root, dtype=np.float64)
    c = np.ones((len(R), 2)) if contact is None else np.asarray(contact, dtype=np.float64)[:, :2]
    if mirrored:  # reflect x: R -> S R S per joint, left and right swapped; the skeleton is symmetric
        R = _S @ R[:, MIRROR] @ _S
        root = root * np.array([-1.0, 1.0, 1.0])
        c = c[:, ::-1]
    joints, yaw, local, pose = _heading_split(R, root, offsets)
    vel = np.gradient(pose, axis=0) * FPS
    # speed[t]: from frame t to t+1, as BAS's kinematic beats index it (core.data.quality.motion_beats)
    step = np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean(-1) * FPS
    speed = np.concatenate([step, step[-1:]]) if len(step) else np.zeros(len(joints))
    return Take(name=name, mirrored=mirrored, local=local, yaw=yaw, xz=root[:, [0, 2]].copy(), height=root[:, 1].copy(),
                contact=c, pose=pose, vel=vel, speed=speed, beats=motion_beats(speed))


@dataclass
class MoveLibrary:
    """Every unit of a set of takes (and their mirror images), with the index the walk searches."""

    takes: list[Take]
    units: list[Unit]
    source: str = ""
    offsets: np.ndarray = field(default_factory=lambda: REST_OFFSETS.astype(np.float64))
    # (U, F) start / end descriptors: pose (66) and velocity scaled to metres (66)
    start_desc: np.ndarray = field(default_factory=lambda: np.zeros((0, 132)))
    end_desc: np.ndarray = field(default_factory=lambda: np.zeros((0, 132)))

    @staticmethod
    def from_takes(takes: list[Take], source: str = "", offsets: np.ndarray | None = None) -> "MoveLibrary":
        units: list[Unit] = []
        for ti, tk in enumerate(takes):
            b = tk.beats
            for nb in UNIT_BEATS:
                for i in range(len(b) - nb):
                    s, e = int(b[i]), int(b[i + nb])
                    gaps = np.diff(b[i:i + nb + 1])
                    if gaps.max() > MAX_BEAT_FRAMES:
                        continue
                    units.append(Unit(ti, s, e, nb, float(tk.speed[s:e].mean())))
        if not units:
            raise ValueError(f"{source or 'the takes'}: no motion beats found, so no move units (takes too short or still)")
        en = np.array([u.energy for u in units])
        q = (np.argsort(np.argsort(en)) + 0.5) / len(en)
        units = [Unit(u.take, u.start, u.end, u.beats, u.energy, float(qq)) for u, qq in zip(units, q)]
        lib = MoveLibrary(takes, units, source, REST_OFFSETS.astype(np.float64) if offsets is None else offsets)
        lib.start_desc = np.stack([lib._desc(u.take, u.start) for u in units])
        lib.end_desc = np.stack([lib._desc(u.take, u.end) for u in units])
        return lib

    def _desc(self, take: int, f: int) -> np.ndarray:
        tk = self.takes[take]
        return np.concatenate([tk.pose[f].ravel(), 0.05 * tk.vel[f].ravel()])

    @staticmethod
    def load(folder: str | Path, split: str | None = "train", mirror: bool = True) -> "MoveLibrary":
        """The takes of a corpus folder (``index.json``; G1 Moves as ``data import-g1moves`` writes it)
        in ``split`` (None: every clip), each also mirrored when ``mirror``."""
        from core.data.index import corpus_clips

        folder = Path(folder)
        clips = corpus_clips(folder, None if split is None else [split], require_audio=False)
        if not clips:
            raise ValueError(f"{folder}: no clips in split {split!r} to take moves from")
        takes: list[Take] = []
        offsets = None
        for c in clips:
            m = load_motion(c.motion)
            extra = read_npz(Path(c.motion))
            contact = extra["contact"] if "contact" in extra else None
            off = m.offsets.astype(np.float64)
            if offsets is None:
                offsets = off
            elif not np.allclose(off, offsets, atol=1e-4):
                raise ValueError(f"{c.motion}: its body (offsets) differs from the other takes'; import them with one height")
            for mir in ((False, True) if mirror else (False,)):
                takes.append(make_take(c.id, m.rotations, m.root, off, contact, mir))
        return MoveLibrary.from_takes(takes, str(folder), offsets)

    @property
    def take_names(self) -> list[str]:
        return sorted({t.name for t in self.takes})

    def successor(self) -> np.ndarray:
        """(U,) for each unit, the index of each unit that starts where it ends in the same take
        (-1 if none); of a 1-beat and a 2-beat successor, the 1-beat one."""
        where = {(u.take, u.start, u.beats): i for i, u in enumerate(self.units)}
        return np.array([where.get((u.take, u.end, 1), where.get((u.take, u.end, 2), -1)) for u in self.units])


# --------------------------------------------------------------------------- the walk


@dataclass
class _Placed:
    unit: int  # -1: rest
    f0: float  # music frame where it starts (a beat)
    f1: float  # where it ends
    blend: bool  # inertialize the join at its start


def _walk(lib: MoveLibrary, ann: Annotations, rng: np.random.Generator, rest_desc: np.ndarray) -> list[_Placed]:
    bf = ann.beat_times * FPS
    lens = np.array([u.frames for u in lib.units], dtype=np.float64)
    nbeats = np.array([u.beats for u in lib.units])
    eq = np.array([u.energy_q for u in lib.units])
    succ = lib.successor()
    last_used = np.full(len(lib.units), -10 ** 9)
    from scipy.ndimage import gaussian_filter1d

    energy = gaussian_filter1d(np.asarray(ann.energy, dtype=np.float64), 6.0, mode="nearest")
    placed: list[_Placed] = []
    step = 0
    for j0, j1 in _regions(ann):
        prev = -1
        j = j0
        while j < j1:
            iv = np.diff(bf[max(j0, j - 2):min(j1, j + 3) + 1])
            bpm = 60.0 * FPS / float(np.median(iv))
            best_cost, best = [], []
            for k in (1, 2, 4):
                if j + k > j1:
                    continue
                D = bf[j + k] - bf[j]
                for nb in (1, 2):
                    if k == nb:
                        rel = 0.0 if bpm <= HALF_TIME_BPM else 0.25
                    elif k == 2 * nb:
                        rel = 0.05 if bpm > HALF_TIME_BPM else 0.3  # half time: natural on fast music
                    elif 2 * k == nb:
                        rel = 0.35  # double time
                    else:
                        continue
                    m = nbeats == nb
                    ratio = D / lens[m]
                    ok = (ratio <= MAX_WARP) & (ratio >= 1.0 / MAX_WARP)
                    if not np.any(ok):
                        continue
                    idx = np.where(m)[0][ok]
                    e_music = float(energy[int(np.clip(bf[j], 0, len(energy) - 1)):int(np.clip(bf[j + k], 1, len(energy)))].mean())
                    e_here = ENERGY_RANGE[0] + (ENERGY_RANGE[1] - ENERGY_RANGE[0]) * e_music
                    here = lib.end_desc[prev] if prev >= 0 else rest_desc
                    trans = np.sqrt(np.mean((lib.start_desc[idx] - here) ** 2, axis=1) * 3.0)
                    cost = (W_TRANSITION * trans + W_WARP * np.abs(np.log(D / lens[idx])) + W_ENERGY * np.abs(eq[idx] - e_here)
                            + W_REPEAT * (step - last_used[idx] < 24) + rel + W_JUMP)
                    if prev >= 0:
                        cost = cost - W_JUMP * (idx == succ[prev])
                    best_cost.append(cost)
                    best.append(np.stack([idx, np.full(len(idx), k)], 1))
            if not best:  # beats too far apart or too close for any unit: stand through this beat
                placed.append(_Placed(-1, bf[j], bf[j + 1], True))
                prev = -1
                j += 1
                continue
            cost = np.concatenate(best_cost)
            cand = np.concatenate(best)
            order = np.argsort(cost)[:TOP_K]
            p = np.exp(-(cost[order] - cost[order[0]]) / TEMPERATURE)
            pick = order[int(rng.choice(len(order), p=p / p.sum()))]
            u, k = int(cand[pick, 0]), int(cand[pick, 1])
            placed.append(_Placed(u, bf[j], bf[j + k], not (prev >= 0 and succ[prev] == u)))
            last_used[u] = step
            step += 1
            prev = u
            j += k
    return placed


# --------------------------------------------------------------------------- realisation


def _quat(R: np.ndarray) -> np.ndarray:
    sh = R.shape[:-2]
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(sh + (4,))


def _mat(q: np.ndarray) -> np.ndarray:
    sh = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(sh + (3, 3))


def _nlerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    q1 = np.where(np.sum(q0 * q1, -1, keepdims=True) < 0, -q1, q1)
    q = (1 - t)[..., None] * q0 + t[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _sample(tk: Take, s: np.ndarray):
    """The take at fractional frames ``s``: local rotations (nlerp), yaw, xz, height, contact."""
    i0 = np.clip(np.floor(s).astype(int), 0, len(tk.yaw) - 1)
    i1 = np.clip(i0 + 1, 0, len(tk.yaw) - 1)
    a = np.clip(s - i0, 0.0, 1.0)
    q = _nlerp(_quat(tk.local[i0]), _quat(tk.local[i1]), np.repeat(a[:, None], 22, 1))
    lin = lambda x: (1 - a).reshape((-1,) + (1,) * (x.ndim - 1)) * x[i0] + a.reshape((-1,) + (1,) * (x.ndim - 1)) * x[i1]
    return _mat(q), lin(tk.yaw), lin(tk.xz), lin(tk.height), tk.contact[np.where(a < 0.5, i0, i1)]


def _ease(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def _inertialize(local: np.ndarray, height: np.ndarray, f: int, prev_local: np.ndarray, prev_h: float, n: int) -> None:
    """Hide a join at frame ``f``: the offset from the new pose to ``prev_local`` decays over ``n`` frames."""
    T = len(local)
    n = int(min(n, T - f))
    if n <= 0:
        return
    delta = prev_local @ np.swapaxes(local[f], -1, -2)  # (22, 3, 3): new -> previous
    qd = _quat(delta)
    w = 1.0 - _ease((np.arange(n) + 1.0) / (n + 1.0))  # share of the offset still applied
    qi = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (int(n), 22, 1))
    qo = _nlerp(qi, np.broadcast_to(qd, (n, 22, 4)), np.repeat(w[:, None], 22, 1))
    local[f:f + n] = _mat(qo) @ local[f:f + n]
    height[f:f + n] += w * (prev_h - height[f])


def _foot_lock(R: np.ndarray, root: np.ndarray, off: np.ndarray, planted: np.ndarray, joins: np.ndarray) -> np.ndarray:
    """Hold each planted ankle where its plant began (two-bone IK of the leg, eased in and out
    over a plant's first and last three frames). A plant is cut at every join (``joins``: frames
    where a unit starts), and one whose ankle would be pulled further than ``FOOT_LOCK_MAX_M`` is
    left as it is: pulling that far bends the leg more than it hides a slide. Rotations below the
    knee keep their global orientation, so the sole stays as the take had it."""
    R = R.copy()
    T = len(R)
    cut = np.zeros(T, dtype=bool)
    cut[np.asarray(joins, dtype=np.int64)[(joins > 0) & (joins < T)]] = True
    for fi, (hip, knee, ankle, _toe) in enumerate(LEGS):
        joints = forward_kinematics(R, root, off)
        G = global_rotations(R)
        p = planted[:, fi] > 0.5
        target = joints[:, ankle].copy()
        wgt = np.zeros(T)
        i = 0
        while i < T:
            j = i + 1
            while j < T and p[j] == p[i] and not cut[j]:
                j += 1
            if p[i] and j - i >= 3:
                anchor = joints[i, ankle, [0, 2]]
                pull = np.linalg.norm(joints[i:j, ankle][:, [0, 2]] - anchor, axis=-1).max()
                if pull < FOOT_LOCK_MAX_M:
                    target[i:j, 0], target[i:j, 2] = anchor[0], anchor[1]
                    ramp = np.minimum(np.arange(j - i) + 1, np.arange(j - i)[::-1] + 1) / 3.0
                    wgt[i:j] = np.clip(ramp, 0, 1)
            i = j
        act = wgt > 1e-3
        if not np.any(act):
            continue
        tgt = joints[act, ankle] + wgt[act, None] * (target[act] - joints[act, ankle])
        pole = G[act, knee][:, :, 2]  # the knee bends the way the shin faced
        Gh, Gk = _two_bone(joints[act, hip], tgt, pole, off[knee], off[ankle])
        Ga = G[act, ankle]
        R[act, hip] = np.swapaxes(G[act, 0], -1, -2) @ Gh  # the hips hang off the pelvis
        R[act, knee] = np.swapaxes(Gh, -1, -2) @ Gk
        R[act, ankle] = np.swapaxes(Gk, -1, -2) @ Ga
    return R


def choreograph_human(ann: Annotations, library: MoveLibrary, dancer: Dancer | int = 0, seed: int = 0,
                      foot_lock: bool = True) -> Choreography:
    """Dance people's moves (``library``) to ``ann`` (module doc); same inputs, same frames."""
    if not isinstance(dancer, Dancer):
        dancer = random_dancer(int(dancer))
    rng = np.random.default_rng([int(seed), dancer.seed, 0x4D6])
    T = int(ann.frames)
    off = rest_offsets(dancer.height).astype(np.float64)
    scale = pelvis_height(off) / pelvis_height(library.offsets)
    # rest: the procedural choreographer's idle (standing at ease, breathing) for this dancer
    idle = choreograph(Annotations(frames=T, beat_times=np.zeros(0), beat_in_bar=np.zeros(0, np.int64),
                                   meter=np.zeros(0, np.int64), beat_style=[], energy=np.zeros(T), silence=np.zeros((0, 2), np.int64)),
                       dancer, seed).motion
    idle_R = idle.rotations.astype(np.float64)
    idle_j = idle.joints.astype(np.float64)
    idle_yaw = facing_angle(idle_j)
    idle_local = idle_R.copy()
    idle_local[:, 0] = _ry(-idle_yaw) @ idle_R[:, 0]
    idle_h = idle.root[:, 1].astype(np.float64)
    rel = np.einsum("tij,tkj->tki", _ry(-idle_yaw), idle_j - idle.root[:, None, :])
    rest_desc = np.concatenate([rel[0].ravel() / scale, np.zeros(66)])

    placed = _walk(library, ann, rng, rest_desc)
    local = idle_local.copy()
    height = idle_h.copy()
    yaw = np.full(T, float(dancer.facing))
    xz = np.zeros((T, 2))
    contact = np.ones((T, 2))
    dancing = np.zeros(T)
    Y, P = float(dancer.facing), np.zeros(2)  # the world heading and position the next unit starts from
    cur_end = 0  # first frame not yet written by a unit
    moves: list[dict[str, Any]] = []
    last_local, last_h = idle_local[0], float(idle_h[0])
    for pl in placed:
        a, b = int(np.ceil(pl.f0 - 1e-9)), int(min(T, np.ceil(pl.f1 - 1e-9)))
        a = max(a, 0)
        if a > cur_end:  # rest between the last unit and this one: hold the spot, ease to the idle pose
            yaw[cur_end:a], xz[cur_end:a] = Y + (idle_yaw[cur_end:a] - idle_yaw[cur_end]), P
            _inertialize(local, height, cur_end, last_local, last_h, REST_BLEND_FRAMES)
            last_local, last_h = local[a - 1].copy(), float(height[a - 1])
        if pl.unit < 0 or b <= a:
            cur_end = max(cur_end, a)
            continue
        u = library.units[pl.unit]
        tk = library.takes[u.take]
        f = np.arange(a, b, dtype=np.float64)
        s = u.start + (f - pl.f0) / (pl.f1 - pl.f0) * u.frames
        Ru, yu, xu, hu, cu = _sample(tk, np.clip(s, u.start, u.end))
        y0, x0 = float(tk.yaw[u.start]), tk.xz[u.start]
        local[a:b] = Ru
        height[a:b] = hu * scale
        yaw[a:b] = Y + (yu - y0)
        dxz = (xu - x0) * scale
        rot = _ry(np.array(Y - y0))  # the take's frame turned onto the dance's heading (as its rotations are)
        xz[a:b] = P + (dxz @ np.array([[rot[0, 0], rot[0, 2]], [rot[2, 0], rot[2, 2]]]).T)
        contact[a:b] = cu
        dancing[a:b] = 1.0
        if pl.blend:
            _inertialize(local, height, a, last_local, last_h, BLEND_FRAMES)
        # where the next unit starts: this one's end, exactly
        Y = Y + float(tk.yaw[u.end] - y0)
        dend = (tk.xz[u.end] - x0) * scale
        P = P + dend @ np.array([[rot[0, 0], rot[0, 2]], [rot[2, 0], rot[2, 2]]]).T
        nxt = _sample(tk, np.array([float(u.end)]))
        last_local, last_h = nxt[0][0], float(nxt[3][0] * scale)
        cur_end = b
        moves.append({"frame": a, "take": tk.name, "start": u.start, "frames": u.frames, "beats": u.beats,
                      "mirrored": tk.mirrored, "joined": bool(pl.blend)})
    if cur_end < T:
        yaw[cur_end:], xz[cur_end:] = Y + (idle_yaw[cur_end:] - idle_yaw[min(cur_end, T - 1)]), P
        _inertialize(local, height, cur_end, last_local, last_h, REST_BLEND_FRAMES)
    from scipy.ndimage import uniform_filter1d

    dancing = uniform_filter1d(dancing, REST_BLEND_FRAMES, mode="nearest")
    R = local.copy()
    R[:, 0] = _ry(yaw) @ local[:, 0]
    root = np.stack([xz[:, 0], height, xz[:, 1]], -1)
    if foot_lock:
        R = _foot_lock(R, root, off, contact, np.array([m["frame"] for m in moves if m["joined"]], dtype=np.int64))
    # the floor: the lowest foot joint of the whole clip on y = 0, as the takes were imported
    j = forward_kinematics(R, root, off)
    root[:, 1] -= j[:, [7, 8, 10, 11], 1].min()
    meta = {"generator": "core.data.human_moves", "dancer": asdict(dancer), "seed": int(seed), "source": ann.source,
            "moves_from": library.source, "takes": library.take_names, "units": moves}
    motion = Motion(rotations=R.astype(np.float32), root=root.astype(np.float32), offsets=off.astype(np.float32),
                    meta=meta, beats=ann.beats, downbeats=ann.downbeats, silence=ann.silence)
    return Choreography(motion=motion, contact=(contact > 0.5).astype(np.int8), moves=moves, dance_weight=dancing)
