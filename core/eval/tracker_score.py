"""The causal beat tracker scored as beat trackers are, beside library trackers.

For each song excerpt (``core.eval.recorded.song_excerpts``: 30 s from the middle, librosa's
offline beats as the reference) every tracker runs from the excerpt's start, as the stream
would hear it, and its beats are scored with mir_eval's beat measures:

- ``f_measure``: share of beats within +-70 ms of a reference beat (precision and recall);
- ``cmlt``: correct metrical level, total: the share of beats in correct runs (phase and
  period within 17.5 %) at the reference's own level;
- ``amlt``: the same, allowing double / half tempo and the off-beat.

mir_eval leaves out the first 5 s of both sequences (its ``trim_beats``), so these measure the
steady state; the start-up is measured on its own:

- ``lock_s``: time from the start to the first of four consecutive beats that each fall within
  70 ms of consecutive reference beats (a lock at the reference's level; ``lock_aml_s`` allows
  the other levels), per song, median over songs; songs that never lock are counted
  (``never_locked``) and left out of the median;
- ``switch_lock_s``: the same after a switch: ``switch_lead_s`` (10) of the previous excerpt,
  then the song, the tracker told of the new song where the engine tells it
  (``BeatTracker.new_song``), timed from the switch.

Trackers (``TRACKERS``):

- ``discoforcing``: ``core.audio.beat_tracker`` as beat lock reads it, ``lag`` frames behind
  the audio head (the engine's latency; ``causal_beat_times``);
- ``librosa_causal``: librosa's ``beat_track`` run every ``0.5 s`` on the last 8 s heard, each
  run's beats kept where they fall between the last run's and this run's shown time (``lag``
  behind the head), so it is causal at the same latency;
- ``aubio``: aubio's online ``tempo`` (GPL-3; in another interpreter, ``aubio_python``), a beat
  kept only if aubio reports it no later than ``lag`` after it;
- ``librosa_offline``: the reference itself (1.0 by construction); the ceiling a causal
  tracker is measured against.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from core.audio.io import HOP, SR
from core.timebase import FPS

WINDOW_S = 0.07  # mir_eval's F-measure window
LOCK_RUN = 4  # consecutive correct beats that make a lock
SWITCH_LEAD_S = 10.0  # seconds of the previous song before a switch
LIBROSA_WINDOW_S, LIBROSA_EVERY_S = 8.0, 0.5


# --------------------------------------------------------------------------- trackers

def discoforcing_beats(audio: np.ndarray, lag: int, switch_s: float | None = None,
                       params: dict | None = None) -> np.ndarray:
    """Beat times (s) the project's tracker gives beat lock, ``lag`` frames behind the head."""
    from core.audio.beat_tracker import causal_beat_times

    at = () if switch_s is None else (int(round(switch_s * FPS)),)
    return causal_beat_times(audio, lag, new_song_at=at, params=params)


def librosa_causal_beats(audio: np.ndarray, lag: int, switch_s: float | None = None,
                         window_s: float = LIBROSA_WINDOW_S, every_s: float = LIBROSA_EVERY_S) -> np.ndarray:
    """librosa's offline tracker on a sliding window of the past (see the module doc). At a
    switch the window restarts on the new song (it is told, as the project's tracker is)."""
    import librosa

    a = np.asarray(audio, np.float32)
    dur = len(a) / SR
    lag_s = lag / FPS
    out: list[float] = []
    shown_prev = -np.inf
    head = every_s
    while head <= dur + 1e-9:
        start = max(0.0, head - window_s)
        if switch_s is not None and head > switch_s:
            start = max(start, switch_s)
        shown = head - lag_s
        if head - start >= 2.0:  # under 2 s there is not a tempo to read
            seg = a[int(start * SR):int(head * SR)]
            _, bt = librosa.beat.beat_track(y=seg, sr=SR, units="time")
            bt = np.asarray(bt, float) + start
            out += [float(b) for b in bt if shown_prev < b <= shown]
        shown_prev = max(shown_prev, shown) if head - start >= 2.0 else shown_prev
        head += every_s
    return np.asarray(sorted(out))


AUBIO_SCRIPT = r"""
import json, sys
import aubio
sr, lag_s = int(sys.argv[1]), float(sys.argv[2])
hop, win = 256, 512  # aubio's defaults (512 / 1024 at 44.1 kHz) in seconds, at 22.05 kHz
res = {}
for path, switch in json.loads(sys.stdin.read()):
    src = aubio.source(path, sr, hop)
    tempo = aubio.tempo("default", win, hop, sr)
    beats, n = [], 0
    while True:
        x, read = src()
        now = n / sr
        if switch is not None and now <= switch < now + hop / sr:
            tempo = aubio.tempo("default", win, hop, sr)
        if tempo(x)[0]:
            b = float(tempo.get_last_s())
            if switch is not None and now >= switch:
                b += switch  # a fresh tempo object counts from the switch
            if now + read / sr - b <= lag_s:
                beats.append(b)
        n += read
        if read < hop:
            break
    res[path] = beats
print(json.dumps(res))
"""


def aubio_beats_many(audios: Sequence[np.ndarray], lag: int, python: str,
                     switches: Sequence[float | None] | None = None) -> list[np.ndarray]:
    """aubio's online beats for each audio, run by ``python`` (an interpreter with aubio)."""
    import soundfile as sf

    switches = list(switches) if switches is not None else [None] * len(audios)
    with tempfile.TemporaryDirectory() as tmp:
        jobs = []
        for i, a in enumerate(audios):
            p = str(Path(tmp) / f"{i}.wav")
            sf.write(p, np.asarray(a, np.float32), SR)
            jobs.append([p, switches[i]])
        r = subprocess.run([python, "-c", AUBIO_SCRIPT, str(SR), str(lag / FPS)], input=json.dumps(jobs),
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"aubio run by {python} failed: {r.stderr.strip()[-400:]}")
        res = json.loads(r.stdout)
        return [np.asarray(res[j[0]], float) for j in jobs]


# --------------------------------------------------------------------------- measures

def _variants(ref: np.ndarray) -> list[np.ndarray]:
    """The reference at its own level, then the other levels AMLt accepts: off-beat, double,
    half (odd and even beats)."""
    if len(ref) < 2:
        return [ref]
    mid = (ref[:-1] + ref[1:]) / 2.0
    double = np.sort(np.concatenate([ref, mid]))
    return [ref, mid, double, ref[0::2], ref[1::2]]


def lock_time(est: np.ndarray, ref: np.ndarray, window: float = WINDOW_S, run: int = LOCK_RUN) -> float | None:
    """Seconds to the first of ``run`` consecutive estimated beats that each lie within
    ``window`` of consecutive reference beats; None when that never happens."""
    est, ref = np.asarray(est, float), np.asarray(ref, float)
    if len(est) < run or len(ref) < run:
        return None
    j = np.searchsorted(ref, est)
    best = np.full(len(est), -1)
    for i, e in enumerate(est):  # the nearest reference beat within the window
        c = [k for k in (j[i] - 1, j[i]) if 0 <= k < len(ref) and abs(ref[k] - e) <= window]
        if c:
            best[i] = min(c, key=lambda k: abs(ref[k] - e))
    for i in range(len(est) - run + 1):
        ks = best[i:i + run]
        if (ks >= 0).all() and (np.diff(ks) == 1).all():
            return float(est[i])
    return None


def lock_time_aml(est: np.ndarray, ref: np.ndarray) -> float | None:
    """``lock_time`` at whichever metrical level (``_variants``) locks first."""
    ts = [t for t in (lock_time(est, v) for v in _variants(ref)) if t is not None]
    return min(ts) if ts else None


def beat_scores(est: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """mir_eval's F-measure (+-70 ms), CMLt and AMLt after its 5-s trim."""
    import mir_eval

    r = mir_eval.beat.trim_beats(np.asarray(ref, float))
    e = mir_eval.beat.trim_beats(np.asarray(est, float))
    f = mir_eval.beat.f_measure(r, e, f_measure_threshold=WINDOW_S)
    _, cmlt, _, amlt = mir_eval.beat.continuity(r, e)
    return {"f_measure": float(f), "cmlt": float(cmlt), "amlt": float(amlt)}


# --------------------------------------------------------------------------- the table

def _summ(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    def med(key: str) -> float | None:
        v = [r[key] for r in rows if r.get(key) is not None]
        return round(float(np.median(v)), 3) if v else None

    out: dict[str, Any] = {"songs": len(rows)}
    for k in ("f_measure", "cmlt", "amlt"):
        out[k] = round(float(np.mean([r[k] for r in rows])), 4)
    for k in ("lock_s", "lock_aml_s", "switch_lock_s", "switch_lock_aml_s"):
        if any(k in r for r in rows):
            out[k] = med(k)
            out[f"{k}_never"] = sum(1 for r in rows if k in r and r[k] is None)
    return out


def score_tracker(name: str, beats_fn: Callable[..., np.ndarray], excerpts: Sequence[Any], lag: int,
                  switches: bool = True, batch_fn: Callable[..., list[np.ndarray]] | None = None,
                  lead_s: float = SWITCH_LEAD_S) -> dict[str, Any]:
    """One tracker on every excerpt (from its start, and after a switch from the previous
    excerpt's last ``lead_s``): per song and pooled (mean F / CMLt / AMLt, median lock times),
    per package, genre and tempo band. ``batch_fn(audios, lag, switches)`` runs a tracker that
    works on many songs at once (aubio, in another interpreter) instead of ``beats_fn``."""
    from core.eval.recorded import tempo_band

    t0 = time.perf_counter()
    n = len(excerpts)
    starts = [e.audio for e in excerpts]
    pairs, at = [], []
    if switches and n >= 2:
        lead = int(round(lead_s * FPS)) * HOP
        for i, e in enumerate(excerpts):
            prev = excerpts[(i - 1) % n].audio
            pairs.append(np.concatenate([prev[-lead:], e.audio]))
            at.append(lead / SR)
    if batch_fn is not None:
        est_start = batch_fn(starts, lag, [None] * n)
        est_switch = batch_fn(pairs, lag, at) if pairs else []
    else:
        est_start = [beats_fn(a, lag) for a in starts]
        est_switch = [beats_fn(a, lag, s) for a, s in zip(pairs, at)]
    rows = []
    for i, e in enumerate(excerpts):
        ref = np.asarray(e.beats, float) / FPS
        est = np.asarray(est_start[i], float)
        row = {"id": e.id, "package": e.package, "genre": getattr(e, "genre", ""), "bpm": round(e.bpm, 1),
               "band": tempo_band(e.bpm), **{k: round(v, 4) for k, v in beat_scores(est, ref).items()},
               "lock_s": lock_time(est, ref), "lock_aml_s": lock_time_aml(est, ref), "beats": len(est)}
        if est_switch:
            s = at[i]
            sw = np.asarray(est_switch[i], float)
            sw = sw[sw >= s] - s
            row["switch_lock_s"] = lock_time(sw, ref)
            row["switch_lock_aml_s"] = lock_time_aml(sw, ref)
        rows.append(row)

    def group(key: str) -> dict[str, Any]:
        return {g: _summ([r for r in rows if r[key] == g]) for g in sorted({r[key] for r in rows})}

    return {"tracker": name, "lag_frames": int(lag), "overall": _summ(rows), "per_band": group("band"),
            "per_package": group("package"), "per_genre": group("genre"), "songs": rows,
            "elapsed_s": round(time.perf_counter() - t0, 1)}


TRACKERS = ("discoforcing", "librosa_causal", "aubio", "librosa_offline")


def tracker_table(excerpts: Sequence[Any], lag: int, trackers: Sequence[str] = ("discoforcing", "librosa_causal",
                                                                                 "librosa_offline"),
                  aubio_python: str | None = None, variants: dict[str, dict] | None = None,
                  switches: bool = True, verbose: bool = False) -> dict[str, Any]:
    """Every tracker of ``trackers`` (``TRACKERS``) and every ``variants`` entry (a name and
    ``BeatTracker`` arguments: the project's tracker changed) scored on ``excerpts``."""
    unknown = [t for t in trackers if t not in TRACKERS]
    if unknown:
        raise ValueError(f"unknown tracker(s) {unknown} (known: {', '.join(TRACKERS)})")
    if "aubio" in trackers and not aubio_python:
        raise ValueError("the aubio row needs aubio_python: an interpreter with aubio installed (GPL-3, "
                         "not a dependency of this project)")
    rows: dict[str, Any] = {}
    for t in trackers:
        if t == "discoforcing":
            rows[t] = score_tracker(t, discoforcing_beats, excerpts, lag, switches)
        elif t == "librosa_causal":
            rows[t] = score_tracker(t, librosa_causal_beats, excerpts, lag, switches)
        elif t == "aubio":
            rows[t] = score_tracker(t, None, excerpts, lag, switches,  # type: ignore[arg-type]
                                    batch_fn=lambda a, lg, s: aubio_beats_many(a, lg, aubio_python, s))
        else:  # the reference itself
            rows[t] = _reference_row(excerpts)
        if verbose:
            print(f"[tracker] {t}: {json.dumps(rows[t]['overall'])}", file=sys.stderr, flush=True)
    for name, params in (variants or {}).items():
        fn = (lambda a, lg, s=None, _p=params: discoforcing_beats(a, lg, s, _p))
        rows[name] = score_tracker(name, fn, excerpts, lag, switches)
        rows[name]["params"] = params
        if verbose:
            print(f"[tracker] {name}: {json.dumps(rows[name]['overall'])}", file=sys.stderr, flush=True)
    return {"songs": len(excerpts), "lag_frames": int(lag), "lag_ms": round(1000 * lag / FPS, 1),
            "reference": "librosa.beat.beat_track (defaults) on each 30-s excerpt", "window_s": WINDOW_S,
            "lock_run": LOCK_RUN, "switch_lead_s": SWITCH_LEAD_S, "rows": rows}


def _reference_row(excerpts: Sequence[Any]) -> dict[str, Any]:
    """librosa offline against itself: the ceiling (1.0), its lock time the first reference beats'."""
    from core.eval.recorded import tempo_band

    rows = []
    for e in excerpts:
        ref = np.asarray(e.beats, float) / FPS
        rows.append({"id": e.id, "package": e.package, "genre": getattr(e, "genre", ""), "bpm": round(e.bpm, 1),
                     "band": tempo_band(e.bpm), **beat_scores(ref, ref), "lock_s": lock_time(ref, ref),
                     "lock_aml_s": lock_time(ref, ref), "beats": len(ref)})
    return {"tracker": "librosa_offline", "lag_frames": None, "overall": _summ(rows), "songs": rows,
            "note": "the reference itself: offline, it hears the whole excerpt"}


# --------------------------------------------------------------------------- markdown

def table_markdown(res: dict[str, Any], title: str = "") -> str:
    """The table as markdown: one row per tracker, then per tempo band and genre for each."""
    cols = ("f_measure", "cmlt", "amlt", "lock_s", "lock_aml_s", "switch_lock_s", "switch_lock_aml_s")

    def cell(v: Any) -> str:
        return "–" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v))

    def line(name: str, o: dict[str, Any]) -> str:
        nev = o.get("lock_s_never")
        return (f"| {name} | {o['songs']} | " + " | ".join(cell(o.get(c)) for c in cols)
                + f" | {cell(nev)} / {cell(o.get('switch_lock_s_never'))} |")

    head = ("| tracker | songs | F (±70 ms) | CMLt | AMLt | lock (s) | lock, any level (s) | lock after switch (s) "
            "| after switch, any level (s) | never locked (start / switch) |\n|" + "---|" * 10)
    out = [f"### {title}\n" if title else "", f"{res['songs']} songs, 30 s from the middle of each; reference: "
           f"{res['reference']}; trackers read {res['lag_ms']} ms behind the audio head.\n", head]
    out += [line(n, r["overall"]) for n, r in res["rows"].items()]
    for key, label in (("per_band", "tempo band"), ("per_genre", "genre")):
        out.append(f"\nPer {label}:\n")
        out.append(head)
        for n, r in res["rows"].items():
            for g, o in (r.get(key) or {}).items():
                out.append(line(f"{n}, {g}", o))
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- the command

# Variants of the project's tracker under study (``BeatTracker`` arguments), each scored as its
# own row; docs/experiments/beat-tracker-scores.md keeps every row measured.
VARIANTS: dict[str, dict] = {
    # measured against the tracker as it was (fresh_start off, the default until it won):
    "no_fresh_start": {"fresh_start": False},  # the tracker before: the start read through an 8-s window
    "refine": {"fresh_start": False, "refine": True},  # the period refined within 6 % on a 4-multiple comb
    "low_weight_0.5": {"fresh_start": False, "low_weight": 0.5},  # kick / bass bands once more, half weight
    "tightness_50": {"fresh_start": False, "tightness": 50.0},  # a looser beat path
    "tightness_200": {"fresh_start": False, "tightness": 200.0},  # a stiffer one
    # on top of fresh_start (shipped):
    "fresh_comb3": {"comb_steady": 3},  # the steady tempo on the comb of 1-3 periods
    "fresh_keep0.97": {"ac_keep": 0.97},  # a longer tempo memory (~4 s time constant)
    "fresh_keep0.99": {"ac_keep": 0.99},  # ~13 s
}


def write_tracker_table(music_dir: str | Path, split: str, out_dir: str | Path, trackers: Sequence[str],
                        variants: Sequence[str] = (), aubio_python: str | None = None,
                        max_songs: int | None = None, seconds: float = 30.0, verbose: bool = False) -> dict[str, Any]:
    """``eval tracker``: the table on ``split`` of a fetch-music cache, written as
    ``out_dir/tracker.json`` and ``out_dir/tracker.md``; returns it."""
    from core.eval.recorded import song_excerpts, tracker_lag

    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown tracker variant(s) {unknown} (known: {', '.join(VARIANTS) or 'none'})")
    skipped: list[dict[str, str]] = []
    ex = song_excerpts(music_dir, split, seconds, max_songs, skipped=skipped)
    t0 = time.perf_counter()
    res = tracker_table(ex, tracker_lag(), trackers, aubio_python, {v: VARIANTS[v] for v in variants}, verbose=verbose)
    res.update({"music": str(music_dir), "split": split, "seconds": seconds, "skipped": skipped,
                "packages": sorted({e.package for e in ex}), "elapsed_s": round(time.perf_counter() - t0, 1)})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tracker.json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    (out / "tracker.md").write_text(table_markdown(res, f"Beat trackers on the {split} split"))
    return res
