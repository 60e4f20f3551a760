"""The G1 in physics on real human dance: the table of ``discoforcing robot human``.

``physics_report`` plays every imported G1 Moves take (``discoforcing data import-g1moves``)
from its own 50 Hz reference (``robot.reference``, no retargeting) once kinematic and once in
physics (``reference_clip_figures``), beside the same figures for a synthesized corpus split
and for a folder of generated motion (both retargeted first, ``robot.report.run_clip``), and
writes ``human_dance.json`` and the tables of ``physics_markdown``. A clip that fails is a row
with its error, never dropped.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from core.data.index import corpus_clips
from robot.controllers import DEFAULT_CONTROLLER, Controller
from robot.reference import REF_FPS, load_reference
from robot.sim import FALL_TILT_COS
from robot.smpl_fit import g1_kinematics

SUMMARY_KEYS = ("seconds", "falls", "tracking_error_rad", "root_distance_m_mean", "harness_weight_share", "harness_force_n_mean",
                "harness_moment_nm_mean", "torque_saturation", "foot_slip_m_per_s", "ref_foot_slip_m_per_s",
                "limit_hits", "self_collisions", "penetration_max_m")


def reference_clip_figures(ref: np.ndarray, controller: Controller = DEFAULT_CONTROLLER) -> dict[str, Any]:
    """Physics and kinematic figures of one 50 Hz reference, as ``robot.report.run_clip`` gives
    for a retargeted motion (without the retarget's residuals: there is no retargeting here),
    with ``controller`` (tracker and harness) in physics."""
    from robot.run import simulate_reference

    _, kin, _, _ = simulate_reference(ref, "kinematic")
    c0 = time.thread_time()
    _, phys, log, _ = simulate_reference(ref, "physics", harness=controller.harness, policy=controller.make())
    cpu = time.thread_time() - c0
    fig = {k: v for k, v in phys.items() if k not in ("mode", "harness", "self_collision_pairs")}
    fig["self_collision_pairs"] = dict(list(phys["self_collision_pairs"].items())[:5])
    fig["sim_cpu_rtf"] = phys["seconds"] / cpu if cpu > 0 else 0.0
    fig["ref_foot_slip_m_per_s"] = kin["foot_slip_m_per_s"]
    fig["ref_penetration_max_m"] = kin["penetration_max_m"]
    fig["log"] = log[:5]
    kin_ref = g1_kinematics(ref)
    tilt = kin_ref.xmat[:, kin_ref.body["torso_link"], 2, 2] < FALL_TILT_COS
    fig["ref_tilt_past_60_s"] = float(tilt.sum()) / REF_FPS  # the sim's fall test fires on these by itself
    return fig


def _summary(figs: list[dict[str, Any]]) -> dict[str, Any]:
    from robot.report import aggregate

    ok = [f for f in figs if "error" not in f]
    out = aggregate(ok) if ok else {"clips": 0}
    out["failed_clips"] = [f["id"] for f in figs if "error" in f]
    if ok and all("ref_tilt_past_60_s" in f for f in ok):
        out["ref_tilt_past_60_s"] = float(sum(f["ref_tilt_past_60_s"] for f in ok))
    return out


def set_name(base: str, controller: Controller) -> str:
    """The summary key of a set under a controller: the bare set name for the default tracker
    (inverse dynamics + harness), else ``"<set> (<tracker>, [no] harness)"``."""
    return base if controller == DEFAULT_CONTROLLER else f"{base} ({controller.label})"


def physics_report(human_dir: str | Path, out_dir: str | Path, synth_dir: str | Path | None = None,
                   synth_split: str = "test", model_dir: str | Path | None = None,
                   max_clips: int | None = None, verbose: bool = False,
                   controllers: tuple[Controller, ...] = (DEFAULT_CONTROLLER,)) -> dict[str, Any]:
    """The G1 in physics on every imported real dance clip (its own reference, no retargeting),
    beside the same figures for a synthesized corpus split and for a folder of generated motion
    (both retargeted first, ``robot.report.run_clip``), once per controller (``set_name`` keys
    the rows). A clip that fails is a row with its error, never dropped. Writes
    ``human_dance.json`` and ``human_dance_table.md`` into ``out_dir``."""
    if not controllers:
        raise ValueError("physics_report: give at least one controller")
    from core.motion.io import load_motion
    from robot.report import run_clip

    human_dir = Path(human_dir)
    sets: dict[str, list[dict[str, Any]]] = {set_name("human", c): [] for c in controllers}
    t0 = time.perf_counter()
    human = [c for c in corpus_clips(human_dir, None, require_audio=False) if c.entry.get("robot")][:max_clips]
    if not human:
        raise ValueError(f"{human_dir}: no clips with a robot reference (import with 'data import-g1moves')")
    # the other sets first: a bad folder or split is an error before the long physics runs
    jobs: list[tuple[str, str, Path]] = []
    if synth_dir is not None:
        splits = None if synth_split == "all" else [s.strip() for s in synth_split.split(",")]
        synth = corpus_clips(synth_dir, splits, require_audio=False)
        jobs += [("synthesized", c.id, c.motion) for c in synth][:max_clips]
    if model_dir is not None:
        files = sorted(Path(model_dir).glob("*.npz"))
        if not files:
            raise ValueError(f"{model_dir}: no generated .npz motion files")
        jobs += [("model", p.stem, p) for p in files][:max_clips] if max_clips else [("model", p.stem, p) for p in files]
    for ctl in controllers:
        key = set_name("human", ctl)
        for c in human:
            try:
                ref, _ = load_reference(human_dir / c.entry["robot"])
                fig = reference_clip_figures(ref, ctl)
            except Exception as e:  # noqa: BLE001 - a failing clip is a row, not a crash
                fig = {"error": f"{type(e).__name__}: {e}", "seconds": c.seconds}
            fig.update(id=c.id, split=c.split, controller=ctl.label)
            sets[key].append(fig)
            if verbose:
                print(f"{key} {c.id}: falls {fig.get('falls')} root {fig.get('root_distance_m_mean', fig.get('error'))}",
                      flush=True)
    for ctl in controllers:
        for name, cid, path in jobs:
            try:
                fig, _ = run_clip(load_motion(path), controller=ctl)
            except Exception as e:  # noqa: BLE001
                fig = {"error": f"{type(e).__name__}: {e}", "seconds": 0.0}
            fig.update(id=cid, controller=ctl.label)
            sets.setdefault(set_name(name, ctl), []).append(fig)
            if verbose:
                print(f"{set_name(name, ctl)} {cid}: falls {fig.get('falls')} {fig.get('error', '')}", flush=True)
    report = {"human": str(human_dir), "synthesized": str(synth_dir) if synth_dir else None,
              "controllers": [c.label for c in controllers],
              "synth_split": synth_split, "model": str(model_dir) if model_dir else None,
              "elapsed_s": round(time.perf_counter() - t0, 1),
              "summary": {k: _summary(v) for k, v in sets.items()}, "per_clip": sets}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "human_dance.json").write_text(json.dumps(report, indent=1, default=float) + "\n")
    (out_dir / "human_dance_table.md").write_text(physics_markdown(report) + "\n")
    return report


def _row(name: str, a: dict[str, Any], clips: Any) -> str:
    if "error" in a:
        return f"| {name} | {clips} | {a.get('seconds', 0):.0f} | failed: {a['error']} |" + " |" * 11
    tilt = a.get("ref_tilt_past_60_s")
    tilt_s = "n/a" if tilt is None else f"{tilt:.1f}"
    return (f"| {name} | {clips} | {a['seconds']:.0f} | {a['falls']:.0f} | {a['tracking_error_rad']:.3f} "
            f"| {a.get('root_distance_m_mean', 0.0):.2f} "
            f"| {100 * a['harness_weight_share']:.0f}% | {a['harness_force_n_mean']:.0f} | {a['harness_moment_nm_mean']:.1f} "
            f"| {100 * a['torque_saturation']:.2f}% | {a['foot_slip_m_per_s']:.2f} ({a['ref_foot_slip_m_per_s']:.2f}) "
            f"| {a['limit_hits']:.0f} | {a['self_collisions']:.0f} | {tilt_s} |")


def physics_markdown(report: dict[str, Any]) -> str:
    """Two tables: one row per set (length-weighted), then one row per real dance clip."""
    head = ("| {} | clips | s | falls | tracking rad | root dist. m | harness weight share | harness abs force N "
            "| harness moment Nm | torque sat. | foot slip m/s (ref) | limit hits | self-coll. | ref torso past 60 deg, s |")
    sep = "|" + "|".join(["---"] * 14) + "|"
    lines = [head.format("set"), sep]
    for name, a in report["summary"].items():
        lines.append(_row(name, a, a.get("clips", 0)))
        if a.get("failed_clips"):
            lines.append(f"| {name}: failed | {len(a['failed_clips'])} | {', '.join(a['failed_clips'])} |" + " |" * 11)
    for key, clips in report["per_clip"].items():
        if not key.startswith("human"):
            continue
        lines += ["", head.format(f"real dance clip, {clips[0].get('controller', 'id, harness')}" if clips else key), sep]
        for f in clips:
            lines.append(_row(f"{f['id']} ({f.get('split')})", f, 1))
    return "\n".join(lines)
