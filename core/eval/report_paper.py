"""The paper's numbers and the report's paragraph that sets this run's numbers beside them
(``comparison_paragraph``: plain text generated from the measured numbers)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from core.eval.report_tables import fmt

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
        s = f"{name} {fmt(a, nd)} → {fmt(b, nd)} ({w})"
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
            out.append(f"A window of {r20.get('window')} instead of {r10.get('window')} gives FID_k {fmt(r10.get('fid_k'))} → "
                       f"{fmt(r20.get('fid_k'))} ({d}) for {fmt(r10.get('tick_ms_p50'), 1)} → {fmt(r20.get('tick_ms_p50'), 1)} "
                       f"ms per tick and {r10.get('latency_frames')} → {r20.get('latency_frames')} frames of latency; the "
                       f"paper's more-steps point (100) gives FID_k 18.87 → 17.58 at 26.26 → 261.91 ms per frame.")
    if r5 is not None and r10 is not None and r5.get("tick_ms_p50") and r10.get("tick_ms_p50"):
        ratio = r10["tick_ms_p50"] / r5["tick_ms_p50"]
        how = ("so here the longer window costs latency, hardly compute" if ratio < 1.3 else
               f"and here compute still grows {ratio:.1f}× (more tokens attended)")
        out.append(f"Compute per tick is {fmt(r5['tick_ms_p50'], 1)} ms at window {r5.get('window')} and "
                   f"{fmt(r10['tick_ms_p50'], 1)} ms at window {r10.get('window')} here (CPU, p50), where the paper "
                   f"reports 14.02 and 26.26 ms per frame for 5 and 10 steps (GPU). This engine runs one denoiser "
                   f"pass over the whole window per tick whatever its length, {how}; latency is "
                   f"{r5.get('latency_frames')} → {r10.get('latency_frames')} frames.")
    gt = _row(rows, "Reference", "Ground truth")
    ours = _row(rows, "Ours", "DiscoForcing")
    ar = _row(rows, "Baseline", "AR")
    floor = _row(rows, "Reference", "GT motion, shuffled music")
    if gt is not None and ours is not None:
        if gt.get("fid_k") is not None:
            txt = (f"The test split's own motion scores FID_k {fmt(gt.get('fid_k'))} / FID_g {fmt(gt.get('fid_g'))} against "
                   f"the train split, the value a model that dances like the data would get with this few clips, against "
                   f"{fmt(ours.get('fid_k'))} / {fmt(ours.get('fid_g'))} for the model. ")
        else:
            txt = "FID could not be computed (it needs at least two test clips). "
        txt += f"GT BAS is {fmt(gt.get('bas'), 4)} here"
        if floor is not None and floor.get("bas") is not None:
            txt += f" ({fmt(floor['bas'], 4)} with another clip's beats, the chance level)"
        txt += (f" and {fmt(ours.get('bas'), 4)} for the model; the paper's GT has 0.237 on AIST++ and 0.201 on FineDance, "
                f"its model 0.244 and 0.225.")
        out.append(txt)
    if ar is not None and ours is not None:
        w = _dir_word(ar.get("fid_k"), ours.get("fid_k"), True)
        if w:
            out.append(f"Against the non-diffusion AR baseline, diffusion forcing {w.split(' ')[0]} FID_k from {fmt(ar.get('fid_k'))} "
                       f"to {fmt(ours.get('fid_k'))} and moves BAS from {fmt(ar.get('bas'), 4)} to {fmt(ours.get('bas'), 4)} "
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
        out.append(f"Over the {lh['minutes']:g}-minute session the mean joint speed goes from {fmt(b0['speed_mean'], 3)} to "
                   f"{fmt(b1['speed_mean'], 3)} m/s between the first and the last block, the frames within the body "
                   f"limits from {fmt(b0['pct_within_limits'], 1)}% to {fmt(b1['pct_within_limits'], 1)}%, the frozen "
                   f"share from {fmt(b0['frozen_pct'], 1)}% to {fmt(b1['frozen_pct'], 1)}%, and {expl} block(s) exploded. "
                   f"The lowest block-mean pelvis height is {fmt(low['root_height_mean'], 3)} m (block {low['block']}; "
                   f"block 1: {fmt(b0['root_height_mean'], 3)} m) and the root travels at most {fmt(travel, 2)} m from "
                   "where the session started.")
    return "\n\n".join(out)
