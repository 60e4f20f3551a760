"""``discoforcing robot report``: which dances of a corpus could a real G1 do unaided?

For every clip of the chosen split(s) of a corpus (``index.json``, read by ``core.data.index``): retarget
(30 fps, mink), resample to 50 Hz, play it once in kinematic mode (the reference's own foot
slip, penetration and self-contacts) and once in physics (default tracker: inverse dynamics
+ PD at 200 Hz, pelvis harness on; optionally also plain PD). Figures are aggregated per
style, weighted by clip length (counts are summed):

- retarget accuracy: mean position residual of the pelvis, feet (ankles + toes) and wrists
  after scaling to the G1's proportions (target < 3 cm), deepest floor penetration;
- physics: falls, torque saturation share, harness |force| mean, harness weight share (mean
  upward weld force / weight), harness moment, joint tracking error, limit hits, foot slip,
  self-collision contact samples (and those already in the reference pose).

A style is marked *plausible unaided* when, in physics with the harness on, the harness
carries at most ``UNAIDED_WEIGHT_SHARE`` of the weight on average, its mean moment is at most
``UNAIDED_MOMENT_NM``, torque saturation is at most ``UNAIDED_SATURATION``, nothing fell and
the retargeted feet are within 3 cm. That is a necessary condition, not a proof: the tracker
has no balance feedback, so without the harness it would still fall.

Outputs in ``out_dir``: ``report.json`` (per clip and per style), ``README.md`` (the table),
``harness_and_poses.png`` (harness lift over time per style; human vs G1 stick figures).
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from core.data.index import CorpusClip, corpus_clips
from robot.controllers import DEFAULT_CONTROLLER, Controller

UNAIDED_WEIGHT_SHARE = 0.15
UNAIDED_MOMENT_NM = 15.0
UNAIDED_SATURATION = 0.01
RETARGET_TARGET_M = 0.03
PNG_NAME = "harness_and_poses.png"

# (key in the per-clip figures, how to aggregate: "mean" length-weighted, "sum", "max")
AGG: tuple[tuple[str, str], ...] = (
    ("seconds", "sum"), ("falls", "sum"), ("instabilities", "sum"), ("torque_saturation", "mean"),
    ("harness_force_n_mean", "mean"), ("harness_weight_share", "mean"), ("harness_moment_nm_mean", "mean"),
    ("tracking_error_rad", "mean"), ("limit_hits", "sum"), ("foot_slip_m_per_s", "mean"),
    ("ref_foot_slip_m_per_s", "mean"), ("self_collisions", "sum"), ("reference_self_collisions", "sum"),
    ("pelvis_err_m", "mean"), ("feet_err_m", "mean"), ("wrist_err_m", "mean"), ("ref_penetration_max_m", "max"),
    ("sim_cpu_rtf", "mean"), ("root_distance_m_mean", "mean"), ("root_distance_m_max", "max"),
)


def _clips(data_dir: Path, split: str) -> list[CorpusClip]:
    """The clips of ``split``: a name, several joined by commas, or "all"."""
    splits = None if split == "all" else [s.strip() for s in split.split(",")]
    return corpus_clips(data_dir, splits, require_audio=False)


def run_clip(motion, compare_pd: bool = False, controller: Controller = DEFAULT_CONTROLLER) -> tuple[dict[str, Any], dict[str, Any]]:
    """All figures for one motion, and traces for the figure (reference, robot, harness lift);
    physics with ``controller`` (tracker and harness)."""
    from robot.resample import resample_offline
    from robot.run import retarget_motion, simulate_reference
    from robot.sim import POLICIES, REF_HZ

    q30, stats = retarget_motion(motion)
    ref = resample_offline(q30, int(motion.fps), REF_HZ)
    _, kin, _, _ = simulate_reference(ref, "kinematic")
    c0 = time.thread_time()
    qpos, phys, log, traces = simulate_reference(ref, "physics", harness=controller.harness, policy=controller.make())
    cpu = time.thread_time() - c0
    fig = {k: stats[k] for k in ("pelvis_err_m", "feet_err_m", "wrist_err_m", "unreachable_frames", "ik_ms_p50")}
    fig.update({k: v for k, v in phys.items() if k not in ("mode", "harness", "self_collision_pairs")})
    fig["self_collision_pairs"] = dict(list(phys["self_collision_pairs"].items())[:5])
    fig["sim_cpu_rtf"] = phys["seconds"] / cpu if cpu > 0 else 0.0
    fig["ref_foot_slip_m_per_s"] = kin["foot_slip_m_per_s"]
    fig["ref_penetration_max_m"] = kin["penetration_max_m"]
    fig["ref_self_collisions_kinematic"] = kin["self_collisions"]
    fig["log"] = log[:5]
    if compare_pd:
        _, pd, _, _ = simulate_reference(ref, "physics", policy=POLICIES["pd"]())
        fig["pd"] = {k: pd[k] for k in ("harness_force_n_mean", "harness_weight_share", "harness_moment_nm_mean",
                                        "tracking_error_rad", "torque_saturation", "self_collisions", "falls")}
    return fig, {"reference": ref, "qpos": qpos, "lift": traces["harness_lift_n"]}


def aggregate(figs: list[dict[str, Any]]) -> dict[str, Any]:
    """Length-weighted means / sums / maxima of per-clip figures (``AGG``), plus the verdict."""
    w = np.array([f["seconds"] for f in figs], dtype=np.float64)
    w = w / w.sum() if w.sum() > 0 else np.full(len(figs), 1.0 / len(figs))
    out: dict[str, Any] = {"clips": len(figs)}
    for key, how in AGG:
        vals = np.array([float(f.get(key, 0.0)) for f in figs])
        out[key] = float(vals.sum()) if how == "sum" else float(vals.max()) if how == "max" else float(vals @ w)
    if all("pd" in f for f in figs):
        out["pd"] = {k: float(np.sum([f["pd"][k] for f in figs])) if k in ("self_collisions", "falls")
                     else float(np.array([f["pd"][k] for f in figs]) @ w) for k in figs[0]["pd"]}
    out["plausible_unaided"] = bool(
        out["harness_weight_share"] <= UNAIDED_WEIGHT_SHARE and out["harness_moment_nm_mean"] <= UNAIDED_MOMENT_NM
        and out["torque_saturation"] <= UNAIDED_SATURATION and out["falls"] == 0
        and out["feet_err_m"] < RETARGET_TARGET_M)
    return out


def robot_report(data_dir: str | Path, split: str = "test", out_dir: str | Path = "docs/robot",
                 max_clips: int | None = None, compare_pd: bool = False, png: bool = True,
                 controllers: tuple[Controller, ...] = (DEFAULT_CONTROLLER,)) -> dict[str, Any]:
    """Run the corpus split, write ``report.json``, ``README.md`` and the PNG; return the report.
    Each of ``controllers`` gives its own rows; the default tracker's keep the bare style name,
    another's are ``"<style> (<tracker>, [no] harness)"``."""
    if not controllers:
        raise ValueError("robot_report: give at least one controller")
    from core.motion.io import load_motion

    data_dir, out_dir = Path(data_dir), Path(out_dir)
    clips = _clips(data_dir, split)
    per_style: dict[str, list[dict[str, Any]]] = {}
    traces: dict[str, tuple[Any, dict[str, Any]]] = {}
    t0 = time.perf_counter()
    for c in sorted(clips, key=lambda c: (c.style, c.id)):
        style = c.style or "unknown"
        if max_clips is not None and len(per_style.get(style, [])) >= max_clips:
            continue
        motion = load_motion(c.motion)
        for ctl in controllers:
            key = style if ctl == DEFAULT_CONTROLLER else f"{style} ({ctl.label})"
            fig, tr = run_clip(motion, compare_pd=compare_pd, controller=ctl)
            fig["id"] = c.id
            fig["split"] = c.split
            fig["controller"] = ctl.label
            per_style.setdefault(key, []).append(fig)
            traces.setdefault(key, (motion, tr))
    styles = {s: aggregate(f) for s, f in sorted(per_style.items())}
    report = {"data": str(data_dir), "split": split, "clips": sum(len(f) for f in per_style.values()) // len(controllers),
              "controllers": [c.label for c in controllers],
              "elapsed_s": time.perf_counter() - t0, "out": str(out_dir),
              "thresholds": {"weight_share": UNAIDED_WEIGHT_SHARE, "moment_nm": UNAIDED_MOMENT_NM,
                             "saturation": UNAIDED_SATURATION, "retarget_m": RETARGET_TARGET_M},
              "styles": styles, "per_clip": per_style}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "report.json").write_text(json.dumps(report, indent=1, default=float) + "\n")
    if png:
        plot_report(traces, out_dir / PNG_NAME)
        report["png"] = str(out_dir / PNG_NAME)
    (out_dir / "table.md").write_text(markdown_table(styles) + "\n")
    return report


def markdown_table(styles: dict[str, dict[str, Any]]) -> str:
    """The per-style table (Markdown)."""
    head = ("| style | clips | s | falls | torque sat. | harness mean abs force N | harness weight share | harness moment Nm "
            "| tracking rad | root dist. m | limit hits | foot slip m/s (ref) | self-coll. (ref) | pelvis / feet / wrists err cm "
            "| penetration mm | plausible unaided |")
    rows = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for s, a in styles.items():
        rows.append(
            f"| {s} | {a['clips']} | {a['seconds']:.0f} | {a['falls']:.0f} | {100 * a['torque_saturation']:.2f}% "
            f"| {a['harness_force_n_mean']:.0f} | {100 * a['harness_weight_share']:.0f}% | {a['harness_moment_nm_mean']:.1f} "
            f"| {a['tracking_error_rad']:.3f} | {a.get('root_distance_m_mean', 0.0):.2f} | {a['limit_hits']:.0f} "
            f"| {a['foot_slip_m_per_s']:.2f} ({a['ref_foot_slip_m_per_s']:.2f}) "
            f"| {a['self_collisions']:.0f} ({a['reference_self_collisions']:.0f}) "
            f"| {100 * a['pelvis_err_m']:.1f} / {100 * a['feet_err_m']:.1f} / {100 * a['wrist_err_m']:.1f} "
            f"| {1000 * a['ref_penetration_max_m']:.1f} | {'yes' if a['plausible_unaided'] else 'no'} |")
    return "\n".join(rows)


def _g1_segments(qpos: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Body-to-parent segments of the G1 (y-up world) for a stick figure; the arms hang from a
    chest point 0.25 m up the torso (the torso link's origin is at the waist)."""
    from robot.frames import zup_to_yup
    from robot.visual import G1Poser

    poser = _g1_segments.poser = getattr(_g1_segments, "poser", None) or G1Poser()
    poser.poses_yup(qpos)
    m, d = poser.model, poser.data
    torso = m.body("torso_link").id
    chest = d.xpos[torso] + d.xmat[torso].reshape(3, 3) @ np.array([0.0, 0.0, 0.25])
    head = d.xpos[torso] + d.xmat[torso].reshape(3, 3) @ np.array([0.0, 0.0, 0.43])
    segs = [(d.xpos[torso].copy(), chest), (chest, head)]
    for b in range(1, m.nbody):
        p = m.body_parentid[b]
        if p > 0 and m.body_mocapid[b] < 0:
            segs.append((d.xpos[b].copy(), chest if p == torso else d.xpos[p].copy()))
    return [(zup_to_yup(a), zup_to_yup(b)) for a, b in segs]


def plot_report(traces: dict[str, tuple[Any, dict[str, Any]]], path: Path) -> Path:
    """Top: harness lift over time (one line per style, its first clip). Bottom: the first
    style's human (left, blue, its own size) and G1 (right, orange) at four instants, front view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from core.motion.skeleton import PARENTS
    from robot.frames import zup_to_yup

    fig = plt.figure(figsize=(12, 8))
    ax = fig.add_axes([0.07, 0.56, 0.9, 0.38])
    for style, (_, tr) in traces.items():
        t = np.arange(len(tr["lift"])) / 50.0
        k = max(1, int(0.5 * 50))  # 0.5 s moving average for legibility
        sm = np.convolve(tr["lift"], np.ones(k) / k, mode="same")
        ax.plot(t, sm, lw=1.2, label=style)
    ax.axhline(327.1, color="k", ls="--", lw=0.8)
    ax.text(0.2, 335, "G1 weight 327 N", fontsize=8)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("harness lift (N, 0.5 s mean)")
    ax.set_title("How much the harness held the G1 up (physics, inverse dynamics + PD tracker)")
    ax.legend(ncol=4, fontsize=8, loc="upper right")
    style, (motion, tr) = next(iter(traces.items()))
    n = len(tr["qpos"])
    ks = np.linspace(0.1 * n, 0.9 * n, 4).astype(int)
    for i, k in enumerate(ks):
        a = fig.add_axes([0.04 + 0.24 * i, 0.04, 0.22, 0.42])
        f30 = min(len(motion.joints) - 1, int(round(k * motion.fps / 50.0)))
        hj = np.asarray(motion.joints[f30], dtype=np.float64).copy()
        hj[:, 0] -= hj[0, 0]
        for j in range(1, 22):
            p, q = hj[j], hj[PARENTS[j]]
            a.plot([p[0] - 0.45, q[0] - 0.45], [p[1], q[1]], color="tab:blue", lw=2)
        shift = zup_to_yup(tr["qpos"][k, :3])
        for p, q in _g1_segments(tr["qpos"][k]):
            a.plot([p[0] - shift[0] + 0.45, q[0] - shift[0] + 0.45], [p[1], q[1]], color="tab:orange", lw=2)
        a.axhline(0.0, color="k", lw=0.5)
        a.set_xlim(-1.0, 1.0)
        a.set_ylim(-0.05, 1.85)
        a.set_aspect("equal")
        a.set_xticks([])
        a.set_title(f"{style} t={k / 50.0:.1f} s: human | G1", fontsize=9)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
