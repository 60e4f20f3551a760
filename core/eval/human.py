"""Distance to human dance: FID_k / FID_g / Div of any dance against real human dance.

The realism figures elsewhere (``core.eval.evaluate``) compare generated dance with the
corpus it learned from, i.e. with the project's own choreographer. Here the reference is real
human dance (the G1 Moves captures on the SMPL body, ``discoforcing data import-g1moves``),
and every set (the synthesized corpus, the model's dance, and a held-out half of the real
dance itself) is measured against it with the same features (AIST++ kinetic and geometric,
``core.eval.metrics``, Bailando protocol).

Clips of very different lengths (real takes of 10-120 s, corpus clips of 20-40 s) are cut into
non-overlapping windows of ``window_s`` seconds (a clip shorter than one window but longer
than half of one counts as one window), so that every feature vector averages the same span
of dance. The real dance is split by clip, never by window, so no take is on both sides.

- ``floor``: the held-out half of the real takes against the other half (the index's
  ``test`` and ``train`` splits of the import): how far real dance is from real dance with
  this many samples. A set no further than that is as human as these features can tell.
- Every other set is measured against the same reference half, and against all real takes.
- ``resampled``: the same figures over ``n_splits`` random halvings of the real takes (mean
  and standard deviation): how much of a difference is the choice of halves.

Features are z-scored with the reference's mean and spread; columns constant over the
reference are left out (as ``evaluate_dirs(flat_columns='drop')``). ``fid_k_in_place`` removes
every clip's horizontal root travel first (the kinetic features weigh travel heavily).

FID at a hundred windows is biased by the sample size, so every row also has KID_k / KID_g
(``core.eval.sample_stats.kid``, unbiased at any size) and a 90 % bootstrap interval over the
set's clips for FID_k and KID_k; and the movement figures of ``core.eval.movement`` (speed, foot
speed, pose spread, hand range) of every set, the real halves among them.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.data.index import corpus_clips
from core.eval import metrics as M
from core.eval.evaluate import in_place, list_clips, load_joints
from core.eval.features import kinetic_features
from core.eval.movement import movement_table
from core.eval.sample_stats import bootstrap, kid
from core.timebase import FPS

WINDOW_S = 10.0
N_JOINTS = 22


@dataclass(frozen=True)
class WindowSet:
    """Feature vectors of one set's windows, and which clip each came from."""

    name: str
    kinetic: np.ndarray  # (W, 66)
    geometric: np.ndarray  # (W, 32)
    kinetic_in_place: np.ndarray  # (W, 66)
    clip: np.ndarray  # (W,) index into clips
    clips: tuple[str, ...]
    clip_seconds: tuple[float, ...]

    @property
    def seconds(self) -> float:
        return float(sum(self.clip_seconds[i] for i in np.unique(self.clip)))

    def subset(self, keep_clips: np.ndarray, name: str) -> "WindowSet":
        m = np.isin(self.clip, keep_clips)
        return WindowSet(name, self.kinetic[m], self.geometric[m], self.kinetic_in_place[m], self.clip[m], self.clips,
                         self.clip_seconds)


def windows(joints: np.ndarray, window: int) -> list[np.ndarray]:
    """Non-overlapping windows of ``window`` frames (the tail shorter than half a window is dropped)."""
    T = len(joints)
    if T < window:
        return [joints] if T >= window // 2 and T >= 3 else []
    out = [joints[s:s + window] for s in range(0, T - window + 1, window)]
    rest = T - len(out) * window
    if rest >= window // 2:
        out.append(joints[T - window:])  # the last full window, overlapping the one before it
    return out


def set_files(folder: str | Path, split: str | None = None) -> list[Path]:
    """Motion files of a set: a corpus folder (``index.json``; ``split`` = a split name, a
    comma list, or None for all) or a flat folder of ``.npz`` / ``.npy`` clips."""
    folder = Path(folder)
    if (folder / "index.json").is_file():
        want = None if split is None else [s.strip() for s in split.split(",")]
        return [c.motion for c in corpus_clips(folder, want, require_audio=False)]
    if split is not None:
        raise ValueError(f"{folder}: a split was asked for but the folder has no index.json")
    return list_clips(folder, "set")


def featurize(name: str, files: list[Path], window_s: float = WINDOW_S) -> tuple[WindowSet, list[str]]:
    """Cut every clip into windows and compute their features; returns the set and warnings."""
    proto = M.get_protocol("bailando")
    win = int(round(window_s * FPS))
    K, G, KI, C, names, warns, secs = [], [], [], [], [], [], []
    for f in files:
        joints, _ = load_joints(f)
        joints = joints[:, :N_JOINTS]
        ws = windows(joints, win)
        if not ws:
            warns.append(f"{name}: {Path(f).name} ({len(joints) / FPS:.1f} s) is shorter than half a window; left out")
            continue
        ci = len(names)
        names.append(Path(f).stem)
        secs.append(len(joints) / FPS)
        for w in ws:
            k, g = M.clip_features(w, proto, N_JOINTS)
            K.append(k)
            G.append(g)
            KI.append(kinetic_features(M.prepare_positions(in_place(w), proto, N_JOINTS)))
            C.append(ci)
    if not K:
        raise ValueError(f"{name}: no clip is long enough for a {window_s:g} s window")
    return WindowSet(name, np.stack(K), np.stack(G), np.stack(KI), np.asarray(C), tuple(names), tuple(secs)), warns


def _fid(pred: np.ndarray, ref: np.ndarray) -> float | None:
    keep = np.where(ref.std(axis=0) > 0)[0]
    if len(pred) < 2 or len(ref) < 2:
        return None
    r, p = M.normalize_by_gt(ref[:, keep], pred[:, keep])
    return float(M.frechet_distance(p, r))


def _div(pred: np.ndarray, ref: np.ndarray) -> float | None:
    keep = np.where(ref.std(axis=0) > 0)[0]
    if len(pred) < 2:
        return None
    _, p = M.normalize_by_gt(ref[:, keep], pred[:, keep])
    return float(M.average_pairwise_distance(p))


def _kid(pred: np.ndarray, ref: np.ndarray) -> float | None:
    keep = np.where(ref.std(axis=0) > 0)[0]
    if len(pred) < 2 or len(ref) < 2:
        return None
    r, p = M.normalize_by_gt(ref[:, keep], pred[:, keep])
    return kid(p, r)


def distance(pred: WindowSet, ref: WindowSet) -> dict[str, Any]:
    """FID_k, FID_g, Div_k, Div_g (of ``pred``, in the reference's z-scores), FID_k in place, KID_k, KID_g."""
    return {"fid_k": _fid(pred.kinetic, ref.kinetic), "fid_g": _fid(pred.geometric, ref.geometric),
            "div_k": _div(pred.kinetic, ref.kinetic), "div_g": _div(pred.geometric, ref.geometric),
            "fid_k_in_place": _fid(pred.kinetic_in_place, ref.kinetic_in_place),
            "kid_k": _kid(pred.kinetic, ref.kinetic), "kid_g": _kid(pred.geometric, ref.geometric),
            "windows": int(len(pred.kinetic)), "clips": int(len(np.unique(pred.clip)))}


def intervals(pred: WindowSet, ref: WindowSet, n_boot: int = 200, seed: int = 0) -> dict[str, Any]:
    """90 % bootstrap intervals (over ``pred``'s clips) of FID_k and KID_k against ``ref``."""
    return {"fid_k": bootstrap(lambda f: _fid(f, ref.kinetic), pred.kinetic, pred.clip, n_boot, seed),
            "kid_k": bootstrap(lambda f: _kid(f, ref.kinetic), pred.kinetic, pred.clip, n_boot, seed)}


def _clip_split(real_dir: Path, real: WindowSet) -> tuple[np.ndarray, np.ndarray]:
    """Clip indices of the reference half (``train``) and the held-out half (``test``)."""
    split = {c.motion.stem: c.split for c in corpus_clips(real_dir, None, require_audio=False)}
    ref = np.array([i for i, n in enumerate(real.clips) if split.get(n) == "train"])
    held = np.array([i for i, n in enumerate(real.clips) if split.get(n) == "test"])
    if len(ref) < 2 or len(held) < 2:
        raise ValueError(f"{real_dir}: the real dance needs at least two 'train' and two 'test' clips for the "
                         f"split-half floor (has {len(ref)} and {len(held)})")
    return ref, held


def human_distance(real_dir: str | Path, sets: dict[str, tuple[str | Path, str | None]],
                   window_s: float = WINDOW_S, n_splits: int = 20, seed: int = 0,
                   reference: str = "train") -> dict[str, Any]:
    """The distance-to-human-dance table (module doc). ``sets``: name -> (folder, split or None).
    ``reference``: which half of the real takes the sets are measured against, ``train`` or
    ``test``; a set made from the train takes (the human-move corpus, a model trained on it) is
    measured against ``test``, the takes it never saw, and the other half is then the floor."""
    if reference not in ("train", "test"):
        raise ValueError(f"reference must be 'train' or 'test', got {reference!r}")
    real_dir = Path(real_dir)
    real, warns = featurize("real", set_files(real_dir), window_s)
    ref_c, held_c = _clip_split(real_dir, real)
    if reference == "test":
        ref_c, held_c = held_c, ref_c
    ref = real.subset(ref_c, "real (reference half)")
    held = real.subset(held_c, "real (held-out half)")
    feats = {}
    for name, (folder, split) in sets.items():
        ws, w = featurize(name, set_files(folder, split), window_s)
        feats[name] = ws
        warns += w
    rows = {"real (held-out half)": {**distance(held, ref), "vs_all_real": None, "seconds": round(held.seconds, 1),
                                     "interval": intervals(held, ref, seed=seed)}}
    for name, ws in feats.items():
        rows[name] = {**distance(ws, ref), "vs_all_real": distance(ws, real), "seconds": round(ws.seconds, 1),
                      "interval": intervals(ws, ref, seed=seed)}
    real_files = {c.motion.stem: c.motion for c in corpus_clips(real_dir, None, require_audio=False)}
    movement = movement_table({"real (reference half)": [real_files[real.clips[i]] for i in ref_c],
                               "real (held-out half)": [real_files[real.clips[i]] for i in held_c],
                               **{name: set_files(folder, split) for name, (folder, split) in sets.items()}})
    # the same over random halvings of the real takes
    rng = np.random.default_rng(seed)
    n = len(real.clips)
    acc: dict[str, list[dict[str, Any]]] = {k: [] for k in rows}
    for _ in range(n_splits):
        perm = rng.permutation(n)
        a, b = perm[: n // 2], perm[n // 2:]
        r_a = real.subset(a, "a")
        acc["real (held-out half)"].append(distance(real.subset(b, "b"), r_a))
        for name, ws in feats.items():
            acc[name].append(distance(ws, r_a))
    resampled = {}
    for name, ds in acc.items():
        resampled[name] = {k: {"mean": float(np.mean([d[k] for d in ds])), "sd": float(np.std([d[k] for d in ds])),
                               "median": float(np.median([d[k] for d in ds]))}
                           for k in ("fid_k", "fid_g", "div_k", "div_g", "fid_k_in_place")
                           if all(d[k] is not None for d in ds)}
    return {"real": str(real_dir), "window_s": window_s, "reference_split": reference,
            "reference": {"clips": int(len(ref_c)), "windows": int(len(ref.kinetic)),
                                                                         "seconds": round(ref.seconds, 1)},
            "div_reference": {"div_k": _div(ref.kinetic, ref.kinetic), "div_g": _div(ref.geometric, ref.geometric)},
            "rows": rows, "resampled": resampled, "n_splits": n_splits, "seed": seed, "movement": movement,
            "sets": {k: {"folder": str(v[0]), "split": v[1]} for k, v in sets.items()}, "warnings": warns}


def _f(v: float | None, nd: int = 2) -> str:
    return "n/a" if v is None else f"{v:.{nd}f}"


def markdown(res: dict[str, Any], command: str = "", commit: str = "", notes: tuple[str, ...] = ()) -> str:
    """The docs page of ``human_distance``'s result."""
    ref = res["reference"]
    lines = [
        "# Distance to human dance",
        "",
        "How far is each dance from real people dancing? The reference is real human dance: the 28 dance takes of",
        "G1 Moves (M. Chaiet, 2026, CC BY 4.0), captured markerless, retargeted to the Unitree G1 by the dataset's",
        "authors and put back on the SMPL body by `discoforcing data import-g1moves` (`robot/g1moves.py`). FID_k /",
        "FID_g / Div use the AIST++ kinetic and geometric features (Bailando protocol, `core/eval/metrics.py`),",
        f"on non-overlapping {res['window_s']:g} s windows of every clip, z-scored by the reference's statistics",
        "(`core/eval/human.py`). Lower FID is closer to human dance.",
        "",
        f"Reference: the `{res.get('reference_split', 'train')}` half of the real takes ({ref['clips']} takes, "
        f"{ref['windows']} windows, {ref['seconds']:.0f} s).",
        "The first row is the other half (never seen by the reference): the split-half floor. A set at",
        "the floor is as human as these features, at this sample size, can tell.",
        "",
        "| set | takes / clips | windows | FID_k [90 % interval] | KID_k [90 % interval] | FID_g | KID_g | FID_k in place "
        "| Div_k | Div_g | FID_k / FID_g vs all real takes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in res["rows"].items():
        va = r.get("vs_all_real")
        vs = "(reference)" if va is None else f"{_f(va['fid_k'])} / {_f(va['fid_g'])}"
        iv = r.get("interval") or {}
        ci = lambda k, nd=2: "" if not iv.get(k) else f" [{iv[k]['lo']:.{nd}f}, {iv[k]['hi']:.{nd}f}]"
        lines.append(f"| {name} | {r['clips']} | {r['windows']} | {_f(r['fid_k'])}{ci('fid_k')} "
                     f"| {_f(r.get('kid_k'), 3)}{ci('kid_k', 3)} | {_f(r['fid_g'])} | {_f(r.get('kid_g'), 3)} "
                     f"| {_f(r['fid_k_in_place'])} | {_f(r['div_k'])} | {_f(r['div_g'])} | {vs} |")
    if res.get("movement"):
        mv = res["movement"]
        base = mv.get("real (reference half)")
        lines += ["", "How much each set moves (`core/eval/movement.py`: root-relative joints, median over clips; in",
                  "brackets, the difference from the real reference half):", "",
                  "| set | clips | mean joint speed, m/s | mean foot speed, m/s | pose spread, m | hand height range (5-95 %), m |",
                  "|---|---|---|---|---|---|"]
        for name, m in mv.items():
            cells = []
            for k in ("joint_speed", "foot_speed", "pose_spread", "hand_range"):
                rel = "" if base is None or name == "real (reference half)" else f" ({100 * (m[k] / base[k] - 1):+.0f} %)"
                cells.append(f"{m[k]:.3f}{rel}")
            lines.append(f"| {name} | {m['clips']} | " + " | ".join(cells) + " |")
    dr = res["div_reference"]
    lines += ["", f"Div of the reference half itself: Div_k {_f(dr['div_k'])}, Div_g {_f(dr['div_g'])}.", "",
              f"Over {res['n_splits']} random halvings of the real takes (seed {res['seed']}; each time the reference is",
              "a random half of the takes, the floor the other half): mean ± sd (median).", "",
              "| set | FID_k | FID_g | FID_k in place |", "|---|---|---|---|"]
    for name, r in res["resampled"].items():
        cells = [f"{r[k]['mean']:.2f} ± {r[k]['sd']:.2f} ({r[k]['median']:.2f})" for k in ("fid_k", "fid_g", "fid_k_in_place")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for note in notes:
        lines += ["", note]
    if command:
        lines += ["", "Reproduce:", "", "```", command, "```"]
    if commit:
        lines += ["", f"Measured at commit {commit}."]
    if res["warnings"]:
        lines += ["", "Warnings:", ""] + [f"- {w}" for w in res["warnings"]]
    return "\n".join(lines) + "\n"


def write(res: dict[str, Any], doc: str | Path, command: str = "", commit: str = "", notes: tuple[str, ...] = ()) -> Path:
    """Write the page and, beside it, the numbers as JSON (``<doc stem>.json``)."""
    doc = Path(doc)
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(markdown(res, command, commit, notes))
    doc.with_suffix(".json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    return doc
