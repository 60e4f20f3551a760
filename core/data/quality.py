"""Quality checks of the corpus (and of any motion with music beats).

Definitions (thresholds are module constants, reported with the figures):

- beat F-measure: librosa's offline ``beat_track`` (default settings) on the audio vs the
  annotated beat times; a hit is an estimate within ±70 ms of an unmatched reference beat
  (greedy one-to-one, as mir_eval); F = 2PR/(P+R). A track is an *octave error* when the
  tracker's tempo is ~2x or ~0.5x the annotated median tempo (within 8%); F is reported for
  all tracks and for the rest.
- BAS (Bailando): motion beats = local minima of the Gaussian-smoothed (sigma 3 frames)
  mean joint speed; score = mean over music beats of exp(-d^2 / (2 * 3^2)), d = frames to
  the nearest motion beat.
- stillness: for each silence of >= 1 s, mean joint speed over [start + 0.5 s, end) divided
  by the clip's mean joint speed while the music plays; passes below 0.1.
- foot skating: a toe joint (SMPL "foot") below 5 cm whose horizontal speed exceeds
  0.3 m/s (central differences); share of all foot-frames. The same with 2.5 cm / 0.5 m/s
  is reported too, as is the slide of feet the choreographer marked planted.
- floor: lowest joint height; share of frames with any joint below -1 cm.
- speed: max and 99.9th percentile joint speed (m/s); a human's hands peak near 10 m/s.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from core.timebase import FPS
BEAT_TOL_S = 0.07
BAS_SIGMA = 3.0
SKATE_HEIGHT = 0.05
SKATE_SPEED = 0.3
STILL_DELAY_S = 0.5
STILL_RATIO = 0.1
TOES = (10, 11)


def beat_fmeasure(ref: np.ndarray, est: np.ndarray, tol: float = BEAT_TOL_S) -> float:
    """F-measure of estimated beat times against reference times (seconds)."""
    ref, est = np.sort(np.asarray(ref, float)), np.sort(np.asarray(est, float))
    if len(ref) == 0 and len(est) == 0:
        return 1.0
    if len(ref) == 0 or len(est) == 0:
        return 0.0
    used = np.zeros(len(est), bool)
    hits = 0
    for r in ref:
        d = np.abs(est - r)
        d[used] = np.inf
        j = int(np.argmin(d))
        if d[j] <= tol:
            used[j] = True
            hits += 1
    if hits == 0:
        return 0.0
    p, rc = hits / len(est), hits / len(ref)
    return float(2 * p * rc / (p + rc))


def is_octave_error(tracker_bpm: float, true_bpm: float, tol: float = 0.08) -> bool:
    if tracker_bpm <= 0 or true_bpm <= 0:
        return False
    r = tracker_bpm / true_bpm
    return bool(abs(r / 2 - 1) < tol or abs(r * 2 - 1) < tol)


def track_beats(audio: np.ndarray, sr: int = 22050) -> tuple[float, np.ndarray]:
    """librosa's offline tracker with its defaults: (tempo bpm, beat times s)."""
    import librosa

    tempo, bt = librosa.beat.beat_track(y=np.asarray(audio, np.float32), sr=sr, units="time")
    return float(np.atleast_1d(tempo)[0]), np.asarray(bt, float)


def joint_speed(joints: np.ndarray, fps: int = FPS) -> np.ndarray:
    """(T-1,) mean joint speed (m/s) between consecutive frames."""
    return np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean(-1) * fps


def motion_beats(joints: np.ndarray, sigma: float = BAS_SIGMA) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import argrelextrema

    v = gaussian_filter1d(joint_speed(joints), sigma)
    return argrelextrema(v, np.less)[0]


def bas(joints: np.ndarray, music_beats: np.ndarray, sigma: float = BAS_SIGMA) -> float:
    """Beat alignment score (Bailando) of a clip; ``music_beats`` in frames."""
    mb = motion_beats(joints, sigma)
    b = np.asarray(music_beats, float)
    if len(b) == 0 or len(mb) == 0:
        return 0.0
    d = np.min(np.abs(b[:, None] - mb[None, :]), axis=1)
    return float(np.mean(np.exp(-d ** 2 / (2 * 9.0))))


def stillness(joints: np.ndarray, silence: np.ndarray, fps: int = FPS) -> list[float]:
    """Per silence of >= 1 s: speed over [start + 0.5 s, end) / speed while dancing."""
    v = joint_speed(joints, fps)
    T = len(v)
    if silence is None or len(silence) == 0:
        return []
    quiet = np.zeros(T, bool)
    for a, b in silence:
        quiet[a:b] = True
    # "dancing": away from silences by a second on both sides
    near = np.convolve(quiet.astype(float), np.ones(2 * fps + 1), "same") > 0
    dance = v[~near]
    ref = float(dance.mean()) if len(dance) else float(v.mean())
    out = []
    for a, b in silence:
        if b - a < fps:
            continue
        s = v[int(a + STILL_DELAY_S * fps):min(b, T)]
        if len(s):
            out.append(float(s.mean() / max(ref, 1e-9)))
    return out


def foot_metrics(joints: np.ndarray, contact: np.ndarray | None = None, fps: int = FPS) -> dict[str, float]:
    J = np.asarray(joints, float)
    vel = np.zeros_like(J[:, list(TOES)])
    vel[1:-1] = (J[2:, list(TOES)] - J[:-2, list(TOES)]) * fps / 2
    hs = np.linalg.norm(vel[..., [0, 2]], axis=-1)
    y = J[:, list(TOES), 1]
    out = {"skate_share": float(np.mean((y < SKATE_HEIGHT) & (hs > SKATE_SPEED))),
           "skate_share_2p5cm_0p5ms": float(np.mean((y < 0.025) & (hs > 0.5))),
           "min_height": float(J[..., 1].min()),
           "penetration_share": float(np.mean(J[..., 1].min(-1) < -0.01))}
    if contact is not None:
        c = np.asarray(contact) > 0
        slides = []
        for fi, j in enumerate((7, 8)):
            both = c[1:, fi] & c[:-1, fi]
            d = np.linalg.norm(np.diff(J[:, j], axis=0), axis=-1)[both]
            slides.append(float(d.max()) if len(d) else 0.0)
        out["planted_slide_max_m"] = max(slides)
    sp = np.linalg.norm(np.diff(J, axis=0), axis=-1) * fps
    out["speed_max"] = float(sp.max())
    out["speed_p999"] = float(np.percentile(sp, 99.9))
    return out


def quality_report(corpus_dir: str | Path, max_clips: int | None = None, beat_tracks: int | None = None) -> dict[str, Any]:
    """All checks over a corpus directory; per style and overall."""
    import soundfile as sf

    from core.data.index import corpus_clips
    from core.motion.io import load_motion

    d = Path(corpus_dir)
    clips = sorted(corpus_clips(d, None, require_audio=False), key=lambda c: c.id)[: max_clips or None]
    per: dict[str, dict[str, list]] = {}
    tracked: dict[str, dict[str, Any]] = {}
    all_still, fk_err = [], 0.0
    for c in clips:
        st = c.entry.get("style", "unknown")
        P = per.setdefault(st, {"bas": [], "f": [], "oct": [], "skate": [], "skate2": [], "slide": [], "minh": [],
                                "pen": [], "vmax": [], "v999": [], "still": []})
        m = load_motion(c.motion)
        with np.load(c.motion, allow_pickle=False) as z:
            extra = {k: z[k] for k in ("beat_times", "contact") if k in z.files}
        from core.motion.fk import forward_kinematics

        fk = forward_kinematics(m.rotations.astype(np.float64), m.root.astype(np.float64), m.offsets.astype(np.float64))
        fk_err = max(fk_err, float(np.abs(fk - m.joints).max()))
        P["bas"].append(bas(m.joints, m.beats if m.beats is not None else []))
        fm = foot_metrics(m.joints, extra.get("contact"))
        P["skate"].append(fm["skate_share"])
        P["skate2"].append(fm["skate_share_2p5cm_0p5ms"])
        P["slide"].append(fm.get("planted_slide_max_m", np.nan))
        P["minh"].append(fm["min_height"])
        P["pen"].append(fm["penetration_share"])
        P["vmax"].append(fm["speed_max"])
        P["v999"].append(fm["speed_p999"])
        s = stillness(m.joints, m.silence if m.silence is not None else np.zeros((0, 2), int))
        P["still"] += s
        all_still += s
        audio = c.entry.get("audio")
        if audio and audio not in tracked and (beat_tracks is None or len(tracked) < beat_tracks):
            if not c.audio.is_file():
                raise FileNotFoundError(f"{d}: audio file {c.audio} of clip {c.id!r} is missing")
            y, sr = sf.read(str(c.audio), dtype="float32")
            ref = extra.get("beat_times", m.beats / FPS if m.beats is not None else np.zeros(0))
            tempo, est = track_beats(y, sr)
            true_bpm = float(c.entry.get("bpm") or (60 / np.median(np.diff(ref)) if len(ref) > 1 else 0))
            f = beat_fmeasure(ref, est)
            octv = is_octave_error(tempo, true_bpm)
            tracked[audio] = {"f": f, "oct": octv, "tempo": tempo, "bpm": true_bpm}
            P["f"].append(f)
            P["oct"].append(octv)

    def summary(P):
        f = np.asarray(P["f"], float)
        o = np.asarray(P["oct"], bool)
        return {"clips": len(P["bas"]), "bas": _m(P["bas"]), "beat_f": _m(f), "beat_f_no_octave": _m(f[~o]) if len(f) else None,
                "octave_errors": int(o.sum()), "tracks_beat_checked": int(len(f)),
                "skate_share": _m(P["skate"]), "skate_share_2p5cm_0p5ms": _m(P["skate2"]),
                "planted_slide_max_m": _max(P["slide"]), "min_height_m": _min(P["minh"]),
                "penetration_share": _m(P["pen"]), "speed_max_ms": _max(P["vmax"]), "speed_p999_ms": _max(P["v999"]),
                "stillness_ratio_max": _max(P["still"]), "silences_checked": len(P["still"])}

    merged: dict[str, list] = {}
    for P in per.values():
        for k, v in P.items():
            merged.setdefault(k, []).extend(v)
    overall = summary(merged) if merged else {}
    overall["stillness_pass"] = bool(all(s < STILL_RATIO for s in all_still))
    overall["fk_max_err_m"] = fk_err
    return {"corpus": str(d), "clips": len(clips), "overall": overall,
            "per_style": {k: summary(v) for k, v in sorted(per.items())},
            "thresholds": {"beat_tol_s": BEAT_TOL_S, "bas_sigma_frames": BAS_SIGMA, "skate_height_m": SKATE_HEIGHT,
                           "skate_speed_ms": SKATE_SPEED, "still_delay_s": STILL_DELAY_S, "still_ratio": STILL_RATIO}}


def _m(x) -> float | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return round(float(x.mean()), 4) if len(x) else None


def _max(x) -> float | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return round(float(x.max()), 4) if len(x) else None


def _min(x) -> float | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return round(float(x.min()), 5) if len(x) else None
