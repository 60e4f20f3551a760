"""``discoforcing eval report``: the evaluation report of a checkpoint on a corpus.

Runs the streaming protocol and the ablations (``core.eval.ablations``), the responsiveness
script and the long-horizon session (``core.eval.protocol``), then writes into ``out``:

- ``README.md``: metric tables in the paper's layout, the figures, the long-horizon blocks and a
  paragraph, generated from the measured numbers, on how they relate to the paper's tables;
- ``results.json``: every number, the settings and the exact command that produced them;
- ``latency_vs_steps.png``, ``reaction_curves.png``, ``transition_poses.png``, ``long_horizon.png``.

``quick=True`` is a smoke run (two clips of 1.5 s, one 5 s responsiveness trial, a 6 s
"long" session) for tests; its numbers mean nothing.

``refresh=("responsiveness",)`` (``--refresh``) re-runs only the named sections of the report
already in ``out`` and keeps the others from its ``results.json``: the ablation rows may need
checkpoints that no longer exist, and a section can be re-measured (say, with more trials)
without them. The checkpoint's files must hash as they did when the report was made, and the
README names each refresh with its own command and date.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import os
import platform
import shlex
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from core.data.index import corpus_clips, read_index
from core.engine import Controls
from core.eval.engines import checkpoint_name, resolve_bundle
from core.eval.long_horizon import long_horizon
from core.eval.responsiveness import Script, responsiveness
from core.timebase import FPS

# The paper's numbers (AIST++ ablation table, and its GT rows), for the comparison paragraph.
PAPER_AIST_ABLATION = {
    "Librosa": {"fid_k": 25.49, "fid_g": 13.30, "fsr": 0.115, "div_k": 10.37, "div_g": 7.66, "bas": 0.247, "ms": 26.68},
    "VQ-PAE": {"fid_k": 23.23, "fid_g": 12.28, "fsr": 0.097, "div_k": 6.50, "div_g": 6.68, "bas": 0.238, "ms": 26.73},
    "CFG": {"fid_k": 23.23, "fid_g": 12.28, "fsr": 0.097, "div_k": 6.50, "div_g": 6.68, "bas": 0.238, "ms": 26.73},
    "TG": {"fid_k": 18.87, "fid_g": 11.57, "fsr": 0.059, "div_k": 6.76, "div_g": 6.31, "bas": 0.244, "ms": 26.26},
    "steps 5": {"fid_k": 28.63, "fid_g": 12.23, "fsr": 0.062, "div_k": 5.41, "div_g": 5.85, "bas": 0.242, "ms": 14.02},
    "steps 10": {"fid_k": 18.87, "fid_g": 11.57, "fsr": 0.059, "div_k": 6.76, "div_g": 6.31, "bas": 0.244, "ms": 26.26},
    "steps 100": {"fid_k": 17.58, "fid_g": 11.29, "fsr": 0.080, "div_k": 8.99, "div_g": 6.86, "bas": 0.248, "ms": 261.91},
    "GT": {"fsr": 0.007, "div_k": 8.19, "div_g": 7.45, "bas": 0.237},
}
PAPER_FINEDANCE = {"DiscoForcing": {"fid_k": 23.84, "fid_g": 8.62, "fsr": 0.142, "div_k": 5.98, "div_g": 5.99, "bas": 0.225},
                   "GT": {"fsr": 0.062, "div_k": 9.94, "div_g": 7.54, "bas": 0.201}}

COLUMNS = (("fid_k", "FID<sub>k</sub>↓", 2), ("fid_g", "FID<sub>g</sub>↓", 2), ("div_k", "Div<sub>k</sub>→", 2),
           ("div_g", "Div<sub>g</sub>→", 2), ("bas", "BAS↑", 4), ("fsr", "FSR↓", 3), ("pfc", "PFC↓", 2))


SECTIONS = ("ablations", "responsiveness", "long_horizon")
# the settings each section is measured with (a refresh takes them anew; the rest stay the old run's)
SECTION_SETTINGS = {"ablations": ("max_clips", "seconds_cap", "windows"), "responsiveness": ("n_trials", "script"),
                    "long_horizon": ("minutes", "block_minutes", "switch_s")}


def checkpoint_digest(checkpoint_dir: str | Path) -> str:
    """sha1 of the files of a checkpoint directory (names and bytes, sorted): what a refresh
    checks so that its sections and the kept ones measure the same weights."""
    h = hashlib.sha1()
    for f in sorted(Path(checkpoint_dir).iterdir()):
        if f.is_file() and f.suffix in (".json", ".safetensors"):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class ReportSettings:
    max_clips: int | None = None
    seconds_cap: float | None = None
    n_trials: int = 4
    script: Script = Script()
    minutes: float = 30.0
    block_minutes: float = 5.0
    switch_s: float = 40.0
    windows: tuple[int, ...] = (5, 10, 20)


def quick_settings() -> ReportSettings:
    return ReportSettings(max_clips=2, seconds_cap=1.5, n_trials=1, script=Script(1.5, 1.0, 1.0, 1.5),
                          minutes=0.1, block_minutes=0.025, switch_s=3.0)


# ----------------------------------------------------------------------------------- formatting
def _f(v, nd: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    v = float(v)
    if not np.isfinite(v):
        return "–"
    return f"{v:.{nd}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _metric_cells(r: dict) -> list[str]:
    cells = [_f(r.get(k), nd) for k, _, nd in COLUMNS]
    tick = r.get("tick_ms_p50")
    cells.append(_f(tick, 1) if tick is not None else "–")
    lf = r.get("latency_frames")
    cells.append(f"{int(lf)} ({lf * 1000 / FPS:.0f} ms)" if lf is not None and lf >= 0 else "–")
    return cells


def metrics_table(rows: Sequence[dict], with_group: bool) -> str:
    head = (["Class"] if with_group else []) + ["Setting"] + [h for _, h, _ in COLUMNS] + ["tick ms (p50)", "latency frames"]
    body = []
    for r in rows:
        name = f"<u>{r['setting']}</u>" if r.get("chosen") and with_group else r["setting"]
        body.append(([r["group"]] if with_group else []) + [name] + _metric_cells(r))
    return _table(head, body)


# ----------------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "axes.grid": True, "grid.alpha": 0.3})
    return plt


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
    a.plot(w, lat, marker="s", label="algorithmic latency (window × 33.3 ms)")
    a.axhline(1000.0 / FPS, color="red", ls="--", lw=1, label="real-time budget 33.3 ms")
    a.set_yscale("log")
    from matplotlib.ticker import FuncFormatter

    a.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    a.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    a.set_xlabel("window length = denoising steps per token")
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
    b.set_xlabel("window length = denoising steps per token")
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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------------- the paragraph
def _row(rows: Sequence[dict], group: str, name: str) -> dict | None:
    for r in rows:
        if r["group"] == group and r["setting"].split(" (")[0] == name:
            return r
    return None


def _w(rows: Sequence[dict], name: str) -> str:
    r = _row(rows, "Denoising steps", name)
    return str(r.get("window") or name) if r is not None else name


def _dir_word(a, b, lower_better: bool) -> str | None:
    """'lower, better' / 'higher, worse' / 'unchanged' for a change a -> b."""
    if a is None or b is None:
        return None
    if abs(b - a) <= 1e-9 * max(1.0, abs(a)):
        return "unchanged"
    better = (b < a) if lower_better else (b > a)
    return ("lower" if b < a else "higher") + (", better" if better else ", worse")


def _sentence(label_a: str, label_b: str, ra: dict | None, rb: dict | None, paper_a: dict, paper_b: dict,
              metrics=(("fid_k", "FID_k", True, 2), ("fid_g", "FID_g", True, 2), ("fsr", "FSR", True, 3),
                       ("bas", "BAS", False, 4))) -> str | None:
    """'From A to B, FID_k goes X -> Y here (lower, better; the paper: 23.23 -> 18.87, lower) ...'"""
    if ra is None or rb is None:
        return None
    parts, agree, n = [], 0, 0
    for key, name, lower, nd in metrics:
        a, b = ra.get(key), rb.get(key)
        w = _dir_word(a, b, lower)
        if w is None:
            continue
        s = f"{name} {_f(a, nd)} → {_f(b, nd)} ({w})"
        pa, pb = paper_a.get(key), paper_b.get(key)
        if pa is not None and pb is not None:
            pw = _dir_word(pa, pb, lower)
            s += f", paper {pa:g} → {pb:g} ({pw.split(',')[0]})"
            if w != "unchanged":
                n += 1
                agree += int(np.sign(b - a) == np.sign(pb - pa))
        parts.append(s)
    if not parts:
        return None
    tail = (f" The direction agrees with the paper's AIST++ ablation for {agree} of the {n} metric(s) that changed."
            if n else "")
    return f"From {label_a} to {label_b}: " + "; ".join(parts) + "." + tail


def _secs(stat: dict, verb: str, rest: str, window_s: float) -> str:
    """'settles below 10% ... after 0.53 s on average (median 0.50 s)' / 'does not settle ... within 6 s in any trial'."""
    if stat["mean"] is None:
        return f"does not {verb} {rest} within the {window_s:g} s allowed, in any trial"
    never = f"; not within {window_s:g} s in {stat['n_never']} trial(s)" if stat["n_never"] else ""
    return f"{verb}s {rest} after {stat['mean']:.2f} s on average (median {stat['median']:.2f} s{never})"


def comparison_paragraph(rows: Sequence[dict], resp: dict | None, lh: dict | None, corpus_source: str,
                         n_test: int) -> str:
    """Plain text, generated from the numbers, on how these results relate to the paper's tables."""
    out = [
        f"These results come from the streaming protocol on this project's {corpus_source} corpus ({n_test} test "
        f"clip{'s' if n_test != 1 else ''}), not on AIST++ or FineDance, and the model, its size and its training budget are this project's. "
        f"The absolute numbers are therefore NOT comparable with the paper's tables: FID and diversity are "
        f"computed from features z-scored by this corpus's reference set, so their scale depends on the data; "
        f"only the directions of the ablations can be compared."
    ]
    P_ = PAPER_AIST_ABLATION
    for s in (
        _sentence("Librosa", "VQ-PAE music features", _row(rows, "Music encoder", "Librosa"),
                  _row(rows, "Music encoder", "VQ-PAE"), P_["Librosa"], P_["VQ-PAE"]),
        _sentence("CFG", "temporal guidance (TG)", _row(rows, "Guidance", "CFG"), _row(rows, "Guidance", "TG"),
                  P_["CFG"], P_["TG"]),
        _sentence(f"{_w(rows, '5')} to {_w(rows, '10')} denoising steps (window length)", "",
                  _row(rows, "Denoising steps", "5"), _row(rows, "Denoising steps", "10"), P_["steps 5"], P_["steps 10"]),
    ):
        if s:
            out.append(s.replace(" to :", ":"))
    r5, r10, r20 = (_row(rows, "Denoising steps", str(w)) for w in (5, 10, 20))
    if r10 is not None and r20 is not None and r20.get("window") != r10.get("window"):
        d = _dir_word(r10.get("fid_k"), r20.get("fid_k"), True)
        if d:
            out.append(f"A window of {r20.get('window')} instead of {r10.get('window')} gives FID_k {_f(r10.get('fid_k'))} → "
                       f"{_f(r20.get('fid_k'))} ({d}) for {_f(r10.get('tick_ms_p50'), 1)} → {_f(r20.get('tick_ms_p50'), 1)} "
                       f"ms per tick and {r10.get('latency_frames')} → {r20.get('latency_frames')} frames of latency; the "
                       f"paper's more-steps point (100) gives FID_k 18.87 → 17.58 at 26.26 → 261.91 ms per frame.")
    if r5 is not None and r10 is not None and r5.get("tick_ms_p50") and r10.get("tick_ms_p50"):
        ratio = r10["tick_ms_p50"] / r5["tick_ms_p50"]
        how = ("so here the longer window costs latency, hardly compute" if ratio < 1.3 else
               f"and here compute still grows {ratio:.1f}× (more tokens attended)")
        out.append(f"Compute per tick is {_f(r5['tick_ms_p50'], 1)} ms at window {r5.get('window')} and "
                   f"{_f(r10['tick_ms_p50'], 1)} ms at window {r10.get('window')} here (CPU, p50), where the paper "
                   f"reports 14.02 and 26.26 ms per frame for 5 and 10 steps (GPU). This engine runs one denoiser "
                   f"pass over the whole window per tick whatever its length, {how}; latency is "
                   f"{r5.get('latency_frames')} → {r10.get('latency_frames')} frames.")
    gt = _row(rows, "Reference", "Ground truth")
    ours = _row(rows, "Ours", "DiscoForcing")
    ar = _row(rows, "Baseline", "AR")
    floor = _row(rows, "Reference", "GT motion, shuffled music")
    if gt is not None and ours is not None:
        if gt.get("fid_k") is not None:
            txt = (f"The test split's own motion scores FID_k {_f(gt.get('fid_k'))} / FID_g {_f(gt.get('fid_g'))} against "
                   f"the train split, the value a model that dances like the data would get with this few clips, against "
                   f"{_f(ours.get('fid_k'))} / {_f(ours.get('fid_g'))} for the model. ")
        else:
            txt = "FID could not be computed (it needs at least two test clips). "
        txt += f"GT BAS is {_f(gt.get('bas'), 4)} here"
        if floor is not None and floor.get("bas") is not None:
            txt += f" ({_f(floor['bas'], 4)} with another clip's beats, the chance level)"
        txt += (f" and {_f(ours.get('bas'), 4)} for the model; the paper's GT has 0.237 on AIST++ and 0.201 on FineDance, "
                f"its model 0.244 and 0.225.")
        out.append(txt)
    if ar is not None and ours is not None:
        w = _dir_word(ar.get("fid_k"), ours.get("fid_k"), True)
        if w:
            out.append(f"Against the non-diffusion AR baseline, diffusion forcing {w.split(' ')[0]} FID_k from {_f(ar.get('fid_k'))} "
                       f"to {_f(ours.get('fid_k'))} and moves BAS from {_f(ar.get('bas'), 4)} to {_f(ours.get('bas'), 4)} "
                       f"(the paper has no such row; its autoregressive baseline FACT reaches FID_k 35.35 on AIST++).")
    if resp is not None:
        sc = resp["script"]
        ra = resp["realign_beats"]
        n = resp["n_trials"]
        al = (f"needs {ra['mean']:.1f} beats on average (median {ra['median']:.1f}) to re-align with it"
              + (f", and never re-aligns in {ra['n_never']}" if ra["n_never"] else "")
              if ra["mean"] is not None else "never re-aligns with it within the part")
        out.append(f"The paper shows responsiveness to mutes and transitions qualitatively (its demonstration figure) "
                   f"and reports no number for it. Here, over {n} scripted "
                   f"trial{'s' if n != 1 else ''}, after a mute the dancer {_secs(resp['stop_s'], 'settle', 'below 10% of its dancing speed', sc['mute_s'])}; "
                   f"after the music resumes it {_secs(resp['restart_s'], 'dance', 'again (above 50%)', sc['resume_s'])}; "
                   f"after the switch to a track of another tempo it {al}. Times are music time; "
                   f"without the studio's audio delay a listener sees {resp['latency_s'] * 1000:.0f} ms more.")
    if lh is not None and lh["blocks"]:
        b0, b1 = lh["blocks"][0], lh["blocks"][-1]
        expl = sum(b["exploded"] for b in lh["blocks"])
        low = min(lh["blocks"], key=lambda b: b["root_height_mean"])
        travel = max(b["root_radius_max"] for b in lh["blocks"])
        out.append(f"Over the {lh['minutes']:g}-minute session the mean joint speed goes from {_f(b0['speed_mean'], 3)} to "
                   f"{_f(b1['speed_mean'], 3)} m/s between the first and the last block, the frames within the body "
                   f"limits from {_f(b0['pct_within_limits'], 1)}% to {_f(b1['pct_within_limits'], 1)}%, the frozen "
                   f"share from {_f(b0['frozen_pct'], 1)}% to {_f(b1['frozen_pct'], 1)}%, and {expl} block(s) exploded. "
                   f"The lowest block-mean pelvis height is {_f(low['root_height_mean'], 3)} m (block {low['block']}; "
                   f"block 1: {_f(b0['root_height_mean'], 3)} m) and the root travels at most {_f(travel, 2)} m from "
                   "where the session started.")
    return "\n\n".join(out)


# ----------------------------------------------------------------------------------- README
def _responsiveness_md(resp: dict) -> str:
    head = ["trial", "track A (bpm)", "track B (bpm)", "dancing level (% of the corpus dancer's)", "stop after mute (s)",
            "muted speed, last 1 s (% of dancing)", "muted speed (m/s)",
            "restart after resume (s)", "beats to re-align", "chance (half-beat grid)", "re-align (s)",
            "BAS before switch", "BAS after switch"]

    def pct(x):
        return _f(None if x is None else 100.0 * x, 0)

    body = [[str(t["trial"]), f"{t['track_a']} ({t['bpm_a']:.0f})", f"{t['track_b']} ({t['bpm_b']:.0f})",
             pct(t.get("dancing_level_over_gt")), _f(t["stop_s"]), pct(t.get("muted_speed_ratio")),
             _f(t.get("muted_speed_mps"), 3), _f(t["restart_s"]), _f(t["realign_beats"]),
             _f(t.get("realign_beats_antiphase")), _f(t["realign_s"]),
             _f(t["bas_before"], 3), _f(t["bas_after"], 3)] for t in resp["trials"]]
    empty = {"mean": None, "median": None, "n_never": 0}
    anti = resp.get("realign_beats_antiphase", empty)
    muted = [t.get("muted_speed_ratio") for t in resp["trials"] if t.get("muted_speed_ratio") is not None]
    for stat in ("mean", "median"):
        m = (np.mean(muted) if stat == "mean" else np.median(muted)) if muted else None
        lv = resp.get("dancing_level_over_gt", empty)[stat]
        body.append([f"**{stat}**", "", "", pct(lv), _f(resp["stop_s"][stat], 2), pct(m), "", _f(resp["restart_s"][stat], 2),
                     _f(resp["realign_beats"][stat], 1), _f(anti[stat], 1), _f(resp["realign_s"][stat], 2),
                     _f(resp["bas_before"][stat], 3), _f(resp["bas_after"][stat], 3)])
    body.append(["**never**", "", "", "", str(resp["stop_s"]["n_never"]), "", "", str(resp["restart_s"]["n_never"]),
                 str(resp["realign_beats"]["n_never"]), str(anti["n_never"]), str(resp["realign_s"]["n_never"]), "", ""])
    return _table(head, body)


def _long_md(lh: dict) -> str:
    head = ["block", "minutes", "root height (m)", "joint speed (m/s)", "foot skating", "% within body limits",
            "% within joint limits", "joint most often out", "floor penetration %", "lowest joint (m)", "travel max (m)",
            "BAS", "frozen %", "max joint–root (m)", "exploded", "tick ms p50 / p99"]
    body = [[str(b["block"]), f"{b['start_s'] / 60:.1f}–{b['end_s'] / 60:.1f}", _f(b["root_height_mean"], 3),
             _f(b["speed_mean"], 3), _f(b["foot_skating"], 3), _f(b["pct_within_limits"], 1),
             _f(b.get("pct_within_joint_limits"), 1), b.get("worst_joint") or "–",
             _f(b["floor_penetration_pct"], 1), _f(b["min_joint_height"], 3), _f(b.get("root_radius_max"), 2),
             _f(b["bas"], 3), _f(b["frozen_pct"], 1), _f(b["max_joint_from_root_m"], 2), _f(b["exploded"]),
             f"{_f(b['tick_ms_p50'], 1)} / {_f(b['tick_ms_p99'], 1)}"] for b in lh["blocks"]]
    return _table(head, body)


def write_readme(res: dict, out: Path) -> Path:
    rows = res["ablations"]["rows"]
    main_rows = [r for r in rows if r["group"] in ("Reference", "Ours", "Baseline", "Checkpoint")]
    abl_rows = [r for r in rows if r["group"] in ("Music encoder", "Guidance", "Denoising steps")]
    s = res["settings"]
    resp, lh = res.get("responsiveness"), res.get("long_horizon")
    lines = [
        "# DiscoForcing: streaming evaluation report",
        "",
        f"Generated {res['created']} by\n\n```\n{res['command']}\n```\n",
        *[f"{', '.join(r['sections']).replace('_', ' ').capitalize()} re-measured {r['created']} by\n\n```\n{r['command']}\n```\n"
          + f"(torch threads {r['machine']['threads']}, 1-min load average {_f(r['machine']['load_avg_start'], 1)} at the start, "
          f"{r['runtime_s']['total'] / 60:.1f} min; the other sections are the first run's.)\n"
          for r in res.get("refreshed", [])],
        f"Checkpoint `{res['checkpoint']}`; corpus `{res['corpus']['dir']}` (source: {res['corpus']['source']}, "
        f"{res['corpus']['n_test_used']} of {res['corpus']['n_test']} test clips with audio"
        + (f", each cut to {s['seconds_cap']:g} s" if s.get("seconds_cap") else "") + "); FID reference: the "
        f"{res['ablations']['reference_split']} split ({res['corpus']['n_reference']} clips); feature protocol "
        f"`{res['ablations']['protocol']}`. Machine: {res['machine']['cores']} CPU cores, torch threads "
        f"{res['machine']['threads']}, {res['machine']['device']}, 1-min load average {_f(res['machine']['load_avg_start'], 1)} at "
        f"the start and {_f(res['machine']['load_avg_end'], 1)} at the end (tick times are wall clock: a load above the "
        f"core count inflates them). Wall time {res['runtime_s']['total'] / 60:.1f} min.",
    ]
    if res.get("quick"):
        lines += ["", "> **Quick smoke run** (`--quick`): two 1.5-second clips, one 5-second responsiveness trial and a 6-second long session. The numbers "
                      "below only show that the pipeline runs; they measure nothing."]
    lines += [
        "",
        "## How the numbers are made",
        "",
        "- Every clip is generated by the live engine (`core.engine.Engine.tick`, the studio's code path) on a "
        "virtual clock: one tick per 30 Hz music frame, the audio up to the playhead only (no lookahead beyond the "
        "declared latency), from the rest pose, clip *i* with seed `seed + i` in every row.",
        "- Metrics are the field's (`core.eval.evaluate.evaluate_dirs`): FID<sub>k</sub>/FID<sub>g</sub> and diversity "
        "on AIST++ kinetic/geometric features (Bailando), BAS against the clip's annotated music beats (copied from the "
        "GT clip), FSR (Lodge), PFC (EDGE). Div → means closer to the GT row is better (the paper's →).",
        "- tick ms = wall time of one engine tick (music encoding + one sampler step + decode + FK) on this CPU, the "
        "analogue of the paper's ms/frame; latency frames = the engine's algorithmic delay (the window length).",
        "",
        "## Music-to-dance on the test split",
        "",
        "Layout of the paper's Tables 1–2. *GT motion, shuffled music* scores the GT test motion against another "
        "test clip's beats: the BAS that motion unrelated to the music gets (chance level).",
        "",
        metrics_table(main_rows, with_group=False),
        "",
        "## Ablations",
        "",
        "Layout of the paper's ablation table; <u>underlined</u> = the shipped setting. Rows that share a setting "
        "(VQ-PAE = TG = 10 steps) are one run, as in the paper.",
        "",
        metrics_table(abl_rows, with_group=True),
        "",
    ]
    if (out / "latency_vs_steps.png").exists():
        lines += ["![latency vs steps](latency_vs_steps.png)", "",
                  "Left: compute per tick and the algorithmic latency against the window length (the number of "
                  "denoising steps each token receives). Right: FID<sub>k</sub> and BAS at each window.", ""]
    if resp is not None:
        sc = resp["script"]
        lines += [
            "## Responsiveness: mute, resume, tempo switch",
            "",
            f"Scripted sessions on test tracks: track A for {sc['play_s']:g} s, muted for {sc['mute_s']:g} s, A again "
            f"for {sc['resume_s']:g} s, then an abrupt switch to a track B with a different tempo for {sc['switch_s']:g} s. "
            "*Stop*: seconds after the mute until the mean joint speed stays below 10% of the dancing level (median "
            "speed over the second half of the first play) for 0.25 s. *Restart*: seconds after the resume until it "
            "stays above 50% of that level. *Re-align*: B's annotated beats (placed at the switch) that pass before "
            "three consecutive motion beats each lie within ±3 frames of one of them (half time counts); *chance*: the "
            "same count against B's beats shifted by half a beat. Times are music time (what the studio "
            f"shows with its audio delayed by the latency); a live input adds {resp['latency_s'] * 1000:.0f} ms. "
            "*never* = did not happen within the part.",
            "",
            _responsiveness_md(resp),
            "",
            "![reaction curves](reaction_curves.png)",
            "",
        ]
        if resp.get("warnings"):
            lines += ["Warnings: " + "; ".join(resp["warnings"]), ""]
        if (out / "transition_poses.png").exists():
            lines += ["Poses of trial 0 around each transition (side view, every 6 frames over ±1.5 s):", "",
                      "![transition poses](transition_poses.png)", ""]
    if lh is not None:
        lines += [
            "## Long horizon",
            "",
            f"One continuous {lh['minutes']:g}-minute session over the test tracks in turn, a switch every "
            f"{lh['switch_s']:g} s ({lh['n_switches']} switch{'es' if lh['n_switches'] != 1 else ''}), seed {lh['seed']}, blocks of {lh['block_minutes']:g} min. "
            "Within body limits: pelvis 0.4–1.4 m, mean joint speed ≤ 6 m/s, no joint > 5 cm under the floor "
            "(`core.eval.streaming.DEFAULT_LIMITS`) and every joint inside its range of motion (joint limits: "
            "`JOINT_ANGLE_LIMITS_DEG`, largest rotation from the T-pose per joint, no knee or elbow bent backwards by "
            "more than 15°; the corpus's 109 k frames are all inside). Travel: the root's largest horizontal distance "
            "from where the session started (reported, not a limit). Floor penetration: frames with a joint > 2 cm under "
            "the floor. Frozen: frames with music whose speed is < 10% of block 1's median. Exploded: a joint > 1.5 m "
            f"from the pelvis. Whole session: tick {_f(lh['tick_ms_p50'], 1)} ms p50 / {_f(lh['tick_ms_p99'], 1)} ms p99 "
            f"(real-time factor {_f(lh['rtf'], 2)}), {lh['n_errors']} engine errors.",
            "",
            _long_md(lh),
            "",
            "![long horizon](long_horizon.png)",
            "",
        ]
    lines += ["## How this relates to the paper", "", res["comparison"], ""]
    warn = sorted({w for r in rows for w in r.get("warnings", [])})
    if warn:
        lines += ["## Warnings from the metrics", ""] + [f"- {w}" for w in warn[:30]] + [""]
    lines += ["All numbers, per-trial values and curves: [`results.json`](results.json).", ""]
    path = out / "README.md"
    path.write_text("\n".join(lines))
    return path


# ----------------------------------------------------------------------------------- the report
def default_command(checkpoint, data, out, quick, minutes, ablation_checkpoints, seed, refresh=None) -> str:
    cmd = ["discoforcing", "eval", "report"]
    if checkpoint is not None:
        cmd += ["--checkpoint", str(checkpoint)]
    cmd += ["--data", str(data), "--out", str(out)]
    if quick:
        cmd.append("--quick")
    elif minutes != 30.0:
        cmd += ["--minutes", f"{minutes:g}"]
    for k, v in (ablation_checkpoints or {}).items():
        cmd += ["--ablation-checkpoint", f"{k}={v}"]
    if seed:
        cmd += ["--seed", str(seed)]
    for sec in refresh or ():
        cmd += ["--refresh", sec]
    return shlex.join(cmd)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.floating, float)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    return o


def run_report(checkpoint=None, data: str | Path = "data", out: str | Path = "docs/report", quick: bool = False,
               minutes: float | None = None, ablation_checkpoints: dict[str, Any] | None = None, seed: int = 0,
               controls: Controls | None = None, settings: ReportSettings | None = None,
               work_dir: str | Path | None = None, command: str | None = None, protocol: str | None = None,
               threads: int | None = 1, verbose: bool = True, refresh: Sequence[str] | None = None) -> dict[str, Any]:
    """Run everything and write the report into ``out``; returns the results dict (also in
    ``out/results.json``). ``minutes`` overrides the long-horizon length (default 30).

    ``refresh``: names from ``SECTIONS``; re-run only those, with ``settings``' values for them,
    and keep the rest of the report already in ``out`` (see the module doc).

    ``threads``: torch threads for the run (default 1; None keeps torch's setting). On a shared
    2-core machine two threads that must meet at every op wait for each other: a tiny model's
    tick went from 8 ms to 280 ms under load. One thread gives stable, per-stream tick times."""
    import torch

    old_threads = torch.get_num_threads()
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        torch.set_num_threads(int(threads))
    try:
        return _run_report(checkpoint, data, out, quick, minutes, ablation_checkpoints, seed, controls, settings,
                           work_dir, command, protocol, verbose, refresh)
    finally:
        torch.set_num_threads(old_threads)


def _checkpoint_dir(checkpoint) -> Path | None:
    from core.model.bundle import DEFAULT_CHECKPOINT_DIR

    if checkpoint is None:
        return DEFAULT_CHECKPOINT_DIR
    if hasattr(checkpoint, "vae"):  # a Bundle
        return Path(checkpoint.checkpoint_dir) if checkpoint.checkpoint_dir is not None else None
    return Path(checkpoint)


def _previous_report(out: Path, refresh: Sequence[str], checkpoint, quick: bool, digest: str | None) -> dict[str, Any]:
    """The results.json a refresh keeps its other sections from, after checking that it is a
    report of the same checkpoint (same files) and kind (quick or not)."""
    bad = [x for x in refresh if x not in SECTIONS]
    if bad or not refresh:
        raise ValueError(f"refresh: unknown or no section(s) {bad or list(refresh)}; choose from {', '.join(SECTIONS)}")
    path = out / "results.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no report to refresh (run `discoforcing eval report` without --refresh first)")
    try:
        prev = json.loads(path.read_text())
        missing = [k for k in ("checkpoint", "settings", "ablations", "corpus", "command", "created") if k not in prev]
    except (json.JSONDecodeError, TypeError) as e:
        raise ValueError(f"{path}: not a report's results.json ({e})") from None
    if missing:
        raise ValueError(f"{path}: not a report's results.json (no {', '.join(missing)})")
    if prev["checkpoint"] != checkpoint_name(checkpoint):
        raise ValueError(f"{path} reports checkpoint {prev['checkpoint']!r}, not {checkpoint_name(checkpoint)!r}: "
                         "refresh it with the same --checkpoint, or make a new report")
    if bool(prev.get("quick")) != bool(quick):
        raise ValueError(f"{path} is {'a' if prev.get('quick') else 'not a'} --quick report: refresh it the same way")
    # the newest digest on record: a refresh of a report made before digests were kept records its own
    old = next((r.get("checkpoint_digest") for r in reversed(prev.get("refreshed", [])) if r.get("checkpoint_digest")),
               prev.get("checkpoint_digest"))
    if old is not None and digest is not None and old != digest:
        raise ValueError(f"the files of {prev['checkpoint']!r} changed since {path} was made ({old} -> {digest}): "
                         "its kept sections would measure other weights; make a new report")
    return prev


def _settings_from(d: dict) -> ReportSettings:
    known = {f.name for f in dataclasses.fields(ReportSettings)}
    d = {k: v for k, v in d.items() if k in known}
    if isinstance(d.get("script"), dict):
        d["script"] = Script(**d["script"])
    if d.get("windows") is not None:
        d["windows"] = tuple(d["windows"])
    return ReportSettings(**d)


def _run_report(checkpoint, data, out, quick, minutes, ablation_checkpoints, seed, controls, settings, work_dir,
                command, protocol, verbose, refresh=None) -> dict[str, Any]:
    from core.eval.ablations import base_controls, run_ablations

    t_start = time.perf_counter()
    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    st = settings or (quick_settings() if quick else ReportSettings())
    if minutes is not None:
        if minutes <= 0:
            raise ValueError(f"--minutes must be positive, got {minutes}")
        st = dataclasses.replace(st, minutes=float(minutes), block_minutes=min(st.block_minutes, float(minutes)))
    data = Path(data)
    index = read_index(data)
    test = corpus_clips(data, "test")  # clear errors before any model is loaded
    out = Path(out)
    ck_dir = _checkpoint_dir(checkpoint)
    digest = checkpoint_digest(ck_dir) if ck_dir is not None and ck_dir.is_dir() else None
    prev = _previous_report(out, refresh, checkpoint, quick, digest) if refresh is not None else None
    todo = set(SECTIONS) if prev is None else set(refresh)
    if prev is not None:  # kept sections keep the settings they were measured with
        kept = _settings_from(prev["settings"])
        st = dataclasses.replace(kept, **{k: getattr(st, k) for sec in todo for k in SECTION_SETTINGS[sec]})
    out.mkdir(parents=True, exist_ok=True)
    work = Path(work_dir) if work_dir is not None else None  # the ablations' clips; a temp dir unless given
    bundle = resolve_bundle(checkpoint)
    extra = {k: resolve_bundle(v) for k, v in (ablation_checkpoints or {}).items()}
    base = base_controls(bundle, controls)
    times: dict[str, float] = {}
    figs = dict(prev.get("figures") or {}) if prev is not None else {}

    if "ablations" in todo:
        t = time.perf_counter()
        work = work or Path(tempfile.mkdtemp(prefix="discoforcing-report-"))
        abl = run_ablations({"main": bundle, **extra}, data, work, controls=base, max_clips=st.max_clips,
                            seconds_cap=st.seconds_cap, seed=seed, windows=st.windows, protocol=protocol,
                            verbose=verbose)
        times["protocol_and_ablations"] = time.perf_counter() - t
        p = plot_latency_vs_steps(abl["rows"], out / "latency_vs_steps.png")
        if p:
            figs["latency_vs_steps"] = p.name
    else:
        abl = prev["ablations"]

    if "responsiveness" in todo:
        t = time.perf_counter()
        resp = responsiveness(bundle, data, base, n_trials=st.n_trials, seed=seed, script=st.script,
                                return_joints=True, verbose=verbose)
        times["responsiveness"] = time.perf_counter() - t
        joints0 = resp.pop("joints")[0]
        figs["reaction_curves"] = plot_reaction_curves(resp, out / "reaction_curves.png").name
        figs["transition_poses"] = plot_pose_strips(joints0, resp["events_frames"], out / "transition_poses.png").name
    else:
        resp = prev.get("responsiveness")

    if "long_horizon" in todo:
        t = time.perf_counter()
        lh = long_horizon(bundle, data, minutes=st.minutes, block_minutes=st.block_minutes, switch_s=st.switch_s,
                            controls=base, seed=seed, verbose=verbose)
        times["long_horizon"] = time.perf_counter() - t
        figs["long_horizon"] = plot_long_horizon(lh, out / "long_horizon.png").name
    else:
        lh = prev.get("long_horizon")

    import torch

    now = _dt.datetime.now().isoformat(timespec="seconds")
    machine = {"cores": os.cpu_count(), "threads": torch.get_num_threads(), "device": "cpu",
               "load_avg_start": load_start, "load_avg_end": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
               "cpu": platform.processor() or platform.machine(), "python": platform.python_version(),
               "torch": torch.__version__}
    this_command = command or default_command(checkpoint if not hasattr(checkpoint, "vae") else None, data, out,
                                              quick, st.minutes, {k: str(v) for k, v in (ablation_checkpoints or {}).items()},
                                              seed, refresh)
    if prev is None:
        ref_n = len(list(Path(abl["reference_dir"]).glob("*.npz")))
        res: dict[str, Any] = {
            "command": this_command, "created": now, "quick": bool(quick),
            "checkpoint": checkpoint_name(checkpoint), "checkpoint_digest": digest,
            "ablation_checkpoints": {k: checkpoint_name(v) for k, v in (ablation_checkpoints or {}).items()},
            "corpus": {"dir": str(data), "source": index.get("source", "?"), "n_test": len(test),
                       "n_test_used": min(len(test), st.max_clips or len(test)), "n_reference": ref_n},
            "seed": seed, "controls": dataclasses.asdict(base), "machine": machine, "work_dir": str(work),
            "paper": {"aist_ablation": PAPER_AIST_ABLATION, "finedance": PAPER_FINEDANCE},
        }
    else:
        res = dict(prev)
        res["refreshed"] = list(prev.get("refreshed", [])) + [
            {"sections": [x for x in SECTIONS if x in todo], "command": this_command, "created": now,
             "checkpoint_digest": digest, "seed": seed, "controls": dataclasses.asdict(base), "machine": machine}]
        if "ablations" in todo:  # the rows' clips, and the corpus they were scored on, are the new run's
            res["work_dir"] = str(work)
            res["corpus"] = {**prev["corpus"], "n_test_used": min(len(test), st.max_clips or len(test)),
                             "n_reference": len(list(Path(abl["reference_dir"]).glob("*.npz")))}
    res.update({"settings": _jsonable(dataclasses.asdict(st)), "ablations": abl, "responsiveness": resp,
                "long_horizon": lh, "figures": figs})
    res["comparison"] = comparison_paragraph(abl["rows"], resp, lh, str(index.get("source", "?")), res["corpus"]["n_test_used"])
    times["total"] = time.perf_counter() - t_start
    if prev is None:
        res["runtime_s"] = times
    else:
        res["refreshed"][-1]["runtime_s"] = times
    res = _jsonable(res)
    write_readme(res, out)
    (out / "results.json").write_text(json.dumps(res, indent=1))
    return res
