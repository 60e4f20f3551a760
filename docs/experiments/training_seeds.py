"""Two trainings of the shipped recipe, each with beat lock (the shipped stream) and without it
(the paper's stream): the timing targets of docs/experiments/training-seeds.md, measured in
one run. Run from the repository root:

    PYTHONPATH=. python docs/experiments/training_seeds.py OUT.json NAME=CHECKPOINT_DIR ...

Per checkpoint and stream: the report's protocol on the test split (6 clips x 20 s, seed 0:
BAS, its chance level against another clip's beats, the gain, hit depth, stop-on-beat, FID) and
its 12 scripted sessions (mute, return, switch) on the test split for sampling seeds 0 and 100.
"""
import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path

import torch

from core.engine import PAPER_STREAM, default_controls
from core.eval.ablations import base_controls
from core.eval.evaluate import evaluate_dirs
from core.eval.protocol import generate_split, link_reference, protocol_for
from core.eval.responsiveness import responsiveness
from core.model.bundle import load_bundle

# the synthesized corpus (`discoforcing data synth --out DIR --minutes 60 --seed 0`); a corpus with
# recorded songs appended would change the FID reference (its train split)
CORPUS = os.environ.get("CORPUS", "data/corpus")
torch.set_num_threads(int(os.environ.get("THREADS", "1")))
out_path = Path(sys.argv[1])
checkpoints = dict(a.split("=", 1) for a in sys.argv[2:])
work = Path(tempfile.mkdtemp(prefix="training-seeds-"))
ref_dir, _ = link_reference(CORPUS, "train", work / "reference")
protocol = protocol_for(CORPUS)
out = {"command": f"CORPUS={CORPUS} PYTHONPATH=. python docs/experiments/training_seeds.py OUT.json " + " ".join(sys.argv[2:]),
       "rows": {}}
for name, ck in checkpoints.items():
    bundle = load_bundle(ck)
    shipped = base_controls(bundle, default_controls(bundle))
    for stream, ctl in (("beat lock (shipped)", shipped),
                        ("paper's stream", dataclasses.replace(shipped, **PAPER_STREAM))):
        d = work / f"{name}_{stream[:5]}"
        generate_split(CORPUS, "test", d, bundle, ctl, max_clips=6, seconds_cap=20, seed=0)
        m = evaluate_dirs(d, ref_dir, protocol=protocol)
        row = {k: m.get(k) for k in ("bas", "bas_chance", "bas_gain", "hit_depth", "hit_depth_gt", "stop_on_beat",
                                      "stop_on_beat_gt", "fid_k", "fid_g")}
        for seed in (0, 100):
            r = responsiveness(bundle, CORPUS, ctl, n_trials=12, seed=seed, split="test")
            ra = r["realign_beats"]["per_trial"]
            row[f"sessions seed {seed}"] = {
                "stop_within_1s": sum(x is not None and x <= 1.0 for x in r["stop_s"]["per_trial"]),
                "restart_within_1s": sum(x is not None and x <= 1.0 for x in r["restart_s"]["per_trial"]),
                "realign_within_2": sum(x is not None and x <= 2 for x in ra),
                "realign_within_2_antiphase": sum(x is not None and x <= 2
                                                  for x in r["realign_beats_antiphase"]["per_trial"]),
                "realign_beats": ra}
        out["rows"][f"{name}, {stream}"] = row
        print(name, stream, json.dumps(row, default=float), flush=True)
        out_path.write_text(json.dumps(out, indent=1, default=float))
