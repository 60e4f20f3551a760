"""Recorded songs: where they come from (Debian packages, folders, files), which files make one song, reading one.

- ``fetch_packages(names, cache)``: freely licensed game music from Debian (GPL, CC BY-SA, BSD-like), fetched by
  name with ``apt-get download`` and unpacked with ``dpkg -x`` (no install, no root). Each
  package's ``copyright`` file gives the licence recorded on every clip made from it; songs
  kept inside a game archive (``.pk3``, a zip) are extracted to the cache.
- ``find_songs(paths)``: any folder or list of files the project's audio loader reads
  (``core.audio.io``: WAV, FLAC, OGG/Vorbis, Opus, MP3). A folder holding a song as separate
  stems (Frets on Fire: ``song.ogg`` + ``guitar.ogg`` + ``rhythm.ogg``) is one song whose
  stems are mixed; byte-identical files (a game that ships its music once per language) are
  one song; files shorter than ``MIN_SONG_S`` are sound effects and are left out.
- ``load_song(song)``: the song as mono audio at SR (stems summed; a long song's middle only).

``core.data.music_import`` turns these songs into corpus clips.
"""
from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import re
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from core.data.synth import SR

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".oga", ".opus", ".mp3")
# Stem names of Frets on Fire / Phase Shift song folders: ``song`` is the backing track.
STEM_NAMES = ("song", "guitar", "rhythm", "drums", "bass", "vocals", "keys", "crowd")
MIN_SONG_S = 20.0  # shorter files in a game's data are sound effects, not songs
DEFAULT_CACHE = Path(os.environ.get("DISCOFORCING_MUSIC_CACHE", "~/.cache/discoforcing/music")).expanduser()


# --------------------------------------------------------------------------- packages

@dataclass(frozen=True)
class PackageSpec:
    """Where a Debian package keeps its songs: file globs (relative to the unpacked root) and,
    for songs inside game archives, (archive glob, member glob) pairs; ``genre`` is the package's
    music as its game and track titles describe it (one label per package, not heard song by song)."""

    name: str
    include: tuple[str, ...] = ("**/*",)
    archives: tuple[tuple[str, str], ...] = ()
    note: str = ""
    genre: str = "unlabelled"


# Kenta Cho's shooting games ship their techno / trance tracks as Ogg beside WAV sound effects.
_CHO = "usr/share/games/{}/sounds/**/*.ogg"

PACKAGES: dict[str, PackageSpec] = {p.name: p for p in (
    PackageSpec("nexuiz-music", (), (("usr/share/games/nexuiz/data/music.pk3", "sound/cdtracks/*"),),
                "electronic / metal, inside a .pk3 archive", "electronic / metal"),
    PackageSpec("fretsonfire-songs-muldjord", ("usr/share/games/fretsonfire/data/songs/**/*",),
                note="metal, each song as stems (song.ogg + guitar.ogg [+ rhythm.ogg])", genre="rock / metal"),
    PackageSpec("warzone2100-music", ("usr/share/games/warzone2100/music/**/*",), note="Opus", genre="soundtrack"),
    PackageSpec("hyperrogue-music", ("usr/share/hyperrogue/music/*",), genre="soundtrack"),
    PackageSpec("planetblupi-music-ogg", ("usr/share/planetblupi/music/*",), genre="game pop"),
    PackageSpec("openarena-data", (), (("usr/share/games/openarena/*/*.pk3", "music/*"),),
                "its .pk3 archives hold sound effects; no music was found in 0.8.5split-14"),
    PackageSpec("wesnoth-1.16-music", ("usr/share/games/wesnoth/*/data/core/music/*", "usr/share/games/**/music/*"),
                note="orchestral", genre="orchestral"),
    PackageSpec("drascula-music", ("usr/share/scummvm/drascula/**/*",), note="one copy per language (deduplicated)",
                genre="soundtrack"),
    # the test split's packages (RECORDED_SPLITS): none of them has been heard by any choice made here
    PackageSpec("fretsonfire-songs-sectoid", ("usr/share/games/fretsonfire/data/songs/**/*",),
                note="each song as stems (song.ogg + guitar.ogg)", genre="rock / metal"),
    *(PackageSpec(f"{g}-data", (_CHO.format(g),), note="Kenta Cho's shooting game", genre="electronic")
      for g in ("a7xpg", "gunroar", "mu-cade", "parsec47", "rrootage", "torus-trooper")),
    PackageSpec("tumiki-fighters-data", (_CHO.format("tumiki-fighters"),), note="Kenta Cho's shooting game",
                genre="chiptune"),
    PackageSpec("powermanga-data", ("usr/share/games/powermanga/sound/**/music_*.ogg",), genre="chiptune"),
    PackageSpec("pushover-data", ("usr/share/pushover/themes/*.ogg",), note="one theme per world (aztec, japanese, ...)",
                genre="world / themed"),
    PackageSpec("xmoto-data", ("usr/share/games/xmoto/Textures/Musics/*.ogg",), genre="game pop / rock"),
    PackageSpec("extremetuxracer-data", ("usr/share/games/etr/music/*.ogg",), genre="game pop / rock"),
    PackageSpec("funnyboat", ("usr/share/games/funnyboat/data/*.ogg",), genre="game pop / rock"),
    PackageSpec("lincity-ng-data", ("usr/share/games/lincity-ng/music/**/*.ogg",), genre="game pop / rock"),
)}
# Recorded songs in three parts, whole packages each. Validation: the two packages that guided
# every choice of recipe and beat lock so far (21 songs, rock / metal / electronic, 90-190 bpm);
# choices are made here. Test: packages no choice has heard, read only to report a shipped change
# (rock / metal, electronic, chiptune, world / themed, game pop; docs/experiments/beat-tracker-scores.md).
# Train: the rest.
RECORDED_SPLITS: dict[str, tuple[str, ...]] = {
    "validation": ("nexuiz-music", "fretsonfire-songs-muldjord"),
    "test": ("fretsonfire-songs-sectoid", "a7xpg-data", "gunroar-data", "mu-cade-data", "parsec47-data",
             "rrootage-data", "torus-trooper-data", "tumiki-fighters-data", "powermanga-data", "pushover-data",
             "xmoto-data", "extremetuxracer-data", "funnyboat", "lincity-ng-data"),
}
# Held out of training (the importer's held-out split): every package of validation and test.
HELD_OUT_PACKAGES: tuple[str, ...] = RECORDED_SPLITS["validation"] + RECORDED_SPLITS["test"]
TEST_PACKAGES: tuple[str, ...] = HELD_OUT_PACKAGES  # the importer's name for its held-out packages
TRAIN_PACKAGES: tuple[str, ...] = tuple(n for n in PACKAGES if n not in HELD_OUT_PACKAGES)
RECORDED_SPLITS["train"] = TRAIN_PACKAGES


def package_split(name: str) -> str:
    """"train", "validation" or "test": the recorded split a known package belongs to."""
    if name not in PACKAGES:
        raise ValueError(f"unknown music package {name!r} (known: {', '.join(PACKAGES)})")
    return next(s for s, names in RECORDED_SPLITS.items() if name in names)


def licence_of(copyright_text: str) -> str:
    """The licence a Debian ``copyright`` file gives to the package's files: the ``License:``
    of the ``Files: *`` stanza of a machine-readable file, else the licence its prose names
    (Creative Commons, GPL with its version and "or later"), or the MIT / BSD text it quotes.
    "unknown" when it names none."""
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
    # permissive licences that a copyright file quotes in full rather than names
    if re.search(r"Permission is hereby granted, free of charge, to any person obtaining a copy", flat, re.I):
        return "MIT"
    if re.search(r"Redistribution and use in source and binary forms, with or without modification", flat, re.I):
        return "BSD-3-Clause" if re.search(r"neither the name", flat, re.I) else "BSD-2-Clause"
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
                          "songs": len(find_songs([dest], package=name)), "split": package_split(name),
                          "test": name in TEST_PACKAGES, "genre": PACKAGES[name].genre, "note": PACKAGES[name].note}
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


