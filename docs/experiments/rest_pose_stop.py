"""Coming to rest after a mute, with the body easing into standing at ease (docs/experiments/rest-pose.md).

12 trials on the demo tracks (the shipped checkpoint, the studio's default controls, seeds 0-11):
8 s of a track, 3 s muted, 3 s of the track again. Per trial: seconds from the mute until mean
joint speed stays below 10 % of the dancing level for 0.25 s (``core.eval.streaming.reaction_time``,
the responsiveness protocol's definition; the level is the median speed over the second half of
the first play), seconds from the return until it stays above 50 %, and the pose at the end of
the mute (wrists below shoulders, the two ankles' heights, the pelvis between the ankles).

    python docs/experiments/rest_pose_stop.py > docs/experiments/rest_pose_stop.json
"""
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from core.audio.clock import VirtualClock  # noqa: E402
from core.audio.sources import FileSource  # noqa: E402
from core.engine import Engine, default_controls  # noqa: E402
from core.eval.streaming import mean_joint_speed, reaction_time  # noqa: E402
from core.generate import generate, schedule_events  # noqa: E402
from core.model.bundle import load_bundle  # noqa: E402
from core.motion.skeleton import JOINT_INDEX as J  # noqa: E402
from core.timebase import FPS  # noqa: E402

PLAY, MUTE, BACK = 8.0, 3.0, 3.0


def main() -> None:
    import torch

    torch.set_num_threads(1)
    bundle = load_bundle(ROOT / "assets" / "checkpoints" / "default")
    tracks = sorted(p for p in (ROOT / "assets" / "demo").glob("*.ogg") if p.stem != "silent_gaps")
    trials = []
    for k in range(12):
        eng = Engine(bundle, clock=VirtualClock(), controls=default_controls(bundle, seed=k))
        events = schedule_events(1, [], [(PLAY, PLAY + MUTE)])
        frames, _ = generate(eng, [FileSource(tracks[k % len(tracks)])], PLAY + MUTE + BACK, events)
        j = np.stack([f.joints for f in frames]).astype(np.float64)
        speed = mean_joint_speed(j)
        m, r = int(PLAY * FPS), int((PLAY + MUTE) * FPS)
        level = float(np.median(speed[m // 2:m]))
        stop = reaction_time(speed[:r], m, "stop", level=level, thresh=0.1)
        start = reaction_time(speed, r, "start", level=level, thresh=0.5)
        p = j[r - 1]
        a, b, c = p[J["left_ankle"], [0, 2]], p[J["right_ankle"], [0, 2]], p[0, [0, 2]]
        trials.append({"track": tracks[k % len(tracks)].stem, "seed": k, "dancing_level_mps": round(level, 4),
                       "stop_s": None if stop is None else round(stop / FPS, 3),
                       "restart_s": None if start is None else round(start / FPS, 3),
                       "muted_speed_mps": round(float(np.median(speed[r - FPS:r])), 4),
                       "wrist_below_shoulder_m": round(float(min(p[J["left_shoulder"], 1] - p[J["left_wrist"], 1],
                                                                 p[J["right_shoulder"], 1] - p[J["right_wrist"], 1])), 3),
                       "ankle_height_diff_m": round(float(abs(p[J["left_ankle"], 1] - p[J["right_ankle"], 1])), 4),
                       "pelvis_between_ankles": round(float(np.dot(c - a, b - a) / np.dot(b - a, b - a)), 3)})
    stops = [t["stop_s"] for t in trials if t["stop_s"] is not None]
    starts = [t["restart_s"] for t in trials if t["restart_s"] is not None]
    out = {"trials": trials, "stop_within_1s": sum(s <= 1.0 for s in stops), "stop_s_median": float(np.median(stops)),
           "restart_within_1s": sum(s <= 1.0 for s in starts), "restart_s_median": float(np.median(starts)),
           "n": len(trials)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
