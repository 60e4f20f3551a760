"""Real human dance already on the G1: import G1 Moves (CC BY 4.0) for the robot and the body.

G1 Moves (M. Chaiet, 2026, github.com/experientialtech/g1-moves) is human dance captured
markerless at 60 fps and retargeted to the Unitree G1 by its authors. Each CSV row (no header,
36 columns) is the G1's root position x y z (metres, MuJoCo's z-up world), its root quaternion
x y z w, then the 29 joint angles (radians) in ``robot.model.JOINT_NAMES`` order. The data is
read from a folder the user gives; nothing of it is kept in this repository.

``import_g1moves(src, out)`` finds every ``*.csv`` under ``src`` (for G1 Moves:
``dance/<clip>/retarget/<clip>.csv``), checks each (``read_g1moves_csv``: 36 columns, at least
``MIN_SECONDS``, finite, unit quaternions, joints within the model's limits; ``check_feet``:
feet on the floor), puts the support foot back on the floor where the captures' floor drifts
(``reground``), and writes, per clip that passes:

- ``robot/<id>.npz``: the robot reference at 50 Hz (``robot.reference``: the project's qpos
  format, the keys ``discoforcing robot --out`` writes), so ``discoforcing robot --reference``
  plays it with no retargeting;
- ``motion/<id>.npz``: the same dance on the SMPL body (``robot.smpl_fit.fit_smpl`` on every
  other capture frame; ``core.motion.io`` schema at ``core.timebase.FPS``, ``audio`` absent:
  the captures have no music), canonicalized like the other importers' clips;
- ``index.json`` in the corpus format, with clip ids from the file names and deterministic
  ``train`` / ``test`` halves (``split_of``), ``failed`` naming every file that did not import
  and why, and the fit figures of ``fit_report``.

``fit_report`` gives the fit error per joint (mean and worst distance between the fitted
body's joints and their targets over all frames).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from core.motion.canonical import canonicalize, facing_angle
from core.motion.fk import forward_kinematics
from core.motion.io import Motion, save_motion
from core.motion.skeleton import JOINT_NAMES as SMPL_NAMES
from core.motion.skeleton import REST_OFFSETS, rest_offsets
from core.timebase import FPS
from robot.model import JOINT_NAMES, NQ, load_g1
from robot.reference import REF_FPS, save_reference
from robot.resample import resample_offline
from robot.smpl_fit import RIGID_ON_G1, G1Kinematics, fit_errors, fit_smpl, g1_kinematics

SOURCE_FPS = 60
MIN_SECONDS = 2.0
LIMIT_TOL_RAD = 1e-3  # the captures sit on the model's limits to rounding
QUAT_TOL = 1e-3
FLOOR_TOL_M = 0.03  # the clip's lowest sole point must be within this of the floor
PENETRATION_TOL_M = 0.03  # and no frame's sole deeper than this below it
REGROUND_BAND_M = 0.06  # a G1 whose lowest sole is this close to the floor is standing
REGROUND_SMOOTH_S = 0.2
LICENCE = ("CC BY 4.0: G1 Moves: Motion Capture Dataset for the Unitree G1 Humanoid Robot, M. Chaiet, 2026, "
           "github.com/experientialtech/g1-moves")
PERFORMERS = {"J": "Jasmine Coro", "B": "Mitch Chaiet", "M": "Mike Gassaway"}


class G1MovesError(ValueError):
    """One capture file that cannot be imported; the message names the file and the problem."""


# --------------------------------------------------------------------------- reading, checks


def read_g1moves_csv(path: str | Path, g1=None) -> np.ndarray:
    """One G1 Moves CSV as qpos (N, 36) at 60 fps (quaternion reordered to w x y z), after the
    checks of the module doc; ``G1MovesError`` naming the file and the first problem."""
    path = Path(path)
    try:
        a = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    except (ValueError, OSError) as e:
        raise G1MovesError(f"{path}: not a numeric CSV ({e})") from e
    if a.ndim != 2 or a.shape[1] != NQ:
        raise G1MovesError(f"{path}: has {a.shape[1] if a.ndim == 2 else '?'} columns, expected {NQ} "
                           "(root x y z, quaternion x y z w, 29 joint angles)")
    if a.shape[0] < MIN_SECONDS * SOURCE_FPS:
        raise G1MovesError(f"{path}: {a.shape[0]} rows ({a.shape[0] / SOURCE_FPS:.2f} s at 60 fps); "
                           f"need at least {MIN_SECONDS:g} s")
    bad = ~np.isfinite(a)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise G1MovesError(f"{path}: NaN or inf at row {r + 1}, column {c + 1}")
    qn = np.linalg.norm(a[:, 3:7], axis=1)
    if np.any(np.abs(qn - 1.0) > QUAT_TOL):
        r = int(np.argmax(np.abs(qn - 1.0)))
        raise G1MovesError(f"{path}: root quaternion at row {r + 1} has norm {qn[r]:.4f}, expected 1")
    g1 = g1 or load_g1(harness=False)
    joints = a[:, 7:]
    below = g1.lower - LIMIT_TOL_RAD - joints
    above = joints - g1.upper - LIMIT_TOL_RAD
    excess = np.maximum(below, above)
    if np.any(excess > 0):
        r, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        raise G1MovesError(f"{path}: {JOINT_NAMES[j]} = {joints[r, j]:.4f} rad at row {r + 1} is outside its limits "
                           f"[{g1.lower[j]:.4f}, {g1.upper[j]:.4f}]")
    q = np.empty_like(a)
    q[:, :3] = a[:, :3]
    q[:, 3] = a[:, 6]
    q[:, 4:7] = a[:, 3:6]
    q[:, 3:7] /= qn[:, None]
    q[:, 7:] = np.clip(joints, g1.lower, g1.upper)
    return q


def reground(qpos: np.ndarray, fps: int = SOURCE_FPS) -> tuple[np.ndarray, dict[str, float]]:
    """Put the support foot on the floor in every frame where the G1 stands.

    The captures were grounded once per clip (their lowest foot point over the whole take on
    z = 0), and in some takes the floor drifts: the standing foot hovers 2-4 cm above it for
    long stretches, which in physics hangs the robot in its harness. Where the lowest sole
    point is within ``REGROUND_BAND_M`` of the floor, the root height is shifted so that it is
    on it; elsewhere (a hop, a jump) the shift is interpolated between the neighbouring
    standing frames, and the shift is smoothed over ``REGROUND_SMOOTH_S``, so jumps keep their
    height above the floor. Returns the qpos and the shift's figures (m)."""
    from scipy.ndimage import uniform_filter1d

    kin = g1_kinematics(qpos)
    low = np.minimum(kin.sole_points("left")[..., 2].min(axis=1), kin.sole_points("right")[..., 2].min(axis=1))
    stand = low < REGROUND_BAND_M
    t = np.arange(len(qpos))
    shift = np.interp(t, t[stand], low[stand]) if stand.any() else np.zeros(len(qpos))
    shift = uniform_filter1d(shift, max(1, int(round(REGROUND_SMOOTH_S * fps))), mode="nearest")
    out = qpos.copy()
    out[:, 2] -= shift
    return out, {"shift_mean_m": float(np.mean(shift)), "shift_max_abs_m": float(np.max(np.abs(shift))),
                 "standing_share": float(np.mean(stand))}


def check_feet(path: Path, kin: G1Kinematics) -> dict[str, float]:
    """Feet on the floor: the lowest sole point of the clip within ``FLOOR_TOL_M`` of z = 0 and
    no frame deeper than ``PENETRATION_TOL_M``. Returns the floor figures; raises otherwise."""
    soles = np.concatenate([kin.sole_points("left")[..., 2], kin.sole_points("right")[..., 2]], axis=1)
    low = soles.min(axis=1)  # (T,) lowest sole point per frame
    lowest = float(low.min())
    if lowest < -PENETRATION_TOL_M:
        r = int(np.argmin(low))
        raise G1MovesError(f"{path}: a foot is {-lowest * 100:.1f} cm below the floor at frame {r} (60 fps)")
    if lowest > FLOOR_TOL_M:
        raise G1MovesError(f"{path}: the feet never come within {FLOOR_TOL_M * 100:.0f} cm of the floor "
                           f"(lowest sole point {lowest * 100:.1f} cm): is the root height right?")
    return {"lowest_sole_m": lowest, "median_support_height_m": float(np.median(low)),
            "airborne_share": float(np.mean(low > 0.05))}


# --------------------------------------------------------------------------- the importer


def clip_id(path: Path) -> str:
    """A take's clip id: its file name without ``.csv``."""
    return path.stem


def _rel(target: Path, start: Path) -> str:
    return os.path.relpath(Path(target).resolve(), Path(start).resolve())


def split_of(names: list[str]) -> dict[str, str]:
    """Deterministic halves: sorted names alternate train, test (the test half is held out)."""
    return {n: ("train" if i % 2 == 0 else "test") for i, n in enumerate(sorted(names))}


def import_g1moves(src: str | Path, out: str | Path, height: float | None = None,
                   max_clips: int | None = None) -> dict[str, Any]:
    """Import every CSV under ``src`` into ``out`` (module doc); returns the report."""
    src, out = Path(src), Path(out)
    if not src.is_dir():
        raise FileNotFoundError(f"{src}: no such folder (G1 Moves keeps dance/<clip>/retarget/<clip>.csv there)")
    files = sorted(src.rglob("*.csv"), key=lambda p: p.stem)
    if not files:
        raise FileNotFoundError(f"{src}: no .csv capture files under it")
    if max_clips is not None:
        files = files[:max_clips]
    names = [clip_id(p) for p in files]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{src}: clip names {dup} occur more than once")
    splits = split_of(names)
    off = REST_OFFSETS.astype(np.float64) if height is None else rest_offsets(height).astype(np.float64)
    g1 = load_g1(harness=False)
    report: dict[str, Any] = {"source": "g1moves", "src": str(src), "out": str(out), "failed": [], "warnings": []}
    clips, errs, dists = [], [], []
    t0 = time.perf_counter()
    for path in files:
        cid = clip_id(path)
        try:
            q60 = read_g1moves_csv(path, g1)
            floor = check_feet(path, g1_kinematics(q60[::6]))  # every 10th of a second suffices
            q60, floor["reground"] = reground(q60)
            q50 = resample_offline(q60, SOURCE_FPS, REF_FPS)
            q30 = q60[::SOURCE_FPS // FPS]  # every other capture frame
            fit = fit_smpl(q30, FPS, off)
        except (G1MovesError, ValueError, OSError) as e:
            report["failed"].append({"name": path.name, "error": str(e)})
            continue
        rot, root, joints = canonicalize(fit.rotations, fit.root, off)
        yaw = float(facing_angle(forward_kinematics(fit.rotations[:1], fit.root[:1], off))[0])
        err = fit_errors(fit)
        errs.append(np.linalg.norm(fit.joints - fit.targets, axis=-1))
        dists.append(fit.landmark_dist)
        meta = {"source": "g1moves", "sequence": cid, "file": _rel(path, src), "original_fps": SOURCE_FPS,
                "split": splits[cid], "licence": LICENCE, "performer": PERFORMERS.get(cid.split("_")[0], "unknown"),
                "offsets": "REST_OFFSETS" if height is None else f"rest_offsets({height})",
                "g1_travel_scale": fit.scale, "floor": floor, "canonical_yaw_rad": yaw,
                "fit_error_m": {n: round(v["mean_m"], 5) for n, v in err.items()},
                "rigid_on_g1": list(RIGID_ON_G1)}
        npz = out / "motion" / f"{cid}.npz"
        m = Motion(rotations=rot, root=root, offsets=off, joints=joints, fps=FPS, meta=meta)
        save_motion(npz, m, {"contact": fit.contact.astype(np.int8)})
        ref = out / "robot" / f"{cid}.npz"
        save_reference(ref, q50, {"source": "g1moves", "sequence": cid, "licence": LICENCE, "original_fps": SOURCE_FPS,
                                  "mode": "reference", "motion": _rel(npz, ref.parent)})
        clips.append({"id": cid, "motion": _rel(npz, out), "audio": None, "robot": _rel(ref, out),
                      "split": splits[cid], "style": "human", "seconds": round(len(m) / FPS, 4),
                      "frames": len(m), "robot_frames": int(len(q50)), "licence": LICENCE,
                      "performer": meta["performer"]})
    out.mkdir(parents=True, exist_ok=True)
    fr = fit_report(np.concatenate(errs, axis=0), np.concatenate(dists, axis=0)) if errs else {}
    index = {"version": 1, "fps": FPS, "sr": 22050, "source": "g1moves", "licence": LICENCE,
             "clips": clips, "failed": report["failed"], "fit_error": fr}
    (out / "index.json").write_text(json.dumps(index, indent=1) + "\n")
    report.update(clips=len(clips), seconds=round(float(sum(c["seconds"] for c in clips)), 3),
                  splits={s: sum(c["split"] == s for c in clips) for s in ("train", "val", "test")},
                  index=str(out / "index.json"), fit_error=fr, elapsed_s=round(time.perf_counter() - t0, 1))
    return report


def fit_report(err: np.ndarray, landmark_dist: np.ndarray | None = None) -> dict[str, Any]:
    """Per joint mean / worst fit error (cm) over all frames ``err`` (T, 22) in metres; with
    ``landmark_dist`` (T, 22), also the mean pelvis-relative distance of each joint from its G1
    landmark scaled by the travel scale (the two bodies' proportions differ: not a fit error)."""
    per = {}
    for j, n in enumerate(SMPL_NAMES):
        per[n] = {"mean": round(100 * float(err[:, j].mean()), 3), "max": round(100 * float(err[:, j].max()), 3)}
        if landmark_dist is not None and np.all(np.isfinite(landmark_dist[:, j])):
            per[n]["g1_landmark_mean"] = round(100 * float(landmark_dist[:, j].mean()), 2)
    return {"per_joint_cm": per,
            "mean_cm": round(100 * float(err.mean()), 3), "max_cm": round(100 * float(err.max()), 3),
            "frames": int(err.shape[0])}
