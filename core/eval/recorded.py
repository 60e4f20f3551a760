"""Recorded music: does the model dance to songs people have, not only to the synthesizer?

``recorded_eval(corpus, checkpoint, split="test")`` takes the held-out recorded songs of an
imported corpus (``core.data.music_import``; whole packages kept out of training), or of a
recorded split of a ``fetch-music`` cache (``song_excerpts``: validation, test), cuts
``seconds`` (30) from the middle of each, and

- streams the model on each excerpt through the live engine on a virtual clock (the studio's
  code path), seed ``seed + i``, from the rest pose;
- scores BAS (Bailando's, ``core.eval.metrics.clip_bas``) against the excerpt's own beats
  (librosa's offline ``beat_track`` with its defaults, on the excerpt: the common reference)
  and against the next song's beats (chance: motion that ignores the music scores this), the
  gain between the two, hit depth and stop-on-beat (``beat_speed_profile`` / ``beat_stop_timing``),
  the one-second stretches of music in which the body stands still (``still_in_music``),
  overall, per tempo band (``TEMPO_BANDS``, the fast band above 135 bpm), per package and per genre;
- does the same for the corpus dancer (the choreographer's dance to the same excerpt), the
  reference of what following the beat scores on these songs.

``music_probe_recorded(corpus, synth_corpus, checkpoint)`` runs the rhythm probe
(``core.audio.probe``) of the VQ-PAE and of the librosa baseline on the held-out songs' excerpts:
fitted on the synthesized train split and scored on its test split (the reference figure) and on
the recorded songs, and fitted on the recorded train songs' excerpts; plus, per song, the
encoder's own tempo readout against librosa's offline tempo (within 4 %, an octave off, other).

``beat_tracker_probe(excerpts, lag)`` scores the causal beat tracker that times beat lock the same
way (its phase of the shown frame, its running tempo), with no fit.
"""
from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from core.audio import HOP, SR
from core.engine import Controls
from core.timebase import FPS

TEMPO_BANDS: tuple[tuple[str, float, float], ...] = (("< 100 bpm", 0.0, 100.0), ("100-135 bpm", 100.0, 135.0),
                                                    ("> 135 bpm", 135.0, 1e9))


@dataclass
class Excerpt:
    """``seconds`` from the middle of a song, with librosa's offline beats of that excerpt."""

    id: str
    package: str
    licence: str
    audio: np.ndarray  # mono float32 at SR
    start_frame: int  # in the song
    beats: np.ndarray  # (B,) frames of the excerpt
    bpm: float  # librosa's tempo of the excerpt
    dancer: np.ndarray | None = None  # (T, 22, 3) the corpus dancer over the same frames
    genre: str = ""  # the package's genre label (``core.data.songs.PackageSpec.genre``), when known

    @property
    def frames(self) -> int:
        return len(self.audio) // HOP


def tempo_band(bpm: float) -> str:
    for name, lo, hi in TEMPO_BANDS:
        if lo <= bpm < hi:
            return name
    return TEMPO_BANDS[-1][0]


def middle_excerpts(corpus_dir: str | Path, split: str = "test", seconds: float = 30.0,
                    max_songs: int | None = None, source: str | None = "recorded") -> list[Excerpt]:
    """The excerpts of the recorded songs of ``split`` (clips with ``source == "recorded"``, or
    of every clip with audio for ``source=None``; songs the importer found no beat in are left
    out: there is nothing to align to). ``corpus_dir`` may also be a folder of songs (a
    ``fetch-music`` cache): then ``split`` is a recorded split of its packages (``song_excerpts``)."""
    if is_song_folder(corpus_dir):  # a fetch-music cache: its packages' recorded splits
        return song_excerpts(corpus_dir, split, seconds, max_songs)
    from core.audio.io import load_audio
    from core.data.index import corpus_clips
    from core.data.quality import track_beats
    from core.motion.io import load_motion

    corpus = Path(corpus_dir)
    try:
        every = corpus_clips(corpus, None, require_audio=False)
    except ValueError as e:  # an empty or malformed index: say what this command looked for
        raise ValueError(f"{corpus}: no recorded clips to score ({e})") from e
    clips = [c for c in every if c.split == split and (source is None or c.entry.get("source") == source)
             and c.entry.get("beat", True) and c.audio is not None]
    clips = sorted(clips, key=lambda c: c.id)[: max_songs or None]
    if not clips:
        raise ValueError(f"{corpus}: no {source or 'audio'} clips with a beat in split {split!r} "
                         "(import songs with `discoforcing data import-music`)")
    n = int(round(seconds * FPS))
    out = []
    for c in clips:
        audio = load_audio(c.audio)
        T = len(audio) // HOP
        if T < n:
            raise ValueError(f"clip {c.id!r}: {T / FPS:.1f} s of audio, shorter than the {seconds:g} s excerpt")
        s0 = (T - n) // 2
        seg = audio[s0 * HOP:(s0 + n) * HOP].astype(np.float32)
        bpm, bt = track_beats(seg, SR)
        beats = np.unique(np.round(bt * FPS).astype(np.int64))
        beats = beats[(beats >= 0) & (beats < n)]
        m = load_motion(c.motion)
        dancer = np.asarray(m.joints[s0:s0 + n], np.float32) if len(m.joints) >= s0 + n else None
        out.append(Excerpt(c.id, c.entry.get("package", "?"), c.entry.get("licence", "?"), seg, int(s0), beats, float(bpm),
                           dancer))
    return out


def is_song_folder(path: str | Path) -> bool:
    """Whether ``path`` is a folder of songs (a ``fetch-music`` cache, an unpacked package, a
    music collection) rather than an imported corpus (one with ``index.json``)."""
    p = Path(path)
    return p.is_dir() and not (p / "index.json").exists()


def song_excerpts(music_dir: str | Path, split: str = "validation", seconds: float = 30.0,
                  max_songs: int | None = None, skipped: list[dict[str, str]] | None = None) -> list[Excerpt]:
    """The middle ``seconds`` of each song of a recorded split (``core.data.songs.RECORDED_SPLITS``:
    train, validation, test) found under ``music_dir`` (a ``fetch-music`` cache), with librosa's
    offline beats of the excerpt, straight from the packages (no import). A song shorter than the
    excerpt, or whose excerpt the importer's beat check finds no beat in (too few beats, no
    periodic pulse, beats no stronger than the rest), is left out and, with ``skipped``, listed
    there with the reason. ``split="all"``: every song under ``music_dir``."""
    import librosa

    from core.data.music_analysis import MIN_BEATS, MIN_PULSE, MIN_SALIENCE, beat_confidence
    from core.data.quality import track_beats
    from core.data.songs import PACKAGES, RECORDED_SPLITS, find_songs, load_song

    if split != "all" and split not in RECORDED_SPLITS:
        raise ValueError(f"unknown recorded split {split!r} (one of {', '.join(RECORDED_SPLITS)}, or all)")
    songs = find_songs([music_dir])
    if split != "all":
        songs = [s for s in songs if s.package in RECORDED_SPLITS[split]]
    if not songs:
        raise ValueError(f"{music_dir}: no songs of split {split!r} (fetch them with `discoforcing data fetch-music "
                         f"--cache {music_dir}`)")
    n = int(round(seconds * FPS))
    out: list[Excerpt] = []
    for song in songs:
        if max_songs is not None and len(out) >= max_songs:
            break
        audio, full_s, start_s = load_song(song, max_seconds=seconds)
        why = ""
        if len(audio) // HOP < n:
            why = f"{full_s:.1f} s, shorter than the {seconds:g} s excerpt"
        else:
            seg = audio[: n * HOP].astype(np.float32)
            bpm, bt = track_beats(seg, SR)
            env = librosa.onset.onset_strength(y=seg, sr=SR)
            conf = beat_confidence(env, np.round(bt * SR / 512.0).astype(np.int64), SR / 512.0)
            if len(bt) < MIN_BEATS:
                why = f"librosa found {len(bt)} beats (< {MIN_BEATS})"
            elif conf["pulse"] < MIN_PULSE:
                why = f"no periodic pulse ({conf['pulse']:.2f} < {MIN_PULSE})"
            elif conf["salience"] < MIN_SALIENCE:
                why = f"beats no stronger than the rest (salience {conf['salience']:.2f} < {MIN_SALIENCE})"
        if why:
            if skipped is not None:
                skipped.append({"id": song.id, "package": song.package, "why": why})
            continue
        beats = np.unique(np.round(bt * FPS).astype(np.int64))
        beats = beats[(beats >= 0) & (beats < n)]
        spec = PACKAGES.get(song.package)
        out.append(Excerpt(song.id, song.package, song.licence, seg, int(round(start_s * FPS)), beats, float(bpm),
                           None, spec.genre if spec else ""))
    if not out:
        raise ValueError(f"{music_dir}: no song of split {split!r} has a beat in its middle {seconds:g} s")
    return out


def stream_excerpts(checkpoint, excerpts: Sequence[Excerpt], controls: Controls = Controls(), seed: int = 0,
                    verbose: bool = False) -> list[dict[str, Any]]:
    """The engine on each excerpt (virtual clock, seed ``seed + i``): joints and tick times."""
    from core.audio.sources import ArraySource
    from core.eval.engines import check_controls, make_engine, resolve_bundle, warm_up
    from core.generate import generate

    bundle = resolve_bundle(checkpoint)
    check_controls(bundle, controls)
    warm_up(bundle)
    out = []
    for i, ex in enumerate(excerpts):
        ctl = dataclasses.replace(controls, seed=int(seed) + i)
        eng = make_engine(bundle, ctl)
        t0 = time.perf_counter()
        frames, _ = generate(eng, [ArraySource(ex.audio, name=ex.id)], ex.frames / FPS)
        if len(frames) != ex.frames:
            raise RuntimeError(f"{ex.id}: the stream emitted {len(frames)} of {ex.frames} frames")
        ticks = np.asarray([f.tick_ms for f in frames], np.float64)
        out.append({"id": ex.id, "joints": np.stack([f.joints for f in frames]).astype(np.float32),
                    "tick_ms_p50": float(np.median(ticks)), "tick_ms_p99": float(np.percentile(ticks, 99)),
                    "wall_s": time.perf_counter() - t0, "seed": ctl.seed})
        if verbose:
            print(f"[recorded] {ex.id}: {ex.frames} frames in {out[-1]['wall_s']:.1f} s", flush=True)
    return out


def _bas(joints: np.ndarray, beats: np.ndarray) -> float | None:
    from core.eval import metrics as M

    try:
        return M.clip_bas(joints, beats, M.get_protocol("bailando"))
    except ValueError:
        return None


STILL_MUSIC_DB, STILL_SHARE = -40.0, 0.15


def still_in_music(joints: np.ndarray, audio: np.ndarray, music_db: float = STILL_MUSIC_DB,
                   share: float = STILL_SHARE) -> int:
    """One-second windows (half a second apart) whose music is above ``music_db`` RMS dBFS and
    in which the body's mean joint speed falls below ``share`` of its median over the clip:
    the body standing still while music plays (quiet is not silent)."""
    from core.data.quality import joint_speed

    v = joint_speed(np.asarray(joints, np.float64))
    med = float(np.median(v)) if len(v) else 0.0
    a = np.asarray(audio, np.float64)
    n = min(len(v), len(a) // HOP)
    count = 0
    for s0 in range(0, n - FPS + 1, FPS // 2):
        seg = a[s0 * HOP:(s0 + FPS) * HOP]
        db = 20.0 * np.log10(np.sqrt(np.mean(seg ** 2)) + 1e-9)
        if db > music_db and float(v[s0:s0 + FPS].mean()) < share * med:
            count += 1
    return count


def score_motion(joints: Sequence[np.ndarray], excerpts: Sequence[Excerpt]) -> dict[str, Any]:
    """BAS against each excerpt's own beats and against the next excerpt's beats (chance), the
    gain, hit depth and stop timing: overall, per tempo band and per package, and per song."""
    from core.eval import metrics as M

    if len(joints) != len(excerpts) or len(excerpts) < 2:
        raise ValueError(f"need one motion per excerpt and at least two excerpts (got {len(joints)}, {len(excerpts)})")
    rows = []
    for i, (j, ex) in enumerate(zip(joints, excerpts)):
        other = excerpts[(i + 1) % len(excerpts)]
        prof, cnt = M.beat_speed_profile(j, ex.beats)
        off, dep = M.beat_stop_timing(j, ex.beats)
        rows.append({"id": ex.id, "package": ex.package, "genre": ex.genre, "bpm": round(ex.bpm, 2),
                     "band": tempo_band(ex.bpm),
                     "bas": _bas(j, ex.beats), "bas_chance": _bas(j, other.beats), "chance_from": other.id,
                     "still_in_music": still_in_music(j, ex.audio),
                     "_prof": prof, "_cnt": cnt, "_off": off, "_dep": dep})

    def pool(rs: list[dict[str, Any]]) -> dict[str, Any]:
        own = [r["bas"] for r in rs if r["bas"] is not None and r["bas_chance"] is not None]
        ch = [r["bas_chance"] for r in rs if r["bas"] is not None and r["bas_chance"] is not None]
        tot = sum((r["_prof"] for r in rs), np.zeros(10))
        n = sum(r["_cnt"] for r in rs)
        st = M.stop_timing_summary(np.concatenate([r["_off"] for r in rs]), np.concatenate([r["_dep"] for r in rs]))
        return {"songs": len(rs), "bas": _r(np.mean(own)) if own else None, "bas_chance": _r(np.mean(ch)) if ch else None,
                "gain": _r(np.mean(own) - np.mean(ch)) if own else None,
                "hit_depth": _r(M.hit_depth(tot / n)) if n else None,
                "songs_still_in_music": sum(1 for r in rs if r["still_in_music"]),
                **{k: (_r(v) if v is not None else None) for k, v in st.items()}}

    by_band = {b: pool([r for r in rows if r["band"] == b]) for b, _, _ in TEMPO_BANDS if any(r["band"] == b for r in rows)}
    pkgs = sorted({r["package"] for r in rows})
    genres = sorted({r["genre"] for r in rows if r["genre"]})
    return {"overall": pool(rows), "per_tempo_band": by_band,
            "per_package": {p: pool([r for r in rows if r["package"] == p]) for p in pkgs},
            **({"per_genre": {g: pool([r for r in rows if r["genre"] == g]) for g in genres}} if genres else {}),
            "songs": [{k: (_r(v) if isinstance(v, float) else v) for k, v in r.items() if not k.startswith("_")}
                      for r in rows]}


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def recorded_eval(corpus_dir: str | Path, checkpoint=None, split: str = "test", seconds: float = 30.0,
                  controls: Controls = Controls(), seed: int = 0, max_songs: int | None = None,
                  verbose: bool = False, excerpts: Sequence[Excerpt] | None = None,
                  with_dancer: bool = True) -> dict[str, Any]:
    """The model and the corpus dancer on the held-out recorded songs (see the module doc);
    ``excerpts``: the songs' excerpts already cut (``middle_excerpts``), to stream several
    configurations on one cut."""
    from core.eval.engines import checkpoint_name

    t0 = time.perf_counter()
    ex = middle_excerpts(corpus_dir, split, seconds, max_songs) if excerpts is None else list(excerpts)
    streams = stream_excerpts(checkpoint, ex, controls, seed, verbose)
    model = score_motion([s["joints"] for s in streams], ex)
    dancer = (score_motion([e.dancer for e in ex], ex)
              if with_dancer and all(e.dancer is not None for e in ex) else None)
    ticks = np.asarray([s["tick_ms_p50"] for s in streams])
    return {"corpus": str(corpus_dir), "split": split, "checkpoint": checkpoint_name(checkpoint),
            "seconds": seconds, "seed": seed, "songs": len(ex), "packages": sorted({e.package for e in ex}),
            "licences": sorted({e.licence for e in ex}),
            "beats": "librosa.beat.beat_track (defaults) on each excerpt; chance = the next song's beats",
            "tempo_bands": [b for b, _, _ in TEMPO_BANDS],
            "model": model, "dancer": dancer, "controls": dataclasses.asdict(controls),
            "tick_ms_p50_median": _r(float(np.median(ticks)), 3), "elapsed_s": round(time.perf_counter() - t0, 1)}


# --------------------------------------------------------------------------- music probe

def _excerpt_corpus(excerpts_by_split: dict[str, Sequence[Excerpt]], root: Path) -> Path:
    """A small corpus of excerpts (audio, beats, a per-frame tempo target) the probe reads."""
    from core.data.corpus import write_wav

    clips = []
    for split, exs in excerpts_by_split.items():
        for e in exs:
            write_wav(root / "audio" / f"{e.id}.wav", e.audio)
            tempo = np.zeros(e.frames, np.float32)
            if len(e.beats) >= 2:
                tempo[e.beats[0]:e.beats[-1]] = e.bpm
            (root / "motion").mkdir(parents=True, exist_ok=True)
            np.savez(root / "motion" / f"{e.id}.npz", beats=e.beats.astype(np.int64), tempo=tempo)
            clips.append({"id": e.id, "split": split, "audio": f"audio/{e.id}.wav", "motion": f"motion/{e.id}.npz"})
    (root / "index.json").write_text(json.dumps({"version": 1, "clips": clips}))
    return root


def _shortest_seconds(corpus_dir: str | Path, split: str) -> float:
    """Seconds of audio of the shortest clip with audio in ``split`` (the synthesized tracks'
    excerpt is cut no longer than that)."""
    import soundfile as sf

    from core.data.index import corpus_clips

    clips = [c for c in corpus_clips(Path(corpus_dir), None, require_audio=False) if c.split == split and c.audio]
    if not clips:
        raise ValueError(f"{corpus_dir}: no clips with audio in split {split!r}")
    return min(sf.info(str(c.audio)).duration for c in clips) - 0.1


def song_tempo(encoder: Any, excerpts: Sequence[Excerpt], skip_seconds: float = 2.0) -> dict[str, Any]:
    """Per song: the median of the encoder's own tempo readout after ``skip_seconds`` against
    librosa's offline tempo of the excerpt: within 4 %, an octave off (within 4 % of half,
    double, a third or three times), or other."""
    rows = []
    for e in excerpts:
        feats = encoder.encode_offline(e.audio)
        r = float(np.median(encoder.tempo_readout(feats)[int(skip_seconds * FPS):]))
        rows.append({"id": e.id, "bpm": round(e.bpm, 2), "readout_bpm": round(r, 2), **_tempo_class(r, e.bpm)})
    return {"songs": len(rows), **_tempo_shares(rows), "per_song": rows}


def _tempo_class(estimate: float, bpm: float) -> dict[str, bool]:
    """Within 4 % of ``bpm``, or an octave off (within 4 % of half, double, a third, three
    times, two thirds or one and a half times it)."""
    ratio = estimate / bpm
    ok = abs(ratio - 1) < 0.04
    octave = (not ok) and any(abs(ratio / k - 1) < 0.04 for k in (0.5, 2.0, 1 / 3, 3.0, 2 / 3, 1.5))
    return {"within_4pct": ok, "octave": octave}


def _tempo_shares(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """The share of songs within 4 %, an octave off, and other."""
    n = max(1, len(rows))
    return {"within_4pct": _r(sum(r["within_4pct"] for r in rows) / n), "octave": _r(sum(r["octave"] for r in rows) / n),
            "other": _r(sum(not r["within_4pct"] and not r["octave"] for r in rows) / n)}


def tracker_lag(controls: Controls = Controls()) -> int:
    """Frames the shown frame trails the audio head: the sampler's window plus beat lock's delay
    (what the beat tracker answers for in the engine)."""
    from core.motion.beat_lock import BeatLockParams

    return int(controls.window + BeatLockParams().delay)


def beat_tracker_probe(excerpts: Sequence[Excerpt], lag: int, skip_seconds: float = 2.0) -> dict[str, Any]:
    """The causal beat tracker that times beat lock (``core.audio.beat_tracker``), scored like
    the encoders' probe but without a fit: its beat phase of frame t - ``lag``, read when the
    audio up to frame t has been heard (``lag`` is the engine's latency, so this is the phase
    the shown frame gets), against the phase between librosa's offline beats of the excerpt;
    and per song the median of its running tempo after ``skip_seconds`` (``song_tempo``'s
    classes: within 4 %, an octave off, other)."""
    from core.audio.beat_tracker import BeatTracker
    from core.audio.probe import beat_targets

    errs, rows = [], []
    skip = int(skip_seconds * FPS)
    for e in excerpts:
        tr = BeatTracker(lag=lag)
        ph_ref, _, valid = beat_targets(e.beats, e.frames)
        est, bpm = np.full(e.frames, np.nan), []
        for t in range(e.frames):
            st = tr.step(e.audio[t * HOP:(t + 1) * HOP])
            if t - lag >= 0:
                est[t - lag] = tr.phase_at(t - lag)[0]
            if t >= skip:
                bpm.append(st.bpm)
        ok = valid & np.isfinite(est) & (np.arange(e.frames) >= skip)
        err = np.abs((est[ok] - ph_ref[ok] + 0.5) % 1.0 - 0.5)
        errs.append(err)
        r = float(np.median(bpm)) if bpm else float("nan")
        rows.append({"id": e.id, "bpm": round(e.bpm, 2), "tracker_bpm": round(r, 2), **_tempo_class(r, e.bpm),
                     "phase_err": _r(err.mean()) if len(err) else None})
    allerr = np.concatenate(errs) if errs else np.zeros(0)
    return {"songs": len(rows), "lag_frames": int(lag), "phase_err": _r(allerr.mean()) if len(allerr) else None,
            "chance_phase_err": 0.25, **_tempo_shares(rows), "per_song": rows}


def music_probe_recorded(corpus_dir: str | Path, synth_corpus: str | Path, checkpoint=None, split: str = "test",
                         seconds: float = 30.0, kinds: Sequence[str] = ("vqpae", "librosa"),
                         max_songs: int | None = None, train_songs: int | None = None,
                         excerpts: Sequence[Excerpt] | None = None, synth_seconds: float = 20.0) -> dict[str, Any]:
    """The rhythm probe of each encoder: fitted on the synthesized train split, scored on the
    synthesized test split and on the recorded ``split`` (or its ``excerpts``, already cut);
    fitted on the recorded train songs (their middle excerpts; at most ``train_songs``, 0 = leave
    this fit out), scored on the recorded ``split``; and the per-song tempo readout.

    The recorded songs' targets are librosa's offline beats, which are themselves ~0.12 beats off
    the synthesizer's exact ones on its tracks; so the synthesized test tracks are scored against
    librosa's beats of their middle ``synth_seconds`` too (``synth_test_librosa_beats``), and
    ``phase_err_ratio_librosa_beats`` compares the two kinds of music against one reference."""
    from core.audio.encoder import make_encoder
    from core.audio.probe import _split_rows, score_rows

    ckpt_dir = None
    if checkpoint is None:
        from core.model.bundle import DEFAULT_CHECKPOINT_DIR as ckpt_dir
    else:
        ckpt_dir = checkpoint
    test_ex = middle_excerpts(corpus_dir, split, seconds, max_songs) if excerpts is None else list(excerpts)
    train_ex = middle_excerpts(corpus_dir, "train", seconds, train_songs) if train_songs != 0 else []
    out: dict[str, Any] = {"songs": len(test_ex), "train_songs": len(train_ex), "checkpoint": str(ckpt_dir)}
    synth_ex = middle_excerpts(synth_corpus, "test", min(synth_seconds, _shortest_seconds(synth_corpus, "test")),
                               source=None)
    with tempfile.TemporaryDirectory() as tmp:
        root = _excerpt_corpus({"train": train_ex, "test": test_ex, "synth": synth_ex}, Path(tmp))
        for kind in kinds:
            enc = make_encoder(kind, ckpt_dir if kind == "vqpae" else None)
            syn_tr = _split_rows(enc, Path(synth_corpus), ("train",))
            syn_te = _split_rows(enc, Path(synth_corpus), ("test",))
            rec_te = _split_rows(enc, root, ("test",))
            res = {"synth_test": score_rows(enc, syn_tr, syn_te), "recorded_fit_synth": score_rows(enc, syn_tr, rec_te)}
            if train_ex:
                res["recorded_fit_recorded"] = score_rows(enc, _split_rows(enc, root, ("train",)), rec_te)
            if callable(getattr(enc, "tempo_readout", None)):
                res["song_tempo"] = song_tempo(enc, test_ex)
            rec_err = res["recorded_fit_synth"]["phase_err"]
            res["phase_err_ratio"] = _r(rec_err / res["synth_test"]["phase_err"])
            res["synth_test_librosa_beats"] = score_rows(enc, syn_tr, _split_rows(enc, root, ("synth",)))
            res["phase_err_ratio_librosa_beats"] = _r(rec_err / res["synth_test_librosa_beats"]["phase_err"])
            out[kind] = res
    return out


# --------------------------------------------------------------------------- the report's section

def recorded_section(corpus_dir: str | Path, synth_corpus: str | Path, checkpoint, checkpoint_dir: Path | None,
                     controls: Controls, split: str = "recorded_test", seconds: float = 30.0, seed: int = 0,
                     max_songs: int | None = None, verbose: bool = False) -> dict[str, Any]:
    """The evaluation report's recorded-music section: on the held-out recorded songs of
    ``split``, the shipped stream (``controls``) and the paper's stream (no beat lock, no hold)
    measured in the same run, the corpus dancer, the causal beat tracker, and the music probe of
    each encoder the checkpoint has (VQ-PAE against the librosa baseline; fitted on the train
    split of ``synth_corpus``). ``{"skipped": why}`` when ``corpus_dir`` has no such songs, so a
    report on a synthesized corpus alone still writes."""
    from core.engine import PAPER_STREAM

    t0 = time.perf_counter()
    try:
        ex = middle_excerpts(corpus_dir, split, seconds, max_songs)
    except (ValueError, FileNotFoundError) as e:
        return {"skipped": str(e), "corpus": str(corpus_dir), "split": split}
    if len(ex) < 2:
        return {"skipped": f"{corpus_dir}: {len(ex)} recorded song(s) with a beat in split {split!r}; "
                           "the chance level needs two", "corpus": str(corpus_dir), "split": split}
    streams: dict[str, Any] = {}
    dancer = None
    for name, ctl in (("shipped", controls), ("paper_stream", dataclasses.replace(controls, **PAPER_STREAM))):
        r = recorded_eval(corpus_dir, checkpoint, split, seconds, ctl, seed, verbose=verbose, excerpts=ex,
                          with_dancer=not streams)
        dancer = dancer or r["dancer"]
        streams[name] = {**r["model"], "controls": r["controls"], "tick_ms_p50_median": r["tick_ms_p50_median"]}
    kinds = ["librosa"]
    if checkpoint_dir is not None and (Path(checkpoint_dir) / "music.safetensors").is_file():
        kinds.insert(0, "vqpae")
    probe = music_probe_recorded(corpus_dir, synth_corpus, checkpoint_dir, split, seconds, kinds=kinds,
                                 train_songs=0, excerpts=ex)
    return {"corpus": str(corpus_dir), "synth_corpus": str(synth_corpus), "split": split, "seconds": seconds,
            "seed": seed, "songs": len(ex), "packages": sorted({e.package for e in ex}),
            "licences": sorted({e.licence for e in ex}),
            "beats": "librosa.beat.beat_track (defaults) on each excerpt; chance = the next song's beats",
            "streams": streams, "dancer": dancer, "music_probe": probe,
            "beat_tracker": beat_tracker_probe(ex, tracker_lag(controls)),
            "elapsed_s": round(time.perf_counter() - t0, 1)}
