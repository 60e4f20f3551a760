"""How the causal tracker's beats (``import-music --dance-beats tracker``) differ from librosa's
offline beats on the recorded training clips: the share of clips where the tracker's median
beat period is within 4 % of librosa's, and there the median phase of its beats on librosa's
grid (in beats). Run from the repository root on a corpus imported with ``--dance-beats tracker``:

    PYTHONPATH=. python docs/experiments/tracker_beats_vs_librosa.py [CORPUS]

(default data/corpus_tb). docs/experiments/recorded_music.md quotes it.
"""
import json
import sys
from pathlib import Path

import numpy as np


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "data/corpus_tb")
    idx = json.loads((root / "index.json").read_text())
    ratios, offsets = [], []
    for c in idx["clips"]:
        if c.get("dance_beats") != "tracker" or not c.get("beat") or c["split"] not in ("train", "val"):
            continue
        z = np.load(root / c["motion"])
        tb, ob = z["beat_times"], z["offline_beat_times"]
        if len(tb) < 8 or len(ob) < 8:
            continue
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
                      "same_level_abs_phase_offset_max_beats": round(float(off.max()), 3)}))


if __name__ == "__main__":
    main()
