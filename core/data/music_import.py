"""Recorded songs as corpus clips: fetch, find, annotate offline, choreograph, write.

Where the songs come from:

- ``fetch_packages(names, cache)``: freely licensed game music from Debian (GPL, CC BY-SA, BSD-like), fetched by
  name with ``apt-get download`` and unpacked with ``dpkg -x`` (no install, no root). Each
  package's ``copyright`` file gives the licence recorded on every clip made from it; songs
  kept inside a game archive (``.pk3``, a zip) are extracted to the cache.
- ``find_songs(paths)``: any folder or list of files the project's audio loader reads
  (``core.audio.io``: WAV, FLAC, OGG/Vorbis, Opus, MP3). A folder holding a song as separate
  stems (Frets on Fire: ``song.ogg`` + ``guitar.ogg`` + ``rhythm.ogg``) is one song whose
  stems are mixed; byte-identical files (a game that ships its music once per language) are
  one song; files shorter than ``MIN_SONG_S`` are sound effects and are left out.

What the importer knows about a song (``annotate``, offline, non-causal: training labels):
beats (librosa's ``beat_track`` with its defaults, the common reference of the recorded-music
checks; NOTES.md says why not beat-this / BeatNet), a beat confidence (how periodic the onset
envelope is at the tracked tempo, and how much stronger onsets are on the beats than between
them), downbeats (the bar phase with the strongest low-frequency onsets), a local tempo per
frame, sections (agglomerative segmentation of beat-synchronous timbre and loudness, cut on
downbeats, named by their loudness as the synthesizer names its sections), silences and a
loudness-based energy. A song in which no beat is found (speech, ambient) is imported with
no beats: the choreographer stands, and the quality report says so.

``import_music(src, out, ...)`` writes the same corpus format as ``data synth``
(``audio/<id>.wav``, ``motion/<id>.npz`` with the same per-frame annotations, ``index.json``)
with ``source``, ``package`` and ``licence`` per clip, and returns the same quality report.
"""
from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import re
import shutil
import subprocess
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from core.data.synth import FPS, HOP, SECTION_INDEX, SECTIONS, SR, STYLE_INDEX, STYLE_NAMES

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".oga", ".opus", ".mp3")
# Stem names of Frets on Fire / Phase Shift song folders: ``song`` is the backing track.
STEM_NAMES = ("song", "guitar", "rhythm", "drums", "bass", "vocals", "keys", "crowd")
MIN_SONG_S = 20.0  # shorter files in a game's data are sound effects, not songs
SILENCE_DB = -40.0  # below the song's peak loudness
MIN_SILENCE_S = 0.4
# Beat confidence (see ``beat_confidence``); calibrated on the synthesized corpus (all beat)
# and on noise, ambient pads and speech-like bursts (none), docs/experiments/recorded_music.md.
MIN_BEATS = 8
MIN_PULSE = 0.19
MIN_SALIENCE = 1.15
DEFAULT_CACHE = Path(os.environ.get("DISCOFORCING_MUSIC_CACHE", "~/.cache/discoforcing/music")).expanduser()


# --------------------------------------------------------------------------- packages

@dataclass(frozen=True)
class PackageSpec:
    """Where a Debian package keeps its songs: file globs (relative to the unpacked root) and,
    for songs inside game archives, (archive glob, member glob) pairs."""

    name: str
    include: tuple[str, ...] = ("**/*",)
    archives: tuple[tuple[str, str], ...] = ()
    note: str = ""


PACKAGES: dict[str, PackageSpec] = {p.name: p for p in (
    PackageSpec("nexuiz-music", (), (("usr/share/games/nexuiz/data/music.pk3", "sound/cdtracks/*"),),
                "electronic / metal, inside a .pk3 archive"),
    PackageSpec("fretsonfire-songs-muldjord", ("usr/share/games/fretsonfire/data/songs/**/*",),
                note="metal, each song as stems (song.ogg + guitar.ogg [+ rhythm.ogg])"),
    PackageSpec("warzone2100-music", ("usr/share/games/warzone2100/music/**/*",), note="Opus"),
    PackageSpec("hyperrogue-music", ("usr/share/hyperrogue/music/*",)),
    PackageSpec("planetblupi-music-ogg", ("usr/share/planetblupi/music/*",)),
    PackageSpec("openarena-data", (), (("usr/share/games/openarena/*/*.pk3", "music/*"),),
                "its .pk3 archives hold sound effects; no music was found in 0.8.5split-14"),
    PackageSpec("wesnoth-1.16-music", ("usr/share/games/wesnoth/*/data/core/music/*", "usr/share/games/**/music/*"),
                note="orchestral"),
    PackageSpec("drascula-music", ("usr/share/scummvm/drascula/**/*",), note="one copy per language (deduplicated)"),
)}
# Held out of training as the recorded-music test split: whole packages (21 songs, rock / metal /
# electronic, 90-190 bpm), the kind of music a new user uploads first.
TEST_PACKAGES: tuple[str, ...] = ("nexuiz-music", "fretsonfire-songs-muldjord")
TRAIN_PACKAGES: tuple[str, ...] = tuple(n for n in PACKAGES if n not in TEST_PACKAGES)


def licence_of(copyright_text: str) -> str:
    """The licence a Debian ``copyright`` file gives to the package's files: the ``License:``
    of the ``Files: *`` stanza of a machine-readable file, else the licence its prose names
    (Creative Commons, GPL with its version and "or later"). "unknown" when it names none."""
    text = copyright_text
    if re.match(r"\s*Format:", text):
        for stanza in re.split(r"\n\s*\n", text):
            if re.search(r"^Files:\s*\*\s*$", stanza, re.M):
                m = re.search(r"^License:\s*(\S+)", stanza, re.M)
                if m:
                    return m.group(1)
    flat = re.sub(r"\s+", " ", text)
    m = re.search(r"Creative Commons Attribut\w*[ -]Share[ -]?Alike\w*(?: licen[cs]e)? (\d\.\d)", flat, re.I)
    if m:
        return f"CC-BY-SA-{m.group(1)}"
    m = re.search(r"Creative Commons Attribut\w*(?: licen[cs]e)? (\d\.\d)", flat, re.I)
    if m:
        return f"CC-BY-{m.group(1)}"
    m = re.search(r"GNU General Public License[^.]{0,80}?version (\d)", flat, re.I)
    if m:
        later = re.search(r"(any|at your option)[^.]{0,30}later version", flat, re.I)
        return f"GPL-{m.group(1)}{'+' if later else ''}"
    return "unknown"


def _run(cmd: Sequence[str], cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), cwd=cwd, capture_output=True, text=True)


def fetch_packages(names: Sequence[str] = tuple(PACKAGES), cache: str | Path = DEFAULT_CACHE,
                   update: bool = False) -> dict[str, Any]:
    """Fetch Debian packages by name into ``cache`` (``debs/``, unpacked under ``pkg/<name>/``),
    extract the songs kept in game archives, and write ``cache/packages.json`` (version,
    licence, copyright file per package). A package already unpacked is not fetched again.
    ``update`` runs ``apt-get update`` first (root only). Returns the manifest."""
    cache = Path(cache).expanduser()
    debs, pkg_root = cache / "debs", cache / "pkg"
    debs.mkdir(parents=True, exist_ok=True)
    pkg_root.mkdir(parents=True, exist_ok=True)
    unknown = [n for n in names if n not in PACKAGES]
    if unknown:
        raise ValueError(f"unknown music package(s) {unknown} (known: {', '.join(PACKAGES)})")
    if shutil.which("apt-get") is None or shutil.which("dpkg") is None:
        raise RuntimeError("fetching music needs apt-get and dpkg (a Debian or Ubuntu machine); "
                           "point `data import-music --src` at audio files instead")
    if update:
        r = _run(["apt-get", "update", "-qq"])
        if r.returncode != 0:
            raise RuntimeError(f"apt-get update failed (it needs root): {r.stderr.strip()[-300:]}")
    manifest_path = cache / "packages.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    for name in names:
        dest = pkg_root / name
        deb = sorted(debs.glob(f"{name}_*.deb"))
        if not deb:
            r = _run(["apt-get", "download", "-q", name], cwd=debs)
            deb = sorted(debs.glob(f"{name}_*.deb"))
            if r.returncode != 0 or not deb:
                raise RuntimeError(f"apt-get download {name} failed: {(r.stderr or r.stdout).strip()[-300:]} "
                                   "(run `apt-get update` once, as root, if the package lists are missing)")
        deb_path = deb[-1]
        if not (dest / ".unpacked").exists():
            if dest.exists():
                shutil.rmtree(dest)
            dest.mkdir(parents=True)
            r = _run(["dpkg", "-x", str(deb_path), str(dest)])
            if r.returncode != 0:
                raise RuntimeError(f"dpkg -x {deb_path.name} failed: {r.stderr.strip()[-300:]}")
            _extract_archives(PACKAGES[name], dest)
            (dest / ".unpacked").write_text(deb_path.name + "\n")
        version = _run(["dpkg-deb", "-f", str(deb_path), "Version"]).stdout.strip()
        cfile = dest / "usr/share/doc" / name / "copyright"
        licence = licence_of(cfile.read_text(errors="replace")) if cfile.exists() else "unknown"
        manifest[name] = {"version": version, "deb": deb_path.name, "licence": licence,
                          "copyright": str(cfile.relative_to(dest)) if cfile.exists() else None,
                          "songs": len(find_songs([dest], package=name)), "test": name in TEST_PACKAGES,
                          "note": PACKAGES[name].note}
    manifest_path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return {"cache": str(cache), "packages": {n: manifest[n] for n in names}}


def _extract_archives(spec: PackageSpec, root: Path) -> None:
    for arch_glob, member_glob in spec.archives:
        for arch in sorted(root.glob(arch_glob)):
            with zipfile.ZipFile(arch) as z:
                for info in z.infolist():
                    n = info.filename
                    if info.is_dir() or not fnmatch.fnmatch(n, member_glob) or not n.lower().endswith(AUDIO_SUFFIXES):
                        continue
                    target = root / "_extracted" / arch.stem / n
                    if ".." in Path(n).parts:
                        continue
                    target.parent.mkdir(parents=True, exist_ok=True)
                    with z.open(info) as f, open(target, "wb") as g:
                        shutil.copyfileobj(f, g)


# --------------------------------------------------------------------------- songs

@dataclass(frozen=True)
class Song:
    """One song: its files (several stems to mix, or one), where it came from, its licence."""

    id: str
    files: tuple[Path, ...]
    package: str
    licence: str
    relpath: str  # inside the package / source folder

    @property
    def stems(self) -> bool:
        return len(self.files) > 1


def _safe(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", s).strip("_")


def _sha1(path: Path) -> str:
    h = hashlib.sha1()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _duration_s(path: Path) -> float | None:
    import soundfile as sf

    try:
        info = sf.info(str(path))
    except Exception:  # noqa: BLE001 - unreadable files are reported by the importer
        return None
    return float(info.frames) / float(info.samplerate) if info.samplerate else None


def _package_files(root: Path, package: str) -> list[Path]:
    spec = PACKAGES[package]
    files: set[Path] = set()
    for g in spec.include:
        files |= {p for p in root.glob(g) if p.is_file()}
    files |= {p for p in (root / "_extracted").rglob("*") if p.is_file()} if (root / "_extracted").is_dir() else set()
    return sorted(p for p in files if p.suffix.lower() in AUDIO_SUFFIXES and "/doc/" not in str(p))


def find_songs(paths: Sequence[str | Path], package: str | None = None, licence: str | None = None,
               min_seconds: float = MIN_SONG_S) -> list[Song]:
    """The songs under ``paths`` (files or folders), sorted by id. A folder that is an unpacked
    Debian music package (``usr/share/doc/<name>/copyright``) or a cache of them (``pkg/<name>``)
    gives each song its package and licence; any other folder is its own "package" (its name)
    with ``licence`` (default "unknown: user's own files")."""
    songs: list[Song] = []
    seen: dict[str, str] = {}
    for p in paths:
        p = Path(p).expanduser()
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such file or folder")
        if p.is_dir() and (p / "pkg").is_dir() and not (p / "usr").exists():
            p = p / "pkg"
        if p.is_dir() and not (p / "usr").exists() and any((c / "usr/share/doc").is_dir() for c in p.iterdir() if c.is_dir()):
            for c in sorted(x for x in p.iterdir() if x.is_dir() and (x / "usr/share/doc").is_dir()):
                songs += _songs_in(c, c.name, licence, min_seconds, seen)
        elif p.is_dir():
            pkg = package or (p.name if (p / "usr/share/doc" / p.name).is_dir() else _safe(p.name) or "music")
            songs += _songs_in(p, pkg, licence, min_seconds, seen)
        else:
            if p.suffix.lower() not in AUDIO_SUFFIXES:
                raise ValueError(f"{p}: not an audio file the loader reads ({', '.join(AUDIO_SUFFIXES)})")
            pkg = package or "files"
            sid = _unique_id(f"{_safe(pkg)}__{_safe(p.stem)}", songs)
            songs.append(Song(sid, (p,), pkg, licence or "unknown: user's own files", p.name))
    return sorted(songs, key=lambda s: s.id)


def _unique_id(sid: str, songs: Iterable[Song]) -> str:
    taken = {s.id for s in songs}
    out, k = sid, 1
    while out in taken:
        k += 1
        out = f"{sid}_{k}"
    return out


def _songs_in(root: Path, package: str, licence: str | None, min_seconds: float, seen: dict[str, str]) -> list[Song]:
    cfile = root / "usr/share/doc" / package / "copyright"
    lic = licence or (licence_of(cfile.read_text(errors="replace")) if cfile.exists() else "unknown: user's own files")
    files = _package_files(root, package) if package in PACKAGES and (root / "usr").is_dir() else sorted(
        q for q in root.rglob("*") if q.is_file() and q.suffix.lower() in AUDIO_SUFFIXES)
    by_dir: dict[Path, list[Path]] = {}
    for f in files:
        by_dir.setdefault(f.parent, []).append(f)
    out: list[Song] = []
    for d, fs in sorted(by_dir.items()):
        stems = [f for f in fs if f.stem.lower() in STEM_NAMES]
        groups: list[list[Path]]
        if any(f.stem.lower() == "song" for f in stems) and len(stems) >= 2:
            order = {n: i for i, n in enumerate(STEM_NAMES)}
            groups = [sorted(stems, key=lambda f: order[f.stem.lower()])]
            groups += [[f] for f in fs if f not in stems]
        else:
            groups = [[f] for f in fs]
        for g in groups:
            dur = _duration_s(g[0])
            if dur is None or dur < min_seconds:
                continue
            digest = _sha1(g[0])
            if digest in seen:  # the same recording shipped twice (one copy per language)
                continue
            seen[digest] = str(g[0])
            rel = g[0].parent.relative_to(root) if len(g) > 1 else g[0].relative_to(root)
            name = (g[0].parent.name if len(g) > 1 else g[0].stem)
            sid = _unique_id(f"{_safe(package)}__{_safe(name)}", out)
            out.append(Song(sid, tuple(g), package, lic, str(rel)))
    return out


def _read_window(path: Path, start_s: float, seconds: float) -> np.ndarray:
    """``seconds`` of a file from ``start_s``, mono at SR (the loader's resampler), decoding
    only that stretch."""
    import soundfile as sf

    from core.audio.io import AudioError, Resampler

    try:
        with sf.SoundFile(str(path)) as f:
            sr = int(f.samplerate)
            f.seek(int(start_s * sr))
            block = f.read(int(round(seconds * sr)), dtype="float32", always_2d=True)
    except (sf.LibsndfileError, RuntimeError) as e:
        raise AudioError(f"{path}: not a readable audio file: {e}") from e
    if not np.isfinite(block).all():
        raise AudioError(f"{path}: contains NaN or infinite samples")
    return Resampler(sr, SR).process(block.mean(axis=1), final=True)


def load_song(song: Song, max_seconds: float | None = None) -> tuple[np.ndarray, float, float]:
    """(audio, seconds in the file, start in the file): mono float32 at SR; stems are summed
    (then scaled down only if the sum would clip). With ``max_seconds``, a longer song gives
    its middle ``max_seconds`` (only that stretch is decoded)."""
    from core.audio.io import load_audio

    full = _duration_s(song.files[0]) or 0.0
    if max_seconds is not None and full > max_seconds:
        start = (full - max_seconds) / 2.0
        parts = [_read_window(f, start, max_seconds) for f in song.files]
    else:
        start = 0.0
        parts = [load_audio(f) for f in song.files]
    n = max(len(p) for p in parts)
    mix = np.zeros(n, dtype=np.float64)
    for p in parts:
        mix[: len(p)] += p
    peak = float(np.abs(mix).max()) if n else 0.0
    if peak > 0.99:
        mix *= 0.99 / peak
    return mix.astype(np.float32), float(full), float(start)


# --------------------------------------------------------------------------- annotation

@dataclass
class MusicAnalysis:
    """Offline annotations of one recording (frames at 30 fps)."""

    frames: int
    bpm: float
    beat_times: np.ndarray  # (B,) s; empty when no beat was found
    beat_in_bar: np.ndarray  # (B,) 0 on downbeats
    meter: int
    tempo: np.ndarray  # (T,) local bpm, 0 outside the beat grid and in silence
    energy: np.ndarray  # (T,) 0..1 loudness
    loudness_db: np.ndarray  # (T,) dB re the song's peak
    silence: np.ndarray  # (K, 2) [start, end) frames
    sections: list[dict[str, Any]]  # start, end (frames), name, energy, style
    section: np.ndarray  # (T,) index into SECTIONS
    style: np.ndarray  # (T,) index into STYLE_NAMES, -1 in silence
    confidence: dict[str, float]
    has_beat: bool
    reason: str = ""  # why there is no beat
    tracker: str = "librosa.beat.beat_track (defaults)"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def beats(self) -> np.ndarray:
        return np.round(self.beat_times * FPS).astype(np.int64)

    @property
    def downbeat_times(self) -> np.ndarray:
        return self.beat_times[self.beat_in_bar == 0]

    def beat_style(self) -> list[str]:
        f = np.clip(self.beats, 0, max(self.frames - 1, 0))
        return [STYLE_NAMES[int(s)] if s >= 0 else "house" for s in self.style[f]] if self.frames else []


def beat_confidence(onset_env: np.ndarray, beat_frames: np.ndarray, fps: float) -> dict[str, float]:
    """How much of a beat there is. ``pulse``: the highest autocorrelation (normalised by lag 0)
    of the onset envelope, less its 1 s moving average (slow swells are not a beat), at a lag
    of one beat between 50 and 200 bpm: ~0.3-0.9 for music with a beat, near 0 for noise and
    ~0.1 for speech. ``salience``: mean onset strength on the tracked beats over its mean
    everywhere (1 = the beats are no stronger than anything else). ``regularity``: 1 - the
    coefficient of variation of the beat intervals."""
    from scipy.ndimage import uniform_filter1d

    env = np.asarray(onset_env, dtype=np.float64)
    out = {"pulse": 0.0, "salience": 0.0, "regularity": 0.0}
    lo, hi = int(np.floor(60.0 / 200.0 * fps)), int(np.ceil(60.0 / 50.0 * fps))
    if len(env) < 4 * hi or len(beat_frames) < 3:
        return out
    x = env - uniform_filter1d(env, size=int(round(fps)), mode="nearest")
    x = x - x.mean()
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(spec * np.conj(spec))[:n]
    if ac[0] <= 0:
        return out
    ac = ac / ac[0] * n / np.maximum(n - np.arange(n), 1)  # unbiased: long lags see fewer pairs
    b = np.clip(np.asarray(beat_frames, dtype=np.int64), 0, len(env) - 1)
    iv = np.diff(b).astype(np.float64)
    out["pulse"] = round(float(ac[lo:hi + 1].max()), 4)
    out["salience"] = round(float(env[b].mean() / max(env.mean(), 1e-9)), 4)
    out["regularity"] = round(float(1.0 - iv.std() / max(iv.mean(), 1e-9)), 4) if len(iv) else 0.0
    return out


def annotate(audio: np.ndarray, sr: int = SR, meter: int = 4) -> MusicAnalysis:
    """Offline annotations of a recording (mono float32; resampled to SR if ``sr`` differs)."""
    import librosa
    from scipy.ndimage import gaussian_filter1d, median_filter

    from core.data.choreo import style_from_hearing

    y = np.asarray(audio, dtype=np.float32)
    if y.ndim != 1:
        raise ValueError(f"annotate needs mono audio (N,), got shape {y.shape}")
    if sr != SR:
        y = librosa.resample(y, orig_sr=sr, target_sr=SR).astype(np.float32)
    T = len(y) // HOP
    if T < 2 * FPS:
        raise ValueError(f"the recording is too short to annotate ({len(y) / SR:.2f} s < 2 s)")
    y = y[: T * HOP]
    if not np.all(np.isfinite(y)):
        raise ValueError("the recording contains NaN or infinite samples")
    rms = librosa.feature.rms(y=y, frame_length=2048, hop_length=HOP, center=True)[0][:T]
    rms = np.pad(rms, (0, max(0, T - len(rms))))
    peak = float(rms.max())
    loud = 20 * np.log10(np.maximum(rms, 1e-7) / max(peak, 1e-7))
    quiet = (loud < SILENCE_DB) | (rms < 1e-4)
    silence = _runs(quiet, int(MIN_SILENCE_S * FPS))
    sil_mask = np.zeros(T, bool)
    for a, b in silence:
        sil_mask[a:b] = True
    # beats: librosa's offline tracker, defaults (its own 512-sample hop)
    env = librosa.onset.onset_strength(y=y, sr=SR)
    tempo, bt = librosa.beat.beat_track(onset_envelope=env, sr=SR, units="time")
    bpm = float(np.atleast_1d(tempo)[0])
    bt = np.asarray(bt, dtype=np.float64)
    bt = bt[~sil_mask[np.clip(np.round(bt * FPS).astype(np.int64), 0, T - 1)]] if len(bt) else bt
    env_fps = SR / 512.0
    conf = beat_confidence(env, np.round(bt * env_fps).astype(np.int64), env_fps)
    music_frames = int((~sil_mask).sum())
    reason = ""
    if music_frames < 2 * FPS:
        reason = "silent (less than 2 s above -40 dB)"
    elif len(bt) < MIN_BEATS:
        reason = f"the tracker found {len(bt)} beats (< {MIN_BEATS})"
    elif conf["pulse"] < MIN_PULSE:
        reason = f"no periodic pulse (onset autocorrelation {conf['pulse']:.2f} < {MIN_PULSE} at any beat period)"
    elif conf["salience"] < MIN_SALIENCE:
        reason = f"the tracked beats are no stronger than the rest (salience {conf['salience']:.2f} < {MIN_SALIENCE})"
    has_beat = not reason
    if not has_beat:
        bt = np.zeros(0)
    # downbeats: the bar phase whose beats carry the strongest low-frequency onsets
    low = librosa.onset.onset_strength(y=y, sr=SR, hop_length=HOP, fmax=250, n_mels=32)
    low = np.pad(low, (0, max(0, T - len(low))))[:T]
    bfr = np.clip(np.round(bt * FPS).astype(np.int64), 0, T - 1)
    k0 = int(np.argmax([low[bfr[k::meter]].mean() if len(bfr[k::meter]) else 0.0 for k in range(meter)])) if len(bt) else 0
    bib = ((np.arange(len(bt)) - k0) % meter).astype(np.int64)
    # local tempo: median of the nearest 8 beat intervals, held between beats
    tempo_f = np.zeros(T, np.float32)
    if len(bt) >= 3:
        iv = np.diff(bt)
        loc = 60.0 / median_filter(iv, size=min(9, len(iv) | 1), mode="nearest")
        for j in range(len(iv)):
            a, b = int(round(bt[j] * FPS)), int(round(bt[j + 1] * FPS))
            if b - a <= int(2.5 * np.median(iv) * FPS):  # not across a gap in the grid
                tempo_f[a:b] = loc[j]
        tempo_f[sil_mask] = 0.0
    # energy: loudness between the song's 10th and 95th percentile of non-silent frames
    ok = ~sil_mask
    lo, hi = np.percentile(loud[ok], [10, 95]) if ok.any() else (-60.0, 0.0)
    energy = np.clip((gaussian_filter1d(loud, 3.0) - lo) / max(hi - lo, 1e-3), 0.0, 1.0)
    energy[sil_mask] = 0.0
    # sections
    sections = _sections(y, T, bt, bib, energy, sil_mask, has_beat)
    section = np.zeros(T, np.int8)
    style = np.full(T, -1, np.int8)
    percuss = conf["salience"]
    for s in sections:
        a, b = s["start"], s["end"]
        section[a:b] = SECTION_INDEX[s["name"]]
        t_here = tempo_f[a:b][tempo_f[a:b] > 0]
        s_bpm = float(np.median(t_here)) if len(t_here) else bpm
        s["bpm"] = round(s_bpm, 2)
        if s["name"] != "silence":
            s["style"] = style_from_hearing(s_bpm if has_beat else 0.0, s["energy"], percuss)
            style[a:b] = STYLE_INDEX[s["style"]]
    section[sil_mask] = SECTION_INDEX["silence"]
    style[sil_mask] = -1
    return MusicAnalysis(frames=T, bpm=round(bpm, 2) if has_beat else 0.0, beat_times=bt, beat_in_bar=bib,
                         meter=meter, tempo=tempo_f, energy=energy.astype(np.float32),
                         loudness_db=loud.astype(np.float32), silence=silence, sections=sections,
                         section=section, style=style, confidence=conf, has_beat=has_beat, reason=reason,
                         extra={"tracker_bpm": round(bpm, 2)})


def _sections(y: np.ndarray, T: int, bt: np.ndarray, bib: np.ndarray, energy: np.ndarray, sil: np.ndarray,
              has_beat: bool) -> list[dict[str, Any]]:
    """Sections: agglomerative segmentation of per-bar timbre (MFCC) and loudness, one section
    per ~20 s; boundaries on downbeats (or every 2 s without a beat), silences their own
    sections. Named by loudness: the loud ones "drop", a rise into one "build", a quiet one in
    the middle "breakdown", the first and last "intro"/"outro" when quieter, the rest "verse"."""
    import librosa

    if has_beat and (bib == 0).sum() >= 4:
        cuts = np.unique(np.r_[0, np.round(bt[bib == 0] * FPS).astype(np.int64), T])
    else:
        cuts = np.unique(np.r_[np.arange(0, T, 2 * FPS), T])
    cuts = cuts[(cuts >= 0) & (cuts <= T)]
    mf = librosa.feature.mfcc(y=y, sr=SR, hop_length=HOP, n_mfcc=13)[:, :T]
    feats = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        seg = mf[:, a:max(b, a + 1)]
        feats.append(np.r_[seg.mean(1), 8.0 * energy[a:max(b, a + 1)].mean()])
    F = np.asarray(feats).T
    F = (F - F.mean(1, keepdims=True)) / (F.std(1, keepdims=True) + 1e-6)
    k = int(np.clip(round(T / FPS / 20.0), 1, min(12, F.shape[1])))
    bounds = [0] if k == 1 else list(librosa.segment.agglomerative(F, k))
    starts = sorted({int(cuts[i]) for i in bounds} | {0})
    ends = starts[1:] + [T]
    # silences split sections and are sections of their own
    pieces: list[tuple[int, int, bool]] = []
    for a, b in zip(starts, ends):
        i = a
        while i < b:
            j = i
            while j < b and sil[j] == sil[i]:
                j += 1
            pieces.append((i, j, bool(sil[i])))
            i = j
    pieces = [p for p in pieces if p[1] > p[0]]
    e_mean = [float(energy[a:b].mean()) for a, b, _ in pieces]
    music_e = [e for e, p in zip(e_mean, pieces) if not p[2]]
    hi = np.percentile(music_e, 70) if music_e else 1.0
    med = np.median(music_e) if music_e else 0.5
    out = []
    n = len(pieces)
    for i, ((a, b, is_sil), e) in enumerate(zip(pieces, e_mean)):
        if is_sil:
            name = "silence"
        elif e >= hi and e > 0.45:
            name = "drop"
        elif i + 1 < n and not pieces[i + 1][2] and e_mean[i + 1] >= hi and energy[a:b][-FPS:].mean() > e + 0.03:
            name = "build"
        elif i == 0 and e < med:
            name = "intro"
        elif i == n - 1 and e < med:
            name = "outro"
        elif e < 0.6 * med:
            name = "breakdown"
        else:
            name = "verse"
        out.append({"start": int(a), "end": int(b), "name": name, "energy": round(e, 4)})
    return out


def _runs(mask: np.ndarray, min_len: int) -> np.ndarray:
    out, i, T = [], 0, len(mask)
    while i < T:
        if mask[i]:
            j = i
            while j < T and mask[j]:
                j += 1
            if j - i >= min_len:
                out.append((i, j))
            i = j
        else:
            i += 1
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


def to_annotations(an: MusicAnalysis):
    """The choreographer's view of an analysis (``core.data.choreo.Annotations``)."""
    from core.data.choreo import Annotations

    return Annotations(frames=an.frames, beat_times=an.beat_times.copy(), beat_in_bar=an.beat_in_bar.copy(),
                       meter=np.full(len(an.beat_times), an.meter, dtype=np.int64), beat_style=an.beat_style(),
                       energy=an.energy.astype(np.float64), silence=an.silence.copy(), tempo=an.tempo.copy(),
                       source="recorded", extra={"bpm": an.bpm, "has_beat": an.has_beat})


# --------------------------------------------------------------------------- import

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


def _import_one(job: dict[str, Any]) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    from core.data.choreo import choreograph, random_dancer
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
    an = annotate(audio)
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

    return {"clips": len(qs), "bas": m("bas"), "skate_share": m("skate_share"),
            "skate_share_2p5cm_0p5ms": m("skate_share_2p5cm_0p5ms"), "planted_slide_max_m": mx("planted_slide_max_m"),
            "min_height_m": (round(float(min(q["min_height_m"] for q in qs)), 5) if qs else None),
            "penetration_share": m("penetration_share"), "speed_max_ms": mx("speed_max_ms"),
            "speed_p999_ms": mx("speed_p999_ms"), "stillness_ratio_max": (round(max(still), 4) if still else None),
            "silences_checked": len(still), "stillness_pass": bool(all(s < STILL_RATIO for s in still))}


def import_music(src: Sequence[str | Path] | str | Path, out_dir: str | Path, test_packages: Sequence[str] = TEST_PACKAGES,
                 seed: int = 0, jobs: int = 1, append: bool = False, test_split: str = "test",
                 licence: str | None = None, max_songs: int | None = None,
                 max_seconds: float | None = MAX_SONG_S, min_seconds: float = MIN_SONG_S) -> dict[str, Any]:
    """Import recorded songs as (music, dance) corpus clips; returns the import and quality report.

    ``src``: files and folders (see ``find_songs``). Songs of ``test_packages`` go to the split
    ``test_split`` (held out of training), the rest to train / val. ``append`` adds the clips to
    an existing corpus (the synthesized one), replacing clips with the same id; otherwise ``out``
    must not hold another corpus. ``licence`` is the licence of a user's own files. A song longer
    than ``max_seconds`` gives its middle ``max_seconds`` (None: whole songs)."""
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
    jobs_l = [{"song": s, "out": str(out), "seed": int(seed), "max_seconds": max_seconds,
               "split": test_split if split_of(s, test_packages) == "test" else split_of(s, test_packages)}
              for s in songs]
    if jobs > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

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
                                       "test_packages": list(test_packages), "test_split": test_split}]
        index["sources"] = sorted(set(old.get("sources", [old.get("source", "synth")])) | {"recorded"})
        index["clips"] = clips
    else:
        index = {"version": 1, "fps": FPS, "sr": SR, "source": "recorded", "sources": ["recorded"],
                 "generator": {"name": "core.data.music_import.import_music", "seed": int(seed),
                               "test_packages": list(test_packages), "test_split": test_split},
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
               "note": ("dancer BAS is scored against the clip's own annotated beats (librosa's); a song with no "
                        "beat has no BAS and a dancer who stands")}
    return {"out": str(out), "songs": len(songs), "clips": len(new), "skipped": skipped, "splits": splits,
            "packages": {k: len(v) for k, v in sorted(by_pkg.items())},
            "licences": sorted({e["licence"] for e in new}),
            "test_packages": [p for p in test_packages if p in by_pkg], "test_split": test_split,
            "seconds": round(sum(e["seconds"] for e in new), 2), "no_beat": [n["id"] for n in no_beat],
            "quality": quality, "elapsed_s": round(time.perf_counter() - t0, 2), "jobs": jobs}
