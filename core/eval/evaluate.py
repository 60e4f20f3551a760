"""``evaluate_dirs``: the numbers ``discoforcing eval`` prints, from folders of motion clips.

Clips: ``*.npz`` motion files (``core.motion.io.load_motion`` → ``joints``, 22 joints) or ``*.npy``
joint positions ``(T, J, 3)``, J = 22 or 24, y up, metres, 30 fps. A folder is read flat, in
sorted order; a stem present both as ``.npz`` and ``.npy`` is an error.

Music beats for BAS, per PRED clip stem: from ``music_dir`` — ``<stem>.npy`` (beat frame indices at
30 fps) or an audio file ``<stem>.{wav,flac,ogg,mp3}`` (librosa beat tracking at 30 fps, see
``music_beats_from_audio``); without ``music_dir``, the ``.npz``'s own ``beats``.

Policies (never a silent NaN; a problem either raises or is named in ``warnings``):

- an empty folder, an unreadable clip, a ``.npy`` of the wrong shape, a clip with NaN/inf or with
  fewer than 3 frames: ``ValueError`` / ``FileNotFoundError`` naming the file;
- clips of different lengths: allowed (features are per clip, as in Bailando), reported in
  ``warnings`` for pred and for GT;
- fewer than two clips on a side: the FID and diversity values that need them are ``None``, with
  a warning (FID needs ≥2 on both sides; ``div_k``/``div_g`` ≥2 pred; ``div_*_gt`` ≥2 GT);
- a clip without music beats, or with no motion beat (no strict minimum of its speed curve),
  or whose beats all fall outside it: left out of BAS, named in ``warnings``; ``bas`` is ``None``
  when no clip is left;
- FSR (Lodge): per foot, the mean over clips of the clip ratio, then the mean of the two feet;
  a foot without any contact frame in a clip is left out of that foot's mean (warning); ``None``
  if a foot never touches the ground in any clip;
- PFC (EDGE): mean over pred clips ×10000; a clip whose root never accelerates scores 0 (warning).

``n_pred_frames`` / ``n_gt_frames`` are total frames over the clips as read (before the protocol's
cut to 1200 / 1024 frames for the features). BAS, FSR and PFC use the whole clips (as the
reference scripts do) and the pred clips only.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from core.eval import metrics as M
from core.eval.features import kinetic_features

AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".mp3")
MOTION_SUFFIXES = (".npz", ".npy")


def load_joints(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """``(joints (T, J, 3) float64, beats or None)`` of one clip file; ValueError when bad."""
    path = Path(path)
    if path.suffix == ".npz":
        from core.motion.io import load_motion

        m = load_motion(path)
        joints = np.asarray(m.joints, dtype=np.float64)
        beats = None if m.beats is None else np.asarray(m.beats).reshape(-1).astype(np.int64)
    elif path.suffix == ".npy":
        try:
            joints = np.load(path, allow_pickle=False)
        except Exception as e:
            raise ValueError(f"{path}: not a readable .npy ({e})") from e
        if joints.ndim != 3 or joints.shape[2] != 3 or joints.shape[1] not in (22, 24):
            raise ValueError(f"{path}: joint positions must have shape (T, 22|24, 3), got {joints.shape}")
        if not np.issubdtype(joints.dtype, np.number):
            raise ValueError(f"{path}: joint positions must be numeric, got dtype {joints.dtype}")
        joints = joints.astype(np.float64)
        beats = None
    else:
        raise ValueError(f"{path}: expected a .npz motion file or a .npy of joint positions")
    if joints.shape[0] < 3:
        raise ValueError(f"{path}: a clip needs at least 3 frames, got {joints.shape[0]}")
    if not np.all(np.isfinite(joints)):
        raise ValueError(f"{path}: joint positions contain NaN or inf")
    return joints, beats


def in_place(joints: np.ndarray) -> np.ndarray:
    """``joints`` (T, J, 3) with the root's horizontal (x, z) travel since frame 0 taken out of
    every joint: the dance danced on the spot (height and body pose untouched)."""
    j = np.array(joints, dtype=np.float64)
    j[..., [0, 2]] -= j[:, :1, [0, 2]] - j[:1, :1, [0, 2]]
    return j


def _flat_in_gt(gt: np.ndarray, pred: np.ndarray) -> list[int]:
    """Feature columns constant over the GT clips but not over pred (their z-scores explode)."""
    flat = np.where(gt.std(axis=0) == 0)[0]
    return [int(i) for i in flat if np.any(pred[:, i] != gt[0, i])]


def list_clips(folder: str | Path, what: str) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{what} folder {folder} does not exist")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix in MOTION_SUFFIXES)
    if not files:
        raise ValueError(f"{what} folder {folder} holds no .npz or .npy clips")
    stems = [p.stem for p in files]
    dup = sorted({s for s in stems if stems.count(s) > 1})
    if dup:
        raise ValueError(f"{what} folder {folder}: clips {dup} exist both as .npz and .npy; keep one")
    return files


def music_beats_from_audio(path: str | Path, fps: int = 30, edge_tempo_quirk: bool = True) -> np.ndarray:
    """Music beat frame indices at ``fps`` by librosa, as EDGE / Lodge ``get_music_beat_fromwav``:
    audio at sr = fps·512 (15360 Hz for 30 fps), hop 512, onset strength envelope, then
    ``beat_track(onset_envelope, start_bpm, tightness=100)``.

    QUIRK (``edge_tempo_quirk``): the reference estimates ``start_bpm`` with
    ``librosa.beat.tempo(y=data)`` without passing sr, i.e. as if the 15360 Hz audio were at
    22050 Hz, which inflates the prior tempo by 22050/15360; kept by default.
    """
    import librosa

    hop = 512
    sr = fps * hop
    y, _ = librosa.load(str(path), sr=sr, mono=True)
    if y.size == 0:
        raise ValueError(f"{path}: empty audio")
    env = librosa.onset.onset_strength(y=y, sr=sr, hop_length=hop)
    tempo_fn = getattr(librosa.feature, "tempo", None) or librosa.beat.tempo
    start_bpm = float(np.atleast_1d(tempo_fn(y=y, sr=22050 if edge_tempo_quirk else sr))[0])
    _, beats = librosa.beat.beat_track(onset_envelope=env, sr=sr, hop_length=hop, start_bpm=start_bpm, tightness=100)
    return np.asarray(beats, dtype=np.int64).reshape(-1)


def _music_beats_for(stem: str, music_dir: Path) -> np.ndarray | None:
    npy = music_dir / f"{stem}.npy"
    if npy.is_file():
        b = np.load(npy, allow_pickle=False)
        if b.ndim != 1 or not np.issubdtype(b.dtype, np.number):
            raise ValueError(f"{npy}: music beats must be a 1-D array of frame indices, got shape {b.shape}, dtype {b.dtype}")
        if not np.all(np.isfinite(b)):
            raise ValueError(f"{npy}: music beats contain NaN or inf")
        return np.asarray(np.round(b), dtype=np.int64)
    for suf in AUDIO_SUFFIXES:
        f = music_dir / f"{stem}{suf}"
        if f.is_file():
            return music_beats_from_audio(f)
    return None


def _length_warning(what: str, lengths: list[int]) -> str | None:
    if len(set(lengths)) <= 1:
        return None
    return (f"{what} clips have different lengths ({min(lengths)}..{max(lengths)} frames); features are "
            f"per clip (Bailando), so this is allowed, but clips of unequal duration are compared")


def evaluate_dirs(pred_dir: str | Path, gt_dir: str | Path, music_dir: str | Path | None = None,
                  protocol: str = "bailando", flat_columns: str = "drop") -> dict[str, Any]:
    """All metrics for the clips in ``pred_dir`` against those in ``gt_dir`` (see module doc).

    Keys: ``fid_k``, ``fid_g``, ``div_k``, ``div_g``, ``div_k_gt``, ``div_g_gt``, ``bas``, ``fsr``,
    ``pfc`` (float or None), ``bas_chance`` (each clip's motion against the next clip's beats) and
    ``bas_gain`` (``bas`` minus it), ``hit_depth`` / ``hit_depth_gt`` and ``beat_speed_profile`` /
    ``beat_speed_profile_gt`` (``metrics.beat_speed_profile``: the speed folded on the beat, and
    its min over max; what BAS's motion beats are made of), ``stop_depth`` / ``stop_on_beat`` /
    ``stop_offset_sd`` and their ``_gt`` (``metrics.stop_timing_summary``: the same curve per beat
    interval, how deep its minimum and how far from the beat), ``fid_k_in_place`` (FID_k with
    every clip's horizontal root travel removed, pred and GT alike: the reference's kinetic
    features weigh a joint's distance from the start through their acceleration bracket quirk,
    so a root that slides a metre dominates FID_k; this says what the body's kinetics alone
    score), ``n_pred_clips``, ``n_gt_clips``, ``n_pred_frames``, ``n_gt_frames``,
    ``dropped_columns`` and ``warnings`` (list of str). ``flat_columns``: "drop" (default) leaves
    feature columns that are constant over GT but not over pred out of FID and diversity;
    "keep" is the reference's behaviour (their z-scores divide by 1e-10).
    """
    if flat_columns not in ("drop", "keep"):
        raise ValueError(f"flat_columns must be 'drop' or 'keep', got {flat_columns!r}")
    proto = M.get_protocol(protocol)
    pred_files = list_clips(pred_dir, "pred")
    gt_files = list_clips(gt_dir, "gt")
    music = None
    if music_dir is not None:
        music = Path(music_dir)
        if not music.is_dir():
            raise FileNotFoundError(f"music folder {music} does not exist")
    warns: list[str] = []

    pred = [load_joints(f) for f in pred_files]
    gt = [load_joints(f) for f in gt_files]
    pred_j = [j for j, _ in pred]
    gt_j = [j for j, _ in gt]
    for what, js in (("pred", pred_j), ("gt", gt_j)):
        w = _length_warning(what, [len(j) for j in js])
        if w:
            warns.append(w)

    # --- kinetic / geometric features, FID, diversity
    nj = M.common_joint_count(pred_j + gt_j, proto)
    if proto.joints is None and nj == 22 and any(j.shape[1] == 24 for j in pred_j + gt_j):
        warns.append("some clips have 22 joints and some 24: all were evaluated on the first 22 (66-D kinetic features)")
    feats_p = [M.clip_features(j, proto, nj) for j in pred_j]
    feats_g = [M.clip_features(j, proto, nj) for j in gt_j]
    pk = np.stack([k for k, _ in feats_p]); pm = np.stack([m for _, m in feats_p])
    gk = np.stack([k for k, _ in feats_g]); gm = np.stack([m for _, m in feats_g])
    # GT columns with zero spread (a geometric test no GT clip ever triggers, common with a
    # dozen clips) make pred z-scores (x - mean) / 1e-10 explode and FID reach 1e16. The
    # reference keeps them ("keep"); by default they are left out of FID and diversity and
    # named in the warnings and in ``dropped_columns``.
    dropped: dict[str, list[int]] = {}
    for name, g, p_ in (("kinetic", gk, pk), ("geometric", gm, pm)):
        bad = _flat_in_gt(g, p_)
        if bad:
            dropped[name] = bad
            warns.append(f"{name} feature columns {bad} are constant over GT but not over pred: "
                         + ("left out of fid/div" if flat_columns == "drop" else
                            "their z-scores (divided by 1e-10, as the reference) dominate fid/div"))
    if flat_columns == "drop":
        keep_k = np.setdiff1d(np.arange(gk.shape[1]), dropped.get("kinetic", []))
        keep_m = np.setdiff1d(np.arange(gm.shape[1]), dropped.get("geometric", []))
        gk, pk, gm, pm = gk[:, keep_k], pk[:, keep_k], gm[:, keep_m], pm[:, keep_m]
    gk_n, pk_n = M.normalize_by_gt(gk, pk)
    gm_n, pm_n = M.normalize_by_gt(gm, pm)
    out: dict[str, Any] = {k: None for k in ("fid_k", "fid_g", "div_k", "div_g", "div_k_gt", "div_g_gt")}
    if len(pred_j) >= 2 and len(gt_j) >= 2:
        out["fid_k"] = M.frechet_distance(pk_n, gk_n)
        out["fid_g"] = M.frechet_distance(pm_n, gm_n)
    else:
        warns.append(f"FID needs at least two clips on each side (pred {len(pred_j)}, gt {len(gt_j)}): fid_k, fid_g are null")
    if len(pred_j) >= 2:
        out["div_k"] = M.average_pairwise_distance(pk_n)
        out["div_g"] = M.average_pairwise_distance(pm_n)
    else:
        warns.append(f"diversity needs at least two pred clips (got {len(pred_j)}): div_k, div_g are null")
    if len(gt_j) >= 2:
        out["div_k_gt"] = M.average_pairwise_distance(gk_n)
        out["div_g_gt"] = M.average_pairwise_distance(gm_n)
    else:
        warns.append(f"diversity needs at least two gt clips (got {len(gt_j)}): div_k_gt, div_g_gt are null")
    out["dropped_columns"] = dropped if flat_columns == "drop" else {}
    out["fid_k_in_place"] = None
    if out["fid_k"] is not None:
        ik = np.stack([kinetic_features(M.prepare_positions(in_place(j), proto, nj)) for j in pred_j])
        gik = np.stack([kinetic_features(M.prepare_positions(in_place(j), proto, nj)) for j in gt_j])
        if flat_columns == "drop":
            keep = np.setdiff1d(np.arange(gik.shape[1]), _flat_in_gt(gik, ik))
            gik, ik = gik[:, keep], ik[:, keep]
        gik_n, ik_n = M.normalize_by_gt(gik, ik)
        out["fid_k_in_place"] = M.frechet_distance(ik_n, gik_n)

    # --- BAS
    scores, scored = [], []
    for f, (joints, own_beats) in zip(pred_files, pred):
        if music is not None:
            beats = _music_beats_for(f.stem, music)
            if beats is None:
                warns.append(f"BAS: no music beats for {f.name} in {music} (<stem>.npy or audio); clip left out")
                continue
        else:
            beats = own_beats
            if beats is None:
                warns.append(f"BAS: {f.name} carries no 'beats' and no --music folder was given; clip left out")
                continue
        try:
            scores.append(M.clip_bas(joints, beats, proto))
            scored.append((joints, beats))
        except ValueError as e:
            warns.append(f"BAS: {f.name}: {e}; clip left out")
    out["bas"] = float(np.mean(scores)) if scores else None
    if not scores:
        warns.append("BAS: no clip could be scored: bas is null")
    # The chance level: each clip's motion against the next scored clip's beats. A dance that
    # moves on every frame scores well against any beats; the gain over this is what hears them.
    chance = []
    for i, (joints, _) in enumerate(scored if len(scored) > 1 else ()):
        try:
            chance.append(M.clip_bas(joints, scored[(i + 1) % len(scored)][1], proto))
        except ValueError:
            pass
    out["bas_chance"] = float(np.mean(chance)) if chance else None
    out["bas_gain"] = out["bas"] - out["bas_chance"] if chance else None
    # Why BAS is what it is: how deeply the speed dips on the beat, pred on the beats BAS used,
    # GT on the beats its clips carry.
    for suffix, clips in (("", scored), ("_gt", [(j, b) for j, b in gt if b is not None])):
        tot, n = np.zeros(10), 0
        for j, b in clips:
            t, c = M.beat_speed_profile(j, b)
            tot, n = tot + t, n + c
        out[f"beat_speed_profile{suffix}"] = [round(float(v), 4) for v in tot / n] if n else None
        out[f"hit_depth{suffix}"] = M.hit_depth(tot / n) if n else None
        # the same speed curve per interval: are the stops there, and are they on the beat?
        timing = [M.beat_stop_timing(j, b) for j, b in clips]
        summary = M.stop_timing_summary(np.concatenate([o for o, _ in timing]) if timing else np.zeros(0),
                                        np.concatenate([d for _, d in timing]) if timing else np.zeros(0))
        out.update({f"{k}{suffix}": v for k, v in summary.items()})

    # --- FSR (Lodge) and PFC (EDGE)
    left, right = [], []
    for f, joints in zip(pred_files, pred_j):
        lr, rr = M.foot_skating_ratio(joints)
        for side, r, acc in (("left", lr, left), ("right", rr, right)):
            if r is None:
                warns.append(f"FSR: the {side} foot of {f.name} never touches the ground; left out of the {side} mean")
            else:
                acc.append(r)
    out["fsr"] = float((np.mean(left) + np.mean(right)) / 2) if left and right else None
    if out["fsr"] is None:
        warns.append("FSR: a foot never touches the ground in any clip: fsr is null")
    pfcs = []
    for f, joints in zip(pred_files, pred_j):
        if not np.any(_root_accel_norm(joints) > 0):
            warns.append(f"PFC: the root of {f.name} never accelerates (0/0 in EDGE); scored 0")
        pfcs.append(M.physical_foot_contact(joints))
    out["pfc"] = float(np.mean(pfcs) * M.PFC_SCALE)

    out.update(
        n_pred_clips=len(pred_j), n_gt_clips=len(gt_j),
        n_pred_frames=int(sum(len(j) for j in pred_j)), n_gt_frames=int(sum(len(j) for j in gt_j)),
        warnings=warns,
    )
    for k, v in out.items():  # the promise: no NaN leaves this function
        if isinstance(v, float) and not np.isfinite(v):
            raise RuntimeError(f"internal error: {k} is {v}")
    return out


def _root_accel_norm(joints: np.ndarray) -> np.ndarray:
    r = joints[:, 0]
    a = r[2:] - 2 * r[1:-1] + r[:-2]
    a[:, 1] = np.maximum(a[:, 1], 0.0)
    return np.linalg.norm(a, axis=-1)
