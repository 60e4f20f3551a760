"""The causal beat tracker across an abrupt song switch (docs/experiments/switch-relock.md).

For each ordered pair (A, B) of excerpts of clearly different tempo, the tracker hears A for
``--a-seconds`` then B; at lag 13 (the shipped latency) it is scored on B: how many of B's beats
(librosa's offline beats of B's excerpt) pass before three consecutive reported beats each lie
within 3 frames of one of B's beats (every other beat counts: half time), and its phase error
against B's beats over seconds 0-3 and 3-8 after the switch. Without switches, the per-excerpt
phase error and tempo accuracy (``core.eval.recorded.beat_tracker_probe``) check the steady state.

Variants: whether the tracker is told of the switch (``new_song``), ``min_new_s``, whether
the tempo's period is refined on the comb of its multiples (``refine``), whether a new
song's tempo is adopted only once ``settle`` consecutive estimates agree, and whether a new
song's tempo is scored on the comb of 1-3 periods (``comb``) and its beat path recomputed at
each new tempo (``rescore``). The shipped tracker is "told, min 1 s, comb 3, rescored".

    PYTHONPATH=. python docs/experiments/tracker_switch_probe.py --songs DIR [DIR ...] --out OUT.json
    PYTHONPATH=. python docs/experiments/tracker_switch_probe.py --corpus data/corpus --split val --out OUT.json
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from core.audio import HOP, SR
from core.audio.beat_tracker import BeatTracker
from core.audio.probe import beat_targets
from core.data.quality import track_beats
from core.eval.recorded import Excerpt, beat_tracker_probe
from core.timebase import FPS

LAG = 13


def song_excerpts(dirs: list[str], seconds: float = 30.0) -> list[Excerpt]:
    from core.data.songs import find_songs, load_song

    out = []
    for song in find_songs(dirs):
        y = load_song(song, seconds)[0].astype(np.float32)
        if len(y) < seconds * SR * 0.9:
            continue
        bpm, bt = track_beats(y, SR)
        beats = np.unique(np.round(bt * FPS).astype(np.int64))
        if len(beats) < 8:
            continue
        out.append(Excerpt(song.id, song.package, song.licence, y, 0, beats, float(bpm)))
    return out


def corpus_excerpts(corpus: str, split: str, min_seconds: float = 18.0) -> list[Excerpt]:
    """Whole clips of a synthesized corpus split (their audio, librosa's beats of it)."""
    from core.audio.io import load_audio
    from core.data.index import corpus_clips

    out = []
    for c in corpus_clips(corpus, split):
        y = load_audio(c.audio).astype(np.float32)
        if len(y) < min_seconds * SR:
            continue
        bpm, bt = track_beats(y, SR)
        beats = np.unique(np.round(bt * FPS).astype(np.int64))
        if len(beats) >= 8:
            out.append(Excerpt(c.id, "synth", "project", y, 0, beats, float(bpm)))
    return out


def make_tracker(v: dict) -> BeatTracker:
    return BeatTracker(lag=LAG, min_new_s=v.get("min_new_s", 2.0), refine=v.get("refine", False),
                       settle=v.get("settle", 0), comb=v.get("comb", 0), rescore=v.get("rescore", False))


def relock(tr_beats: np.ndarray, b_beats: np.ndarray, tol: int = 3, run: int = 3) -> int | None:
    """B's beats that pass before ``run`` consecutive tracker beats each lie within ``tol`` of one."""
    if len(tr_beats) < run or len(b_beats) == 0:
        return None
    near = np.min(np.abs(tr_beats[:, None] - b_beats[None, :]), axis=1) <= tol
    for i in range(len(near) - run + 1):
        if near[i:i + run].all():
            return int(np.sum(b_beats < tr_beats[i]))
    return None


def switch_trial(v: dict, a: Excerpt, b: Excerpt, a_s: float, b_s: float) -> dict:
    na, nb = int(a_s * FPS), min(int(b_s * FPS), b.frames)
    y = np.concatenate([a.audio[: na * HOP], b.audio[: nb * HOP]])
    tr = make_tracker(v)
    phase = np.full(na + nb, np.nan)
    beats = []
    for t in range(na + nb):
        if v.get("tell", True) and t == na:
            tr.new_song()
        st = tr.step(y[t * HOP:(t + 1) * HOP])
        if st.frame >= 0:
            phase[st.frame] = tr.phase_at(st.frame)[0]
            if st.beat:
                beats.append(st.frame)
    bb = b.beats[b.beats < nb - LAG] + na
    after = np.array([x for x in beats if x >= na])
    ph_ref, _, valid = beat_targets(b.beats, b.frames)
    err = np.abs((phase[na:na + nb] - ph_ref[:nb] + 0.5) % 1.0 - 0.5)
    ok = valid[:nb] & np.isfinite(err)
    e03 = err[: 3 * FPS][ok[: 3 * FPS]]
    e38 = err[3 * FPS: 8 * FPS][ok[3 * FPS: 8 * FPS]]
    return {"a": a.id, "b": b.id, "bpm_a": a.bpm, "bpm_b": b.bpm, "relock_beats": relock(after, bb),
            "phase_err_0_3s": float(e03.mean()) if len(e03) else None,
            "phase_err_3_8s": float(e38.mean()) if len(e38) else None}


def pairs(ex: list[Excerpt], min_ratio: float = 1.15, max_pairs: int = 40, seed: int = 0) -> list[tuple[int, int]]:
    ps = [(i, j) for i in range(len(ex)) for j in range(len(ex)) if i != j
          and max(ex[i].bpm, ex[j].bpm) / min(ex[i].bpm, ex[j].bpm) >= min_ratio]
    rng = np.random.default_rng(seed)
    if len(ps) > max_pairs:
        ps = [ps[k] for k in sorted(rng.choice(len(ps), max_pairs, replace=False))]
    return ps


VARIANTS = {
    "untold (before)": {"tell": False, "refine": False},
    "told, min 1 s": {"tell": True, "min_new_s": 1.0, "refine": False},
    "told, min 2 s": {"tell": True, "min_new_s": 2.0, "refine": False},
    "told, min 3 s": {"tell": True, "min_new_s": 3.0, "refine": False},
    "untold, refined period": {"tell": False, "refine": True},
    "told, min 2 s, refined period": {"tell": True, "min_new_s": 2.0, "refine": True},
    "told, min 2 s, settle 3": {"tell": True, "min_new_s": 2.0, "settle": 3},
    "told, min 2 s, settle 5": {"tell": True, "min_new_s": 2.0, "settle": 5},
    "told, min 1 s, comb 3, rescored": {"tell": True, "min_new_s": 1.0, "comb": 3, "rescore": True},
    "told, min 0.75 s, comb 3, rescored": {"tell": True, "min_new_s": 0.75, "comb": 3, "rescore": True},
    "told, min 2 s, comb 3, rescored": {"tell": True, "min_new_s": 2.0, "comb": 3, "rescore": True},
    "told, min 1 s, comb 3": {"tell": True, "min_new_s": 1.0, "comb": 3},
    "told, min 1 s, rescored": {"tell": True, "min_new_s": 1.0, "rescore": True},
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--songs", nargs="*", default=[])
    ap.add_argument("--corpus")
    ap.add_argument("--split", default="val")
    ap.add_argument("--out", required=True)
    ap.add_argument("--a-seconds", type=float, default=10.0)
    ap.add_argument("--b-seconds", type=float, default=15.0)
    ap.add_argument("--max-pairs", type=int, default=40)
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS))
    args = ap.parse_args()
    if args.corpus:
        ex = corpus_excerpts(args.corpus, args.split)
    else:
        ex = song_excerpts(args.songs)
    ps = pairs(ex, max_pairs=args.max_pairs)
    res = {"excerpts": len(ex), "pairs": len(ps), "lag": LAG, "a_seconds": args.a_seconds,
           "b_seconds": args.b_seconds, "source": args.corpus or args.songs, "split": args.split, "rows": {}}
    for name in args.variants:
        v = VARIANTS[name]
        trials = [switch_trial(v, ex[i], ex[j], args.a_seconds, args.b_seconds) for i, j in ps]
        rl = [t["relock_beats"] for t in trials]
        steady = beat_tracker_probe_variant(v, ex)
        row = {"relock_within_2_beats": float(np.mean([r is not None and r <= 2 for r in rl])),
               "relock_within_4_beats": float(np.mean([r is not None and r <= 4 for r in rl])),
               "relock_median_beats": float(np.median([r if r is not None else 99 for r in rl])),
               "phase_err_0_3s": float(np.nanmean([t["phase_err_0_3s"] or np.nan for t in trials])),
               "phase_err_3_8s": float(np.nanmean([t["phase_err_3_8s"] or np.nan for t in trials])),
               "steady_phase_err": steady["phase_err"], "steady_tempo_within_4pct": steady.get("within_4pct"),
               "trials": trials}
        res["rows"][name] = row
        print(f"{name:34s} relock<=2 {row['relock_within_2_beats']:.2f} <=4 {row['relock_within_4_beats']:.2f} "
              f"median {row['relock_median_beats']:.1f} | err 0-3s {row['phase_err_0_3s']:.3f} 3-8s "
              f"{row['phase_err_3_8s']:.3f} | steady err {steady['phase_err']} tempo {steady.get('within_4pct')}",
              flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1, default=float))


def beat_tracker_probe_variant(v: dict, ex: list[Excerpt]) -> dict:
    """``beat_tracker_probe`` with this variant's tracker (it builds its own BeatTracker)."""
    import core.audio.beat_tracker as bt

    orig = bt.BeatTracker
    bt.BeatTracker = lambda lag=LAG, **_: make_tracker(v)  # the probe imports it from the module
    try:
        return beat_tracker_probe(ex, lag=LAG)
    finally:
        bt.BeatTracker = orig


if __name__ == "__main__":
    main()
