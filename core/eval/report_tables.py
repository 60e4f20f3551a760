"""The report's Markdown: number formatting and its tables (metrics, responsiveness trials,
long-horizon blocks)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from core.timebase import FPS

COLUMNS = (("fid_k", "FID<sub>k</sub>↓", 2), ("fid_g", "FID<sub>g</sub>↓", 2), ("div_k", "Div<sub>k</sub>→", 2),
           ("div_g", "Div<sub>g</sub>→", 2), ("bas", "BAS↑", 4), ("fsr", "FSR↓", 3), ("pfc", "PFC↓", 2))

def fmt(v, nd: int = 2) -> str:
    """A table cell: "–" for None / NaN / inf, yes / no, integers as is, floats to ``nd`` places."""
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


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _metric_cells(r: dict) -> list[str]:
    cells = [fmt(r.get(k), nd) for k, _, nd in COLUMNS]
    tick = r.get("tick_ms_p50")
    cells.append(fmt(tick, 1) if tick is not None else "–")
    lf = r.get("latency_frames")
    cells.append(f"{int(lf)} ({lf * 1000 / FPS:.0f} ms)" if lf is not None and lf >= 0 else "–")
    return cells


def metrics_table(rows: Sequence[dict], with_group: bool) -> str:
    head = (["Class"] if with_group else []) + ["Setting"] + [h for _, h, _ in COLUMNS] + ["tick ms (p50)", "latency frames"]
    body = []
    for r in rows:
        name = f"<u>{r['setting']}</u>" if r.get("chosen") and with_group else r["setting"]
        body.append(([r["group"]] if with_group else []) + [name] + _metric_cells(r))
    return md_table(head, body)


def responsiveness_table(resp: dict) -> str:
    """One row per responsiveness trial, then the mean, median and "never" counts."""
    head = ["trial", "track A (bpm)", "track B (bpm)", "dancing level (% of the corpus dancer's)", "stop after mute (s)",
            "muted speed, last 1 s (% of dancing)", "muted speed (m/s)",
            "restart after resume (s)", "beats to re-align", "chance (half-beat grid)", "re-align (s)",
            "BAS before switch", "BAS after switch"]

    def pct(x):
        return fmt(None if x is None else 100.0 * x, 0)

    body = [[str(t["trial"]), f"{t['track_a']} ({t['bpm_a']:.0f})", f"{t['track_b']} ({t['bpm_b']:.0f})",
             pct(t.get("dancing_level_over_gt")), fmt(t["stop_s"]), pct(t.get("muted_speed_ratio")),
             fmt(t.get("muted_speed_mps"), 3), fmt(t["restart_s"]), fmt(t["realign_beats"]),
             fmt(t.get("realign_beats_antiphase")), fmt(t["realign_s"]),
             fmt(t["bas_before"], 3), fmt(t["bas_after"], 3)] for t in resp["trials"]]
    empty = {"mean": None, "median": None, "n_never": 0}
    anti = resp.get("realign_beats_antiphase", empty)
    muted = [t.get("muted_speed_ratio") for t in resp["trials"] if t.get("muted_speed_ratio") is not None]
    for stat in ("mean", "median"):
        m = (np.mean(muted) if stat == "mean" else np.median(muted)) if muted else None
        lv = resp.get("dancing_level_over_gt", empty)[stat]
        body.append([f"**{stat}**", "", "", pct(lv), fmt(resp["stop_s"][stat], 2), pct(m), "", fmt(resp["restart_s"][stat], 2),
                     fmt(resp["realign_beats"][stat], 1), fmt(anti[stat], 1), fmt(resp["realign_s"][stat], 2),
                     fmt(resp["bas_before"][stat], 3), fmt(resp["bas_after"][stat], 3)])
    body.append(["**never**", "", "", "", str(resp["stop_s"]["n_never"]), "", "", str(resp["restart_s"]["n_never"]),
                 str(resp["realign_beats"]["n_never"]), str(anti["n_never"]), str(resp["realign_s"]["n_never"]), "", ""])
    return md_table(head, body)


def long_horizon_table(lh: dict) -> str:
    """One row per block of the long session."""
    head = ["block", "minutes", "root height (m)", "joint speed (m/s)", "foot skating", "% within body limits",
            "% within joint limits", "joint most often out", "floor penetration %", "lowest joint (m)", "travel max (m)",
            "BAS", "frozen %", "max joint–root (m)", "exploded", "tick ms p50 / p99"]
    body = [[str(b["block"]), f"{b['start_s'] / 60:.1f}–{b['end_s'] / 60:.1f}", fmt(b["root_height_mean"], 3),
             fmt(b["speed_mean"], 3), fmt(b["foot_skating"], 3), fmt(b["pct_within_limits"], 1),
             fmt(b.get("pct_within_joint_limits"), 1), b.get("worst_joint") or "–",
             fmt(b["floor_penetration_pct"], 1), fmt(b["min_joint_height"], 3), fmt(b.get("root_radius_max"), 2),
             fmt(b["bas"], 3), fmt(b["frozen_pct"], 1), fmt(b["max_joint_from_root_m"], 2), fmt(b["exploded"]),
             f"{fmt(b['tick_ms_p50'], 1)} / {fmt(b['tick_ms_p99'], 1)}"] for b in lh["blocks"]]
    return md_table(head, body)
