"""Import AIST++ and FineDance into this project's corpus format (the layout ``core.data.index`` reads).

Both importers write ``out/index.json`` and ``out/motion/<id>.npz`` (``core.motion.io`` schema,
30 fps, canonicalized per clip: floor at the lowest foot joint, pelvis starting over the origin,
facing +z) and reference the dataset's own music files by a path relative to the index (in
``index.json``) and to the ``.npz`` (in its ``audio`` key); no audio is copied or resampled.
The body is this project's neutral rest skeleton (``REST_OFFSETS``): neither dataset gives a body
shape we use. Each returns a report dict::

    {"source", "src", "out", "clips", "seconds", "splits": {"train", "val", "test"},
     "failed": [{"name", "error"}], "skipped": {...}, "warnings": [...], ...}

A sequence that cannot be read (truncated pickle, wrong shape, NaN) is listed in ``failed`` and
the rest are converted; missing split files and missing folders raise at once.

AIST++ (``src``): ``motions/<seq>.pkl`` — dicts with ``smpl_poses`` (N, 72) axis-angle,
``smpl_trans`` (N, 3), ``smpl_scaling`` (1,), 60 fps, y up. Frames are taken every other one
(30 fps); translation in metres is ``smpl_trans / smpl_scaling``; the first 22 SMPL joints are
used. Splits: ``crossmodal_train.txt``, ``crossmodal_val.txt``, ``crossmodal_test.txt`` and
``ignore_list.txt`` are looked for in ``src/splits/`` and then ``src/``; sequences on the ignore
list or on no list are skipped (counted in the report). The music id is the second-to-last
``_`` field (``gBR_sBM_cAll_d04_mBR0_ch02`` -> ``mBR0``), its file ``src/music/<mid>.{wav,mp3}``
(or ``src/wav/``, ``src/audio/``); the style is the genre code (first field).

FineDance (``src``): ``motion/NNN.npy`` (T, 315) = root translation (3) + 52 joints x 6D in
SMPL-X order (root, 21 body, 2 x 15 hands), 30 fps; ``music_wav/NNN.wav``. The first 22 joints
are SMPL's body. The 6D is pytorch3d's ``matrix_to_rotation_6d`` (the first two ROWS of each
matrix, FineDance's ``ax_to_6v``), the same convention as ``core.motion.rotations.sixd_to_matrix``,
which decodes it (Gram-Schmidt). Official test songs are ``FINEDANCE_TEST``; ``FINEDANCE_IGNORE``
is skipped (130 is on both: ignored); val is every 20th of the sorted remaining train ids,
starting at the 10th (``finedance_val_ids``), so it is deterministic and ~5% of train.
FineDance is taken to be y up like SMPL-X; a clip whose head is not above its pelvis on average
is reported in ``warnings``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

from core.audio.io import SR
from core.motion.canonical import canonicalize
from core.motion.io import Motion, save_motion
from core.motion.rotations import axis_angle_to_matrix, sixd_to_matrix
from core.motion.skeleton import NUM_JOINTS, REST_OFFSETS
from core.motion.smpl import SMPLModelError, restricted_load
from core.timebase import FPS

AIST_FPS = 60
AIST_GENRES = {
    "gBR": "break", "gPO": "pop", "gLO": "lock", "gMH": "middle_hiphop", "gLH": "la_hiphop",
    "gHO": "house", "gWA": "waack", "gKR": "krump", "gJS": "street_jazz", "gJB": "ballet_jazz",
}
AIST_LICENCE = "AIST++ annotations CC BY 4.0 (Google); AIST Dance DB terms for the music"
FINEDANCE_TEST = ("063", "132", "143", "036", "098", "198", "130", "012", "211", "193",
                  "179", "065", "137", "161", "092", "120", "037", "109", "204", "144")
FINEDANCE_IGNORE = tuple(f"{i:03d}" for i in range(116, 124)) + ("202", "130")
FINEDANCE_LICENCE = "FineDance (research use; see the dataset's terms)"
FINEDANCE_DIM = 3 + 52 * 6
AUDIO_EXTS = (".wav", ".mp3", ".flac", ".ogg")


class ImportErrorBadInput(ValueError):
    """One sequence (or split file) that cannot be imported; the message names the file."""


# --------------------------------------------------------------------------- shared


def _rel(target: Path, start: Path) -> str:
    return os.path.relpath(Path(target).resolve(), Path(start).resolve())


def _finite(a: np.ndarray, what: str, path: Path) -> None:
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a.reshape(a.shape[0], -1)))[0, 0] if a.ndim else 0
        raise ImportErrorBadInput(f"{path}: '{what}' contains NaN or inf (first at frame {bad})")


def _write_clip(out: Path, clip_id: str, rotations: np.ndarray, root: np.ndarray, fps: int,
                audio: Path | None, meta: dict[str, Any]) -> tuple[Path, Motion]:
    rot, rt, joints = canonicalize(rotations, root, REST_OFFSETS)
    npz = out / "motion" / f"{clip_id}.npz"
    m = Motion(rotations=rot, root=rt, offsets=REST_OFFSETS, joints=joints, fps=fps, meta=meta,
               audio=_rel(audio, npz.parent) if audio is not None else None)
    save_motion(npz, m)
    return npz, m


def _finish(out: Path, source: str, clips: list[dict], report: dict[str, Any]) -> dict[str, Any]:
    index = {"version": 1, "fps": FPS, "sr": SR, "source": source, "clips": clips}
    out.mkdir(parents=True, exist_ok=True)
    (out / "index.json").write_text(json.dumps(index, indent=1))
    report["clips"] = len(clips)
    report["seconds"] = round(float(sum(c["seconds"] for c in clips)), 3)
    report["splits"] = {s: sum(c["split"] == s for c in clips) for s in ("train", "val", "test")}
    report["index"] = str(out / "index.json")
    return report


def _convert_all(names: list[str], convert: Callable[[str], dict], report: dict[str, Any]) -> list[dict]:
    clips = []
    for name in names:
        try:
            clips.append(convert(name))
        except (ImportErrorBadInput, SMPLModelError, ValueError, OSError) as e:
            report["failed"].append({"name": name, "error": str(e)})
    return clips


# --------------------------------------------------------------------------- AIST++


def aist_music_id(name: str) -> str:
    """``gBR_sBM_cAll_d04_mBR0_ch02`` -> ``mBR0`` (the second-to-last ``_`` field)."""
    parts = name.split("_")
    if len(parts) < 2:
        raise ImportErrorBadInput(f"{name}: not an AIST++ sequence name")
    return parts[-2]


def _read_list(path: Path) -> list[str]:
    try:
        return [ln.strip() for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    except (OSError, UnicodeDecodeError) as e:
        raise ImportErrorBadInput(f"{path}: unreadable split file ({e})") from e


def _aist_splits(src: Path) -> tuple[dict[str, str], set[str], dict[str, str], list[str]]:
    dirs = [src / "splits", src]
    found: dict[str, str] = {}
    split_of: dict[str, str] = {}
    warnings: list[str] = []
    for split in ("train", "val", "test"):
        fname = f"crossmodal_{split}.txt"
        path = next((d / fname for d in dirs if (d / fname).is_file()), None)
        if path is None:
            raise FileNotFoundError(f"AIST++ split file {fname} not found (looked in {dirs[0]} and {dirs[1]})")
        found[split] = str(path)
        for n in _read_list(path):
            split_of[n] = split
    ign = next((d / "ignore_list.txt" for d in dirs if (d / "ignore_list.txt").is_file()), None)
    ignore: set[str] = set()
    if ign is None:
        warnings.append(f"ignore_list.txt not found in {dirs[0]} or {dirs[1]}: nothing ignored")
    else:
        found["ignore"] = str(ign)
        ignore = set(_read_list(ign))
    return split_of, ignore, found, warnings


def _find_audio(dirs: list[Path], stem: str) -> Path | None:
    for d in dirs:
        for ext in AUDIO_EXTS:
            if (d / f"{stem}{ext}").is_file():
                return d / f"{stem}{ext}"
    return None


def load_aist_sequence(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """One AIST++ ``motions/<seq>.pkl`` to (rotations (T, 22, 3, 3), root (T, 3)) at 30 fps."""
    data = restricted_load(path)
    if not isinstance(data, dict):
        raise ImportErrorBadInput(f"{path}: holds a {type(data).__name__}, expected a dict")
    for k in ("smpl_poses", "smpl_trans", "smpl_scaling"):
        if k not in data:
            raise ImportErrorBadInput(f"{path}: missing key '{k}'")
    poses = np.asarray(data["smpl_poses"], dtype=np.float64)
    trans = np.asarray(data["smpl_trans"], dtype=np.float64)
    scaling = np.asarray(data["smpl_scaling"], dtype=np.float64).reshape(-1)
    if poses.ndim != 2 or poses.shape[1] != 72 or poses.shape[0] < 2:
        raise ImportErrorBadInput(f"{path}: 'smpl_poses' has shape {poses.shape}, expected (N, 72) with N >= 2")
    if trans.shape != (poses.shape[0], 3):
        raise ImportErrorBadInput(f"{path}: 'smpl_trans' has shape {trans.shape}, expected ({poses.shape[0]}, 3)")
    if scaling.shape != (1,) or not np.isfinite(scaling[0]) or scaling[0] <= 0:
        raise ImportErrorBadInput(f"{path}: 'smpl_scaling' must be one positive number, got {scaling.tolist()}")
    _finite(poses, "smpl_poses", path)
    _finite(trans, "smpl_trans", path)
    poses, trans = poses[::2], trans[::2]  # 60 -> 30 fps
    rot = axis_angle_to_matrix(poses[:, : 3 * NUM_JOINTS].reshape(-1, NUM_JOINTS, 3))
    return rot, trans / scaling[0]


def import_aist(src: str | Path, out: str | Path) -> dict[str, Any]:
    """Convert AIST++ at ``src`` into a corpus at ``out``; returns the report (module doc)."""
    src, out = Path(src), Path(out)
    motions = src / "motions"
    if not motions.is_dir():
        raise FileNotFoundError(f"{motions}: no such folder (AIST++ keeps motions/<seq>.pkl there)")
    split_of, ignore, split_files, warnings = _aist_splits(src)
    music_dirs = [src / "music", src / "wav", src / "audio", src / "music_wav"]
    all_names = sorted(p.stem for p in motions.glob("*.pkl"))
    names = [n for n in all_names if n not in ignore and n in split_of]
    report: dict[str, Any] = {
        "source": "aist", "src": str(src), "out": str(out), "failed": [], "warnings": warnings,
        "split_files": split_files,
        "skipped": {"ignored": sorted(n for n in all_names if n in ignore),
                    "unlisted": sorted(n for n in all_names if n not in ignore and n not in split_of)},
        "missing_motions": sorted(n for n in split_of if n not in ignore and not (motions / f"{n}.pkl").exists()),
        "missing_audio": [],
    }

    def convert(name: str) -> dict:
        path = motions / f"{name}.pkl"
        rot, root = load_aist_sequence(path)
        mid = aist_music_id(name)
        audio = _find_audio(music_dirs, mid)
        if audio is None:
            report["missing_audio"].append(name)
        genre = AIST_GENRES.get(name.split("_")[0], name.split("_")[0])
        meta = {"source": "aist", "sequence": name, "music_id": mid, "original_fps": AIST_FPS,
                "split": split_of[name], "offsets": "REST_OFFSETS"}
        npz, m = _write_clip(out, name, rot, root, 30, audio, meta)
        return {"id": name, "motion": _rel(npz, out), "audio": _rel(audio, out) if audio else None,
                "split": split_of[name], "style": genre, "seconds": round(len(m) / FPS, 4),
                "licence": AIST_LICENCE, "music_id": mid, "frames": len(m)}

    clips = _convert_all(names, convert, report)
    return _finish(out, "aist", clips, report)


# --------------------------------------------------------------------------- FineDance


def finedance_val_ids(train_ids: list[str]) -> list[str]:
    """The deterministic val subset of FineDance's train ids: every 20th, from the 10th (sorted)."""
    ids = sorted(train_ids)
    return ids[9::20] if len(ids) >= 10 else ([] if len(ids) < 2 else [ids[-1]])


def load_finedance_sequence(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """One FineDance ``motion/NNN.npy`` to (rotations (T, 22, 3, 3), root (T, 3)) at 30 fps."""
    try:
        a = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 - truncated, not npy, object arrays
        raise ImportErrorBadInput(f"{path}: not a readable .npy ({type(e).__name__}: {e})") from e
    if a.ndim != 2 or a.shape[1] != FINEDANCE_DIM or a.shape[0] < 2:
        raise ImportErrorBadInput(f"{path}: has shape {a.shape}, expected (T, {FINEDANCE_DIM}) with T >= 2")
    a = a.astype(np.float64)
    _finite(a, "motion", path)
    root = a[:, :3]
    rot = sixd_to_matrix(a[:, 3 : 3 + 6 * NUM_JOINTS].reshape(-1, NUM_JOINTS, 6))
    return rot, root


def import_finedance(src: str | Path, out: str | Path) -> dict[str, Any]:
    """Convert FineDance at ``src`` into a corpus at ``out``; returns the report (module doc)."""
    src, out = Path(src), Path(out)
    motions = src / "motion"
    if not motions.is_dir():
        raise FileNotFoundError(f"{motions}: no such folder (FineDance keeps motion/NNN.npy there)")
    all_ids = sorted(p.stem for p in motions.glob("*.npy"))
    ids = [i for i in all_ids if i not in FINEDANCE_IGNORE]
    train = [i for i in ids if i not in FINEDANCE_TEST]
    val = set(finedance_val_ids(train))
    split_of = {i: ("test" if i in FINEDANCE_TEST else "val" if i in val else "train") for i in ids}
    report: dict[str, Any] = {
        "source": "finedance", "src": str(src), "out": str(out), "failed": [], "warnings": [],
        "skipped": {"ignored": [i for i in all_ids if i in FINEDANCE_IGNORE]},
        "val_ids": sorted(val), "missing_audio": [],
    }
    music_dirs = [src / "music_wav", src / "music"]

    def convert(cid: str) -> dict:
        rot, root = load_finedance_sequence(motions / f"{cid}.npy")
        audio = _find_audio(music_dirs, cid)
        if audio is None:
            report["missing_audio"].append(cid)
        meta = {"source": "finedance", "sequence": cid, "original_fps": 30, "split": split_of[cid],
                "offsets": "REST_OFFSETS", "sixd": "pytorch3d rows"}
        npz, m = _write_clip(out, cid, rot, root, 30, audio, meta)
        up = float(np.mean(m.joints[:, 15, 1] - m.joints[:, 0, 1]))
        if up < 0.2:
            report["warnings"].append(f"{cid}: the head is on average {up:.2f} m above the pelvis; is this clip y up?")
        return {"id": cid, "motion": _rel(npz, out), "audio": _rel(audio, out) if audio else None,
                "split": split_of[cid], "style": "unknown", "seconds": round(len(m) / FPS, 4),
                "licence": FINEDANCE_LICENCE, "frames": len(m)}

    clips = _convert_all(ids, convert, report)
    return _finish(out, "finedance", clips, report)
