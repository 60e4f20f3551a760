"""How the causal tracker's beats (``import-music --dance-beats tracker``) differ from librosa's
offline beats on the recorded training clips: the share of clips where the tracker's median
beat period is within 4 % of librosa's, and there the median phase of its beats on librosa's
grid (in beats); and how even each grid's intervals are (the share under three quarters of the
median of their nine neighbours, and the share more than 10 % off it) for the tracker's beats,
the same beats on a steady grid (``--dance-beats steady``, ``steady_beat_grid``) and librosa's,
with how far the steady grid moves the tracker's beats. Run from the repository root on a corpus imported with ``--dance-beats tracker``:

    PYTHONPATH=. python docs/experiments/tracker_beats_vs_librosa.py [CORPUS]

(default data/corpus_tb). docs/experiments/recorded_music.md quotes it.
"""
import json
import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

from core.data.music_analysis import steady_beat_grid


def evenness(grids: list[np.ndarray]) -> dict[str, float]:
    r = np.concatenate([np.diff(b) / median_filter(np.diff(b), size=9, mode="nearest") for b in grids if len(b) > 9])
    return {"intervals": int(len(r)), "under_0.75_share": round(float(np.mean(r < 0.75)), 4),
            "off_10pct_share": round(float(np.mean(np.abs(r - 1) > 0.1)), 4)}


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "data/corpus_tb")
    idx = json.loads((root / "index.json").read_text())
    ratios, offsets = [], []
    grids: dict[str, list[np.ndarray]] = {"tracker": [], "steady": [], "librosa": []}
    moved = []
    for c in idx["clips"]:
        if c.get("dance_beats") != "tracker" or not c.get("beat") or c["split"] not in ("train", "val"):
            continue
        z = np.load(root / c["motion"])
        tb, ob = z["beat_times"], z["offline_beat_times"]
        if len(tb) < 8 or len(ob) < 8:
            continue
        sb = steady_beat_grid(tb)
        grids["tracker"].append(tb), grids["steady"].append(sb), grids["librosa"].append(ob)
        moved.append(np.abs(sb - tb) / np.r_[np.diff(tb), np.diff(tb)[-1:]])
        r = float(np.median(np.diff(tb)) / np.median(np.diff(ob)))
        ratios.append(r)
        if abs(r - 1) < 0.04:
            i = np.searchsorted(ob, tb)
            ok = (i > 0) & (i < len(ob))
            ph = (tb[ok] - ob[i[ok] - 1]) / (ob[i[ok]] - ob[i[ok] - 1])
            offsets.append(float(np.median((ph + 0.5) % 1.0 - 0.5)))
    off = np.abs(offsets)
    print(json.dumps({"clips": len(ratios), "same_level_share": round(float(np.mean(np.abs(np.subtract(ratios, 1)) < 0.04)), 3),
                      "period_ratio_q10_q50_q90": np.round(np.quantile(ratios, [0.1, 0.5, 0.9]), 3).tolist(),
                      "same_level_abs_phase_offset_median_beats": round(float(np.median(off)), 3),
                      "same_level_abs_phase_offset_max_beats": round(float(off.max()), 3),
                      "evenness": {k: evenness(v) for k, v in grids.items()},
                      "steady_moves_tracker_beats_q50_q90_beats": np.round(np.quantile(np.concatenate(moved), [0.5, 0.9]), 3).tolist()}))


if __name__ == "__main__":
    main()
