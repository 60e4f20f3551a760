"""Responsiveness: how fast the streamed dancer stops after a mute, restarts after a resume and
re-locks onto a new tempo after an abrupt switch (``responsiveness``, the ``Script`` of one trial).

Times are music time; the measurements are ``core.eval.streaming``'s.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from core.audio import HOP
from core.data.index import corpus_clips
from core.engine import Controls
from core.eval.engines import StreamFactory, check_controls, log, make_engine, resolve_bundle
from core.eval.tracks import Track, load_track
from core.timebase import FPS


@dataclass(frozen=True)
class Script:
    """The scripted session of one responsiveness trial (seconds)."""

    play_s: float = 10.0  # track A plays
    mute_s: float = 6.0  # then silence
    resume_s: float = 8.0  # then A again
    switch_s: float = 10.0  # then an abrupt switch to track B

    @property
    def total_s(self) -> float:
        return self.play_s + self.mute_s + self.resume_s + self.switch_s

    def frames(self) -> dict[str, int]:
        f = lambda s: int(round(s * FPS))  # noqa: E731
        return {"mute": f(self.play_s), "resume": f(self.play_s + self.mute_s),
                "switch": f(self.play_s + self.mute_s + self.resume_s), "end": f(self.total_s)}


def _find_music_window(tr: Track, need: int, step: int = FPS) -> int | None:
    """The first offset (frames) from which ``need`` frames of the track are free of silence,
    or None if there is none."""
    sil = tr.silent_mask()
    n = len(sil)
    if n < need:
        return None if sil.any() else 0
    c = np.concatenate([[0], np.cumsum(sil)])
    for off in range(0, n - need + 1, step):
        if c[off + need] - c[off] == 0:
            return off
    return None


def _music_window(tr: Track, need: int, step: int = FPS) -> int:
    """``_find_music_window``, or 0 if there is none (the track is then looped from its start)."""
    off = _find_music_window(tr, need, step)
    return 0 if off is None else off


def _looped_beats(tr: Track, offset: int, start: int, n: int) -> np.ndarray:
    """Beats of the track played from ``offset`` (frames), looped, placed at program frame
    ``start``, within [start, start + n)."""
    period = len(tr.audio) / HOP
    out = []
    k = 0
    while k * period - offset < n + 1 and k < 1000:
        b = tr.beats + k * period - offset
        out.append(b[(b >= 0) & (b < n)])
        k += 1
    b = np.concatenate(out) if out else np.zeros(0)
    return np.unique(np.round(b).astype(np.int64)) + int(start)


def _stats(values: Sequence[float | None]) -> dict[str, Any]:
    v = [float(x) for x in values if x is not None]
    return {"mean": float(np.mean(v)) if v else None, "median": float(np.median(v)) if v else None,
            "n": len(v), "n_never": sum(x is None for x in values), "per_trial": list(values)}


def responsiveness(checkpoint, corpus_dir: str | Path, controls: Controls = Controls(), n_trials: int = 4,
                   seed: int = 0, script: Script = Script(), split: str = "test", min_tempo_ratio: float = 1.15,
                   return_joints: bool = False, stream_factory: StreamFactory | None = None,
                   verbose: bool = False) -> dict[str, Any]:
    """Scripted sessions on test tracks: track A for ``play_s``, muted for ``mute_s``, A again
    for ``resume_s``, then an abrupt switch to a track B of a clearly different tempo for
    ``switch_s``. Per trial (seed ``seed + k``, a different A/B pair where the split allows):

    - ``stop_s``: after the mute, seconds until mean joint speed stays below 10% of the dancing
      level (median speed over the second half of A's first play) for 0.25 s;
      ``stop_s_gt_level``: the same against the corpus dancer's level on those frames of A
      (``gt_dancing_level_mps``; ``dancing_level_over_gt`` says how calm the stream was), and
      ``muted_speed_mps``, the median speed over the mute's last second;
    - ``restart_s``: after the resume, seconds until it stays above 50% of that level;
    - ``realign_beats`` / ``realign_s``: after the switch, B's beats (its annotated beats
      placed at the switch) that pass before three consecutive motion beats each lie within
      ±3 frames of one of them (``core.eval.streaming.beat_realign``; half time counts), and
      the time of that beat; ``realign_beats_antiphase``, the same against B's beats shifted
      by half a beat: the chance level of the count (a motion that follows B's beat aligns
      later, or never, with the shifted grid);
    - ``bas_before`` (A, resumed part) and ``bas_after`` (B) against the played beats.

    Times are in music time (what the studio shows, its audio delayed by the latency); add
    ``latency_s`` for the delay from a live input. ``None`` = did not happen within the part.
    Track A is always from ``split``; with a single such track, B comes from val (or train).
    Returns per-trial values, mean/median over trials, the speed curves and event frames."""
    from core.audio.sources import ArraySource
    from core.eval.metrics import PROTOCOLS, clip_bas
    from core.eval.streaming import beat_realign, reaction_time
    from core.motion.speed import mean_joint_speed
    from core.generate import generate, schedule_events

    if n_trials < 1:
        raise ValueError(f"n_trials must be >= 1, got {n_trials}")
    bundle = resolve_bundle(checkpoint)
    if stream_factory is None:
        check_controls(bundle, controls)
    clips = corpus_clips(corpus_dir, split)
    warns: list[str] = []
    n_a = len(clips)
    if n_a < 2:  # track B (only the switch target) may come from another split
        for other in ("val", "train"):
            try:
                extra = [c for c in corpus_clips(corpus_dir, other) if c.id not in {x.id for x in clips}]
            except ValueError:
                continue
            if extra:
                clips = clips + extra
                warns.append(f"only {n_a} {split} track(s) with audio: the switch targets (track B) come from "
                             f"the {other} split")
                break
        if len(clips) < 2:
            raise ValueError(f"responsiveness needs at least two tracks with audio (a {split} track and another to "
                             f"switch to), found {len(clips)}")
    tracks = [load_track(c) for c in clips]
    ev = script.frames()
    # Track A must play its whole part without a gap of its own (a silence in the track right
    # after the resume would count as "does not restart"): prefer those that can.
    ok = [i for i in range(n_a) if _find_music_window(tracks[i], ev["switch"]) is not None]
    if ok and len(ok) < n_a:
        warns.append(f"{n_a - len(ok)} of the {n_a} {split} tracks have no {ev['switch'] / FPS:.0f} s without a "
                     f"silence: track A is drawn from the other {len(ok)}")
        order = ok + [i for i in range(n_a) if i not in ok]
        tracks = [tracks[i] for i in order] + tracks[n_a:]
        clips = [clips[i] for i in order] + clips[n_a:]
        n_a = len(ok)
    bpm = np.array([t.bpm for t in tracks])
    proto = PROTOCOLS["bailando"]
    trials, curves, joints_out = [], [], []
    for k in range(n_trials):
        a = k % n_a
        others = [j for j in range(len(tracks)) if j != a]
        # B, too, should play its part without a silence of its own where one can
        others = [j for j in others if _find_music_window(tracks[j], ev["end"] - ev["switch"]) is not None] or others
        contrast = [abs(np.log(max(bpm[j], 1e-6) / max(bpm[a], 1e-6))) for j in others]
        order = [others[i] for i in np.argsort(contrast)[::-1]]
        b = order[(k // n_a) % len(order)]
        ratio = float(max(bpm[a], bpm[b]) / max(min(bpm[a], bpm[b]), 1e-6))
        if ratio < min_tempo_ratio:
            warns.append(f"trial {k}: tempo contrast {bpm[a]:.0f} vs {bpm[b]:.0f} bpm is below {min_tempo_ratio:g}x "
                         f"(no test track pair differs more)")
        TA, TB = tracks[a], tracks[b]
        off_a = _music_window(TA, ev["switch"])
        off_b = _music_window(TB, ev["end"] - ev["switch"])
        sources = [ArraySource(TA.audio[off_a * HOP:], name=TA.clip.id, loop=True),
                   ArraySource(TB.audio[off_b * HOP:], name=TB.clip.id, loop=True)]
        events = schedule_events(2, [ev["switch"] / FPS], [(ev["mute"] / FPS, ev["resume"] / FPS)])
        ctl = dataclasses.replace(controls, seed=int(seed) + k)
        eng = stream_factory(bundle, ctl) if stream_factory is not None else make_engine(bundle, ctl)
        frames, _ = generate(eng, sources, script.total_s, events)
        joints = np.stack([f.joints for f in frames]).astype(np.float64)
        speed = mean_joint_speed(joints)
        m, r, s, e = ev["mute"], ev["resume"], ev["switch"], ev["end"]
        lo = m - max(1, m // 2)  # the dancing level: the second half of A's first play
        level = float(np.median(speed[lo:m]))
        res: dict[str, Any] = {"trial": k, "seed": ctl.seed, "track_a": TA.clip.id, "track_b": TB.clip.id,
                               "bpm_a": float(bpm[a]), "bpm_b": float(bpm[b]), "tempo_ratio": ratio,
                               "offset_a_s": off_a / FPS, "offset_b_s": off_b / FPS, "dancing_level_mps": level}
        if level > 0:
            st = reaction_time(speed[:r], m, "stop", level=level, thresh=0.1)
            rs = reaction_time(speed[:s], r, "start", level=level, thresh=0.5)
        else:
            st = rs = None
            warns.append(f"trial {k}: the body does not move before the mute (dancing level 0)")
        res["stop_s"] = None if st is None else st / FPS
        res["restart_s"] = None if rs is None else rs / FPS
        muted = float(np.median(speed[max(m, r - FPS):r]))
        res["muted_speed_ratio"] = muted / level if level > 0 else None
        res["muted_speed_mps"] = muted
        # The corpus dancer's level on the same frames of track A: a calm stream has a low level
        # of its own, and 10 % of it can sit below the idle sway of standing still.
        gt_speed = mean_joint_speed(np.asarray(TA.joints, np.float64))
        gt_win = gt_speed[np.arange(off_a + lo, off_a + m) % len(gt_speed)]
        gt_level = float(np.median(gt_win))
        res["gt_dancing_level_mps"] = gt_level
        res["dancing_level_over_gt"] = level / gt_level if gt_level > 0 else None
        st_gt = reaction_time(speed[:r], m, "stop", level=gt_level, thresh=0.1) if gt_level > 0 else None
        res["stop_s_gt_level"] = None if st_gt is None else st_gt / FPS
        beats_b = _looped_beats(TB, off_b, s, e - s)
        beats_a = _looped_beats(TA, off_a, 0, s)
        ra = beat_realign(joints[:e], beats_b, s)
        res["realign_beats"] = ra
        after = beats_b[beats_b >= s]
        res["realign_s"] = None if ra is None or ra >= len(after) else float((after[ra] - s) / FPS)
        period = float(np.median(np.diff(after))) if len(after) > 1 else 0.0
        res["realign_beats_antiphase"] = (beat_realign(joints[:e], np.round(after + period / 2).astype(np.int64), s)
                                          if period > 0 else None)
        for name, lo, hi, bt in (("bas_before", r, s, beats_a), ("bas_after", s, e, beats_b)):
            try:
                res[name] = clip_bas(joints[lo:hi], bt[(bt >= lo) & (bt < hi)] - lo, proto)
            except ValueError:
                res[name] = None
        res["tick_ms_p50"] = float(np.median([f.tick_ms for f in frames]))
        res["latency_frames"] = int(eng.latency_frames)
        trials.append(res)
        curves.append(speed.astype(np.float32))
        if return_joints:
            joints_out.append(joints.astype(np.float32))
        log(verbose, f"responsiveness trial {k + 1}/{n_trials}: stop {res['stop_s']} s, restart {res['restart_s']} s, "
                      f"realign {res['realign_beats']} beats")
    lat = trials[0]["latency_frames"]
    out: dict[str, Any] = {
        "script": dataclasses.asdict(script), "events_frames": ev, "n_trials": n_trials,
        "controls": dataclasses.asdict(controls), "latency_frames": lat, "latency_s": lat / FPS,
        "stop_s": _stats([t["stop_s"] for t in trials]), "restart_s": _stats([t["restart_s"] for t in trials]),
        "stop_s_gt_level": _stats([t["stop_s_gt_level"] for t in trials]),
        "dancing_level_over_gt": _stats([t["dancing_level_over_gt"] for t in trials]),
        "realign_beats": _stats([t["realign_beats"] for t in trials]),
        "realign_s": _stats([t["realign_s"] for t in trials]),
        "realign_beats_antiphase": _stats([t["realign_beats_antiphase"] for t in trials]),
        "bas_before": _stats([t["bas_before"] for t in trials]), "bas_after": _stats([t["bas_after"] for t in trials]),
        "trials": trials, "speed_curves": [np.round(c, 4).tolist() for c in curves], "fps": FPS, "warnings": warns,
    }
    if return_joints:
        out["joints"] = joints_out
    return out
