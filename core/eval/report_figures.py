"""The report's figures (matplotlib, Agg, PNG): latency and quality against the window length,
the reaction curves of the responsiveness trials, poses around each transition, the long session."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from core.timebase import FPS


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "axes.grid": True, "grid.alpha": 0.3})
    return plt


def _save(fig, path: Path, dpi: int) -> Path:
    """Lay out, write and close ``fig``; returns ``path``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_latency_vs_steps(rows: Sequence[dict], path: Path) -> Path | None:
    steps = sorted([r for r in rows if r["group"] == "Denoising steps" and r.get("window")], key=lambda r: r["window"])
    if not steps:
        return None
    plt = _plt()
    w = np.array([r["window"] for r in steps], float)
    p50 = np.array([r["tick_ms_p50"] for r in steps], float)
    p99 = np.array([r["tick_ms_p99"] for r in steps], float)
    lat = np.array([r["latency_frames"] * 1000.0 / FPS for r in steps], float)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.4))
    a.errorbar(w, p50, yerr=[np.zeros_like(p50), np.maximum(p99 - p50, 0)], marker="o", capsize=4,
               label="compute per tick (p50, bar to p99)")
    a.plot(w, lat, marker="s", label="algorithmic latency (l × 33.3 ms)")
    a.axhline(1000.0 / FPS, color="red", ls="--", lw=1, label="real-time budget 33.3 ms")
    a.set_yscale("log")
    from matplotlib.ticker import FuncFormatter

    a.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    a.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    a.set_xlabel("window l (denoising steps per token)")
    a.set_ylabel("ms (log scale)")
    a.set_title("Latency vs denoising steps")
    a.set_xticks(w)
    a.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    fk = [r.get("fid_k") for r in steps]
    bas = [r.get("bas") for r in steps]
    if any(v is not None for v in fk):
        b.plot(w, [np.nan if v is None else v for v in fk], marker="o", color="C0", label="FID_k (↓)")
    else:
        b.text(0.03, 0.95, "FID_k n/a (needs two or more test clips)", transform=b.transAxes, ha="left", va="top",
               color="C0", fontsize=8)
    b.set_xlabel("window l (denoising steps per token)")
    b.set_ylabel("FID_k", color="C0")
    b.set_xticks(w)
    b2 = b.twinx()
    b2.plot(w, [np.nan if v is None else v for v in bas], marker="s", color="C2", label="BAS (↑)")
    b2.set_ylabel("BAS", color="C2")
    b2.grid(False)
    b.set_title("Quality vs denoising steps")
    h1, l1 = b.get_legend_handles_labels()
    h2, l2 = b2.get_legend_handles_labels()
    b.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    return _save(fig, path, dpi=120)


def plot_reaction_curves(resp: dict, path: Path) -> Path:
    plt = _plt()
    ev = resp["events_frames"]
    curves = [np.asarray(c, float) for c in resp["speed_curves"]]
    n = min(len(c) for c in curves)
    t = np.arange(n) / FPS
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.axvspan(ev["mute"] / FPS, ev["resume"] / FPS, color="0.85", label="muted")
    for i, c in enumerate(curves):
        ax.plot(t, c[:n], lw=0.8, alpha=0.6, label=f"trial {i}: {resp['trials'][i]['track_a']} → {resp['trials'][i]['track_b']}")
    mean = np.mean([c[:n] for c in curves], axis=0)
    ax.plot(t, mean, color="k", lw=2, label="mean over trials")
    level = float(np.mean([tr["dancing_level_mps"] for tr in resp["trials"]]))
    ax.axhline(0.1 * level, color="C3", ls=":", lw=1, label="10% of dancing level (stop)")
    ax.axhline(0.5 * level, color="C2", ls=":", lw=1, label="50% of dancing level (restart)")
    for name, col in (("mute", "C3"), ("resume", "C2"), ("switch", "C4")):
        ax.axvline(ev[name] / FPS, color=col, lw=1.5, ls="--")
        ax.text(ev[name] / FPS, ax.get_ylim()[1] * 0.97, f" {name}", color=col, va="top", fontsize=9)
    for key, ev_name, col in (("stop_s", "mute", "C3"), ("restart_s", "resume", "C2"), ("realign_s", "switch", "C4")):
        m = resp[key]["mean"]
        if m is not None:
            ax.plot([ev[ev_name] / FPS + m], [0], marker="v", ms=9, color=col, clip_on=False)
    ax.set_xlabel("music time (s)")
    ax.set_ylabel("mean joint speed (m/s)")
    ax.set_title("Reaction to mute, resume and an abrupt tempo switch (▼ = mean reaction time)")
    ax.set_xlim(0, t[-1])
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, path, dpi=120)


def plot_pose_strips(joints: np.ndarray, events: dict, path: Path, half_s: float = 1.5, every: int = 6) -> Path:
    """Side-view stick figures (z forward, y up) every ``every`` frames over about ±``half_s``
    around each event (the event frame included); grey before the event, coloured from it on."""
    from matplotlib.collections import LineCollection

    from core.motion.skeleton import PARENTS

    plt = _plt()
    names = [k for k in ("mute", "resume", "switch") if k in events]
    k_max = max(1, int(round(half_s * FPS / every)))
    offs = [k * every for k in range(-k_max, k_max + 1)]
    spacing = 0.8
    bones = [(par, j) for j, par in enumerate(PARENTS[:22]) if par >= 0]
    colors = {"mute": "C3", "resume": "C2", "switch": "C4"}
    frames = {n: [int(np.clip(events[n] + d, 0, len(joints) - 1)) for d in offs] for n in names}
    ys = np.concatenate([np.asarray(joints[f])[:, 1] for n in names for f in frames[n]])
    y_lo, y_hi = min(-0.05, float(ys.min())) - 0.25, max(1.9, float(ys.max()) + 0.1)
    fig, axes = plt.subplots(len(names), 1, figsize=(14, 2.6 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        e = events[name]
        for k, (d, f) in enumerate(zip(offs, frames[name])):
            p = np.asarray(joints[f], float)
            z = p[:, 2] - p[0, 2] + k * spacing
            y = p[:, 1]
            col = "0.6" if d < 0 else colors[name]
            segs = [[(z[a], y[a]), (z[b], y[b])] for a, b in bones]
            ax.add_collection(LineCollection(segs, colors=col, linewidths=2.6 if d == 0 else 1.6, capstyle="round"))
            ax.plot(z[15], y[15], "o", color=col, ms=4)
            ax.text(k * spacing, y_lo + 0.05, f"{d / FPS:+.1f} s" if d else "event", ha="center", va="bottom",
                    fontsize=7, color="k" if d == 0 else "0.35")
        ax.axhline(0.0, color="0.3", lw=0.8)
        ax.set_aspect("equal")
        ax.set_xlim(-spacing * 0.7, (len(offs) - 1) * spacing + spacing * 0.7)
        ax.set_ylim(y_lo, y_hi)
        ax.set_yticks([0, 1])
        ax.set_xticks([])
        ax.grid(False)
        ax.set_ylabel("height (m)")
        ax.set_title(f"{name} at {e / FPS:.1f} s — poses every {every} frames from {offs[0] / FPS:+.1f} s to "
                     f"{offs[-1] / FPS:+.1f} s (side view: forward = right; grey = before the event)", fontsize=9, loc="left")
    return _save(fig, path, dpi=110)


def plot_long_horizon(lh: dict, path: Path) -> Path:
    plt = _plt()
    sp = np.asarray(lh["speed_per_s"], float)
    avg = 10 if len(sp) >= 600 else 1  # 10 s means for long sessions, else 1 s
    sp = sp[: len(sp) // avg * avg].reshape(-1, avg).mean(1) if len(sp) >= avg else sp
    t = np.arange(len(sp)) * avg / 60.0
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.plot(t, sp, lw=0.8, color="C0", label=f"mean joint speed, {avg} s means")
    for b in lh["blocks"]:
        ax.axvline(b["start_s"] / 60.0, color="0.6", lw=0.8, ls="--")
        ax.hlines(b["speed_mean"], b["start_s"] / 60.0, b["end_s"] / 60.0, color="C1", lw=2)
    ax.plot([], [], color="C1", lw=2, label="block mean")
    ax.axhline(0.1 * lh["block1_speed_level"], color="C3", ls=":", lw=1, label="frozen threshold (10% of block 1)")
    ax.set_xlabel("session time (min)")
    ax.set_ylabel("m/s")
    ax.set_title(f"Long horizon: {lh['minutes']:g} min, a track switch every {lh['switch_s']:g} s")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper right")
    return _save(fig, path, dpi=120)
