"""The embedded dance corpus: synthesized tracks + choreographed dancers, and the demo set.

``synth_corpus(out, minutes, seed)`` writes ``audio/<track>.wav`` (mono PCM16, 22050 Hz),
``motion/<clip>.npz`` (the DESIGN.md schema plus per-frame annotations) and ``index.json``.
Splits are by track: a val or test clip's music was never heard in train (each track has
its own seed and spec). The same arguments give a byte-identical directory.

With ``moves`` (a folder of real dance, e.g. G1 Moves as ``data import-g1moves`` writes it),
the dancers dance people's moves (``core.data.human_moves``, the motion-graph choreographer)
from that folder's ``train`` split only; without it, the procedural move library
(``core.data.choreo``), the baseline.
"""
from __future__ import annotations

import io
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from core.data.synth import FPS, SR, STYLE_NAMES, SECTIONS, Track, random_spec, spec_from_plan, synthesize_track

LICENCE = "generated (project synthesizer)"
_LIBRARIES: dict[str, Any] = {}  # moves folder -> MoveLibrary, one per process


def move_library(moves: str | Path):
    """The real-dance move library of ``moves`` (its ``train`` split), loaded once per process."""
    from core.data.human_moves import MoveLibrary

    key = str(Path(moves).resolve())
    if key not in _LIBRARIES:
        _LIBRARIES[key] = MoveLibrary.load(moves, "train")
    return _LIBRARIES[key]


def dance(ann, dancer, seed: int, moves: str | Path | None = None):
    """The choreographer of a corpus: people's moves from ``moves`` when given, else the procedural library."""
    from core.data.choreo import choreograph

    if moves is None:
        return choreograph(ann, dancer, seed=seed)
    from core.data.human_moves import choreograph_human

    return choreograph_human(ann, move_library(moves), dancer, seed=seed)


def _plan(minutes: float, seed: int, dancers: int, moves: str | None = None) -> list[dict[str, Any]]:
    """Tracks to make: id, track seed, seconds, style, split (deterministic in ``seed``)."""
    rng = np.random.default_rng([int(seed), 0xC0EB])
    order = [STYLE_NAMES[i] for i in rng.permutation(len(STYLE_NAMES))]
    out, total, i = [], 0.0, 0
    while total < minutes * 60.0 - 1e-6:
        secs = float(np.round(rng.uniform(20.0, 40.0), 1))
        split = "val" if i % 10 == 3 else ("test" if i % 10 == 7 else "train")
        out.append({"track": f"s{seed}_t{i:05d}", "track_seed": int(seed) * 1_000_003 + i, "seconds": secs,
                    "style": order[i % len(order)], "split": split, "index": i, "dancers": dancers,
                    "moves": moves})
        total += secs * dancers
        i += 1
    return out


def write_clip(path: str | Path, motion, extras: dict[str, np.ndarray] | None = None) -> Path:
    """``save_motion`` (schema + validation, deterministic bytes) with the annotations."""
    from core.motion.io import save_motion

    return save_motion(path, motion, extras)


def write_wav(path: str | Path, audio: np.ndarray, sr: int = SR) -> Path:
    import soundfile as sf

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    pcm = np.clip(np.round(np.asarray(audio, dtype=np.float64) * 32767.0), -32768, 32767).astype(np.int16)
    buf = io.BytesIO()
    sf.write(buf, pcm, sr, format="WAV", subtype="PCM_16")
    path.write_bytes(buf.getvalue())
    return path


def clip_extras(tr: Track, ch) -> dict[str, np.ndarray]:
    """Per-frame annotations stored beside the motion (readers ignore unknown keys)."""
    return {"beat_times": tr.beat_times.astype(np.float64), "downbeat_times": tr.downbeat_times.astype(np.float64),
            "tempo": tr.tempo.astype(np.float32), "energy": tr.energy.astype(np.float32),
            "section": tr.section.astype(np.int8), "style_id": tr.style.astype(np.int8),
            "meter": tr.meter.astype(np.int8), "contact": ch.contact.astype(np.int8),
            "dance_weight": ch.dance_weight.astype(np.float32)}


def _make_track(job: dict[str, Any], out: str) -> list[dict[str, Any]]:
    import torch

    torch.set_num_threads(1)
    from core.data.choreo import Annotations, random_dancer

    out_p = Path(out)
    spec = random_spec(job["track_seed"], job["seconds"], job["style"])
    tr = synthesize_track(spec)
    audio_rel = f"audio/{job['track']}.wav"
    write_wav(out_p / audio_rel, tr.audio)
    ann = Annotations.from_track(tr)
    entries = []
    for d in range(job["dancers"]):
        cid = f"{job['track']}_d{d}"
        dancer = random_dancer(job["track_seed"] * 31 + d)
        ch = dance(ann, dancer, job["track_seed"] + 17 * d, job.get("moves"))
        m = ch.motion
        m.audio = f"../{audio_rel}"
        m.meta.update({"clip": cid, "track": job["track"], "split": job["split"], "style": tr.main_style,
                       "bpm": round(tr.bpm, 2), "events": tr.events, "spec": spec.to_dict(),
                       "sections": list(SECTIONS), "styles": list(STYLE_NAMES), "licence": LICENCE})
        write_clip(out_p / "motion" / f"{cid}.npz", m, clip_extras(tr, ch))
        entries.append({"id": cid, "motion": f"motion/{cid}.npz", "audio": audio_rel, "split": job["split"],
                        "style": tr.main_style, "seconds": round(len(m) / FPS, 4), "licence": LICENCE,
                        "track": job["track"], "bpm": round(tr.bpm, 2), "meter": int(np.max(tr.meter)),
                        "styles": sorted({STYLE_NAMES[s] for s in np.unique(tr.style) if s >= 0}),
                        "events": [e["type"] for e in tr.events], "silences": int(len(tr.silence)),
                        "dancer": {"height": dancer.height, "seed": dancer.seed}})
    return entries


def synth_corpus(out_dir: str | Path, minutes: float, seed: int = 0, jobs: int = 1, dancers: int = 1,
                 moves: str | Path | None = None) -> dict[str, Any]:
    """Write a synthetic corpus of about ``minutes`` of motion; returns a report. ``moves``: a
    folder of real dance whose ``train`` takes the dancers' moves are cut from (module doc)."""
    if minutes <= 0:
        raise ValueError("minutes must be > 0")
    if moves is not None:
        moves = str(Path(moves).resolve())
        lib = move_library(moves)  # fails here, before any work, on a bad folder
    t0 = time.perf_counter()
    out = Path(out_dir)
    (out / "audio").mkdir(parents=True, exist_ok=True)
    (out / "motion").mkdir(parents=True, exist_ok=True)
    plan = _plan(minutes, seed, dancers, moves)
    if jobs > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("fork")) as ex:
            results = list(ex.map(_make_track, plan, [str(out)] * len(plan), chunksize=1))
    else:
        results = [_make_track(j, str(out)) for j in plan]
    clips = sorted((e for r in results for e in r), key=lambda e: e["id"])
    index = {"version": 1, "fps": FPS, "sr": SR, "source": "synth",
             "generator": {"name": "core.data.corpus.synth_corpus", "minutes": minutes, "seed": int(seed),
                           "dancers": dancers, "choreographer": "procedural" if moves is None else "human_moves",
                           **({} if moves is None else {"moves": moves, "move_takes": lib.take_names,
                                                        "move_units": len(lib.units)})},
             "clips": clips}
    (out / "index.json").write_text(json.dumps(index, indent=1, sort_keys=True) + "\n")
    by_split: dict[str, int] = {}
    by_style: dict[str, float] = {}
    for c in clips:
        by_split[c["split"]] = by_split.get(c["split"], 0) + 1
        by_style[c["style"]] = round(by_style.get(c["style"], 0.0) + c["seconds"], 2)
    secs = float(sum(c["seconds"] for c in clips))
    el = time.perf_counter() - t0
    return {"out": str(out), "clips": len(clips), "tracks": len(plan), "seconds": round(secs, 2),
            "splits": by_split, "style_seconds": dict(sorted(by_style.items())), "elapsed_s": round(el, 2),
            "realtime_factor": round(secs / max(el, 1e-9), 1), "jobs": jobs}


# --------------------------------------------------------------------------- demo set

DEMO_TRACKS: tuple[dict[str, Any], ...] = (
    {"name": "house_drop", "seconds": 36.0, "plan": [("house", 124, 4, "intro"), ("house", 124, 4, "build"),
                                                    ("house", 124, 12, "drop")]},
    {"name": "hiphop_swing", "seconds": 40.0, "plan": [("hiphop", 92, 8, "verse"), ("hiphop", 92, 8, "drop")]},
    {"name": "tempo_shift", "seconds": 38.0, "plan": [("house", 122, 8, "verse"), ("house", 98, 10, "drop")]},
    {"name": "style_switch", "seconds": 36.0, "plan": [("waltz", 96, 8, "verse"), ("house", 124, 12, "drop")]},
    {"name": "silent_gaps", "seconds": 38.0, "plan": [("reggaeton", 95, 6, "verse"), ("silence", 2.0),
                                                      ("reggaeton", 95, 3.5, "drop"), ("silence", 1.5),
                                                      ("reggaeton", 95, 6, "drop")]},
)


def make_demo_set(out_dir: str | Path, fmt: str = "ogg") -> dict[str, Any]:
    """Render the demo tracks (OGG/Vorbis or WAV, 22.05 kHz mono) and ``tracks.json``."""
    import soundfile as sf

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, d in enumerate(DEMO_TRACKS):
        spec = spec_from_plan(9000 + k, d["seconds"], d["plan"], key=43 + 2 * k, progression=k % 4)
        tr = synthesize_track(spec)
        fname = f"{d['name']}.{fmt}"
        if fmt == "ogg":
            sf.write(str(out / fname), tr.audio, SR, format="OGG", subtype="VORBIS")
        else:
            write_wav(out / fname, tr.audio)
        segs = [s for s in spec.segments if s.kind == "music"]
        entries.append({"name": d["name"], "file": fname, "seconds": tr.seconds,
                        "style": tr.main_style, "styles": list(dict.fromkeys(s.style for s in segs)),
                        "bpm": round(tr.bpm, 2), "bpms": list(dict.fromkeys(s.bpm for s in segs)),
                        "events": tr.events, "silence_s": (tr.silence / FPS).round(4).tolist(),
                        "beats_s": np.round(tr.beat_times, 4).tolist(),
                        "downbeats_s": np.round(tr.downbeat_times, 4).tolist(),
                        "licence": LICENCE})
    (out / "tracks.json").write_text(json.dumps({"version": 1, "sr": SR, "tracks": entries}, indent=1) + "\n")
    size = sum(p.stat().st_size for p in out.iterdir() if p.is_file())
    return {"out": str(out), "tracks": [e["name"] for e in entries], "bytes": size}
