"""Recorded songs danced: one audio file -> a Motion, many songs -> corpus clips and a report.

``choreograph_file(path, out)`` reads one file, checks it (unreadable, too short, silent,
beatless), analyses it offline (``core.data.music_analysis``) and dances to it.

``import_music(src, out, ...)`` finds the songs under ``src`` (``core.data.songs``), annotates
each offline, lets the choreographer dance to it, and writes the same corpus format as
``data synth`` (``audio/<id>.wav``, ``motion/<id>.npz`` with the same per-frame annotations,
``index.json``) with ``source``, ``package`` and ``licence`` per clip; it returns the same
quality report. A song with no beat is imported with no beats: the dancer stands, and the
report says so.
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from core.data.choreo import Dancer, choreograph, random_dancer
from core.data.music_analysis import analyze_audio, annotate, check_dance_beats, to_annotations
from core.data.songs import AUDIO_SUFFIXES, MIN_SONG_S, TEST_PACKAGES, Song, find_songs, load_song
from core.data.synth import FPS, HOP, SECTIONS, SR, STYLE_NAMES
from core.motion.io import save_motion

MAX_SONG_S = 120.0  # a longer song gives its middle two minutes (the middle of the clip is the song's)


def split_of(song: Song, test_packages: Sequence[str], val_every: int = 10) -> str:
    """test for a held-out package; else val for one song in ``val_every`` (by a hash of its
    id, so adding songs never moves another between splits), else train."""
    if song.package in test_packages:
        return "test"
    h = int(hashlib.sha1(song.id.encode()).hexdigest()[:8], 16)
    return "val" if val_every and h % val_every == 0 else "train"


def _song_seed(sid: str, seed: int) -> int:
    return (int(hashlib.sha1(sid.encode()).hexdigest()[:8], 16) + 7919 * int(seed)) % (2 ** 31)


def _clip_quality(joints: np.ndarray, beats: np.ndarray, silence: np.ndarray, contact: np.ndarray) -> dict[str, Any]:
    from core.data import quality as Q

    fm = Q.foot_metrics(joints, contact)
    # Stillness compares the silences with the dancing; a song with no beat has no dancing (the
    # dancer stands throughout), so it reports the mean joint speed instead.
    return {"bas": Q.bas(joints, beats) if len(beats) else None,
            "stillness": Q.stillness(joints, silence) if len(beats) else [],
            "mean_speed_ms": round(float(Q.joint_speed(joints).mean()), 4),
            "skate_share": fm["skate_share"], "skate_share_2p5cm_0p5ms": fm["skate_share_2p5cm_0p5ms"],
            "planted_slide_max_m": fm.get("planted_slide_max_m"), "min_height_m": fm["min_height"],
            "penetration_share": fm["penetration_share"], "speed_max_ms": fm["speed_max"],
            "speed_p999_ms": fm["speed_p999"]}


def _compile_analysis() -> None:
    """Compile librosa's numba kernels (``cache=True``) in this process before the pool forks.
    Workers that compile them at once race on writing numba's on-disk cache; a cache half written
    that way made every later ``beat_track`` on the machine crash (segmentation fault) until it
    was deleted. Forked after this, the workers inherit the compiled kernels and write nothing."""
    t = np.arange(8 * SR) / SR
    clicks = np.sin(2 * np.pi * 880 * t) * (np.mod(t, 0.5) < 0.02)
    annotate(clicks.astype(np.float32))


def _import_one(job: dict[str, Any]) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    from core.data.corpus import write_clip, write_wav

    song: Song = job["song"]
    out = Path(job["out"])
    rep: dict[str, Any] = {"id": song.id, "package": song.package, "files": [str(f) for f in song.files]}
    t0 = time.perf_counter()
    try:
        audio, full_s, start_s = load_song(song, job.get("max_seconds", MAX_SONG_S))
    except Exception as e:  # noqa: BLE001 - one unreadable song does not stop an import
        return {**rep, "status": "skipped", "reason": f"unreadable ({type(e).__name__}: {e})"}
    if len(audio) < 2 * SR:
        return {**rep, "status": "skipped", "reason": f"too short ({full_s:.2f} s < 2 s)"}
    an = annotate(audio, dance_beats=job.get("dance_beats", "offline"), lag=job.get("lag"))
    T = an.frames
    audio = audio[: T * HOP]
    cid = f"{song.id}_d0"
    dseed = _song_seed(song.id, job["seed"])
    dancer = random_dancer(dseed)
    ch = choreograph(to_annotations(an), dancer, seed=dseed + 17)
    audio_rel = f"audio/{song.id}.wav"
    write_wav(out / audio_rel, audio)
    m = ch.motion
    m.audio = f"../{audio_rel}"
    styles = sorted({s["style"] for s in an.sections if s.get("style")})
    main_style = max(styles, key=lambda st: sum(s["end"] - s["start"] for s in an.sections if s.get("style") == st)) \
        if styles else "ballad"
    licence = f"{song.licence} ({song.package})"
    m.meta.update({"clip": cid, "track": song.id, "split": job["split"], "style": main_style, "bpm": an.bpm,
                   "events": [], "sections": list(SECTIONS), "styles": list(STYLE_NAMES), "licence": licence,
                   "package": song.package, "source": "recorded", "song": song.relpath,
                   "stems": [f.name for f in song.files] if song.stems else [], "music_sections": an.sections,
                   "beat_confidence": an.confidence, "has_beat": an.has_beat, "no_beat_reason": an.reason,
                   "beat_tracker": an.tracker, "seconds_in_file": round(full_s, 3), "start_in_file_s": round(start_s, 3)})
    meter_f = np.where(an.tempo > 0, an.meter, 0).astype(np.int8)
    extras = {"beat_times": an.beat_times.astype(np.float64), "downbeat_times": an.downbeat_times.astype(np.float64),
              "tempo": an.tempo.astype(np.float32), "energy": an.energy.astype(np.float32),
              "section": an.section.astype(np.int8), "style_id": an.style.astype(np.int8), "meter": meter_f,
              "contact": ch.contact.astype(np.int8), "dance_weight": ch.dance_weight.astype(np.float32)}
    offline = an.extra.get("offline_beat_times")  # librosa's, when the dance is on the tracker's
    if offline is not None:
        extras["offline_beat_times"] = offline.astype(np.float64)
    write_clip(out / "motion" / f"{cid}.npz", m, extras)
    entry = {"id": cid, "motion": f"motion/{cid}.npz", "audio": audio_rel, "split": job["split"], "style": main_style,
             "seconds": round(T / FPS, 4), "licence": licence, "track": song.id, "bpm": an.bpm, "meter": an.meter,
             "styles": styles, "events": [], "silences": int(len(an.silence)),
             "dancer": {"height": dancer.height, "seed": dancer.seed}, "source": "recorded", "package": song.package,
             "beat": bool(an.has_beat), "song": song.relpath, "stems": len(song.files) if song.stems else 0}
    if not an.has_beat:
        entry["no_beat_reason"] = an.reason
    if full_s > T / FPS + 1:
        entry["trimmed_from_s"] = round(full_s, 2)
        entry["start_in_file_s"] = round(start_s, 2)
    q = _clip_quality(m.joints, an.beats, an.silence, ch.contact)
    if offline is not None:  # danced on the tracker's beats: also scored on librosa's
        from core.data import quality as Q

        ob = np.round(offline * FPS).astype(np.int64)
        ob = ob[(ob >= 0) & (ob < T)]
        q["bas_offline_beats"] = Q.bas(m.joints, ob) if len(ob) else None
        entry["dance_beats"] = job["dance_beats"]
    return {**rep, "status": "ok", "entry": entry, "quality": q, "confidence": an.confidence, "reason": an.reason,
            "sections": len(an.sections), "elapsed_s": round(time.perf_counter() - t0, 2)}


def _summary(qs: list[dict[str, Any]]) -> dict[str, Any]:
    def m(k):
        x = np.asarray([q[k] for q in qs if q.get(k) is not None], float)
        return round(float(x.mean()), 4) if len(x) else None

    def mx(k):
        x = np.asarray([q[k] for q in qs if q.get(k) is not None], float)
        return round(float(x.max()), 4) if len(x) else None

    still = [s for q in qs for s in q["stillness"]]
    from core.data.quality import STILL_RATIO

    extra = {"bas_offline_beats": m("bas_offline_beats")} if any("bas_offline_beats" in q for q in qs) else {}
    return {"clips": len(qs), "bas": m("bas"), **extra, "skate_share": m("skate_share"),
            "skate_share_2p5cm_0p5ms": m("skate_share_2p5cm_0p5ms"), "planted_slide_max_m": mx("planted_slide_max_m"),
            "min_height_m": (round(float(min(q["min_height_m"] for q in qs)), 5) if qs else None),
            "penetration_share": m("penetration_share"), "speed_max_ms": mx("speed_max_ms"),
            "speed_p999_ms": mx("speed_p999_ms"), "stillness_ratio_max": (round(max(still), 4) if still else None),
            "silences_checked": len(still), "stillness_pass": bool(all(s < STILL_RATIO for s in still))}


def import_music(src: Sequence[str | Path] | str | Path, out_dir: str | Path, test_packages: Sequence[str] = TEST_PACKAGES,
                 seed: int = 0, jobs: int = 1, append: bool = False, test_split: str = "test",
                 licence: str | None = None, max_songs: int | None = None,
                 max_seconds: float | None = MAX_SONG_S, min_seconds: float = MIN_SONG_S,
                 dance_beats: str = "offline", lag: int | None = None) -> dict[str, Any]:
    """Import recorded songs as (music, dance) corpus clips; returns the import and quality report.

    ``src``: files and folders (see ``find_songs``). Songs of ``test_packages`` go to the split
    ``test_split`` (held out of training), the rest to train / val. ``append`` adds the clips to
    an existing corpus (the synthesized one), replacing clips with the same id; otherwise ``out``
    must not hold another corpus. ``licence`` is the licence of a user's own files. A song longer
    than ``max_seconds`` gives its middle ``max_seconds`` (None: whole songs). ``dance_beats``:
    the beats the dance is laid on, librosa's offline ones, the causal tracker's as beat lock
    hears them, read ``lag`` frames behind the audio head, or the tracker's on a steady grid
    (``core.data.music_analysis.annotate``; the engine's latency is ``core.eval.recorded.tracker_lag()``)."""
    check_dance_beats(dance_beats, lag)  # before any song is read
    t0 = time.perf_counter()
    paths = [src] if isinstance(src, (str, Path)) else list(src)
    if not paths:
        raise ValueError("no music given (--src)")
    songs = find_songs(paths, licence=licence, min_seconds=min_seconds)
    if max_songs is not None:
        songs = songs[:max_songs]
    if not songs:
        raise ValueError(f"no songs found in {[str(p) for p in paths]} (audio files of at least {min_seconds:g} s: "
                         f"{', '.join(AUDIO_SUFFIXES)})")
    out = Path(out_dir)
    idx_path = out / "index.json"
    old: dict[str, Any] | None = None
    if idx_path.exists():
        if not append:
            raise FileExistsError(f"{out} already holds a corpus (index.json); use --append to add the songs to it, "
                                  "or another --out")
        old = json.loads(idx_path.read_text())
    (out / "audio").mkdir(parents=True, exist_ok=True)
    (out / "motion").mkdir(parents=True, exist_ok=True)
    jobs_l = [{"song": s, "out": str(out), "seed": int(seed), "max_seconds": max_seconds, "dance_beats": dance_beats,
               "lag": lag,
               "split": test_split if split_of(s, test_packages) == "test" else split_of(s, test_packages)}
              for s in songs]
    if jobs > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        _compile_analysis()
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork")) as ex:
            results = list(ex.map(_import_one, jobs_l, chunksize=1))
    else:
        results = [_import_one(j) for j in jobs_l]
    ok = [r for r in results if r["status"] == "ok"]
    skipped = [{k: r[k] for k in ("id", "files", "reason")} for r in results if r["status"] != "ok"]
    if not ok:
        raise ValueError(f"none of the {len(songs)} songs could be imported: {skipped[:3]}")
    new = sorted((r["entry"] for r in ok), key=lambda e: e["id"])
    new_ids = {e["id"] for e in new}
    if old is not None:
        clips = sorted([c for c in old["clips"] if c["id"] not in new_ids] + new, key=lambda e: e["id"])
        index = dict(old)
        gens = old.get("generators") or ([old["generator"]] if "generator" in old else [])
        index["generators"] = gens + [{"name": "core.data.music_import.import_music", "seed": int(seed),
                                       "test_packages": list(test_packages), "test_split": test_split,
                                       "dance_beats": dance_beats}]
        index["sources"] = sorted(set(old.get("sources", [old.get("source", "synth")])) | {"recorded"})
        index["clips"] = clips
    else:
        index = {"version": 1, "fps": FPS, "sr": SR, "source": "recorded", "sources": ["recorded"],
                 "generator": {"name": "core.data.music_import.import_music", "seed": int(seed),
                               "test_packages": list(test_packages), "test_split": test_split,
                               "dance_beats": dance_beats},
                 "clips": new}
    idx_path.write_text(json.dumps(index, indent=1, sort_keys=True) + "\n")
    by_pkg: dict[str, list] = {}
    by_style: dict[str, list] = {}
    for r in ok:
        by_pkg.setdefault(r["package"], []).append(r["quality"])
        by_style.setdefault(r["entry"]["style"], []).append(r["quality"])
    no_beat = [{"id": r["entry"]["id"], "reason": r["reason"], "dancer_mean_speed_ms": r["quality"]["mean_speed_ms"],
                **r["confidence"]} for r in ok if not r["entry"]["beat"]]
    splits: dict[str, int] = {}
    for e in new:
        splits[e["split"]] = splits.get(e["split"], 0) + 1
    quality = {"overall": _summary([r["quality"] for r in ok]),
               "per_package": {k: _summary(v) for k, v in sorted(by_pkg.items())},
               "per_style": {k: _summary(v) for k, v in sorted(by_style.items())},
               "no_beat": no_beat,
               "note": ("dancer BAS is scored against the clip's own annotated beats (librosa's, or the tracker's "
                        "with dance_beats='tracker' or 'steady', when bas_offline_beats scores it on librosa's); a song with no "
                        "beat has no BAS and a dancer who stands")}
    return {"out": str(out), "songs": len(songs), "clips": len(new), "skipped": skipped, "splits": splits,
            "packages": {k: len(v) for k, v in sorted(by_pkg.items())},
            "licences": sorted({e["licence"] for e in new}),
            "test_packages": [p for p in test_packages if p in by_pkg], "test_split": test_split,
            "seconds": round(sum(e["seconds"] for e in new), 2), "no_beat": [n["id"] for n in no_beat],
            "quality": quality, "elapsed_s": round(time.perf_counter() - t0, 2), "jobs": jobs}


def choreograph_file(path: str | Path, out: str | Path | None = None, dancer: Dancer | int = 0,
                     seed: int = 0) -> dict[str, Any]:
    """Dance to a real audio file. An unreadable, too short or silent track is reported
    (``status: "skipped"`` and a reason) and nothing is written."""
    import soundfile as sf

    path = Path(path)
    rep: dict[str, Any] = {"path": str(path), "status": "skipped"}
    try:
        audio, sr = sf.read(str(path), dtype="float32", always_2d=False)
    except Exception as e:  # noqa: BLE001 - any decoder failure means "unreadable"
        rep["reason"] = f"unreadable audio ({type(e).__name__}: {e})"
        return rep
    audio = np.asarray(audio, dtype=np.float32)
    if audio.ndim > 1:
        audio = audio.mean(axis=1)
    if not np.all(np.isfinite(audio)):
        rep["reason"] = "audio contains NaN or inf"
        return rep
    if len(audio) < 2 * sr:
        rep["reason"] = f"too short ({len(audio) / max(sr, 1):.2f} s < 2 s)"
        return rep
    if float(np.abs(audio).max()) < 1e-4:
        rep["reason"] = "silent (peak < 1e-4)"
        return rep
    ann = analyze_audio(audio, sr)
    sil_frames = int(np.sum(ann.silence[:, 1] - ann.silence[:, 0])) if len(ann.silence) else 0
    if sil_frames > 0.9 * ann.frames:
        rep["reason"] = "silent (more than 90% below -40 dB)"
        return rep
    if len(ann.beat_times) < 8:
        why = ann.extra.get("no_beat_reason") or f"{len(ann.beat_times)} beats found"
        rep["reason"] = f"no usable beat ({why})"
        return rep
    ch = choreograph(ann, dancer, seed)
    rep.update(status="ok", frames=ann.frames, beats=len(ann.beat_times), bpm=ann.extra.get("bpm"),
               style=ann.extra.get("style_guess"))
    if out is not None:
        ch.motion.meta["music"] = str(path)
        save_motion(out, ch.motion)
        rep["out"] = str(out)
    rep["choreography"] = ch
    return rep
