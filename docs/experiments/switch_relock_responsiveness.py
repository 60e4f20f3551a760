"""Re-alignment after an abrupt track switch, with and without the beat tracker told of the
switch (docs/experiments/switch-relock.md): the report's responsiveness trials
(``core.eval.responsiveness``) on the shipped checkpoint and defaults, 12 trials per split
and sampling seed. "untold" is the engine before the switch notice (the tracker is never
told of a new song). Run from the repository root:

    PYTHONPATH=. python docs/experiments/switch_relock_responsiveness.py OUT.json [SPLIT ...]

With ``SETTLE=N`` in the environment, only "told" runs, its tracker adopting a new song's
tempo once N consecutive estimates agree (``BeatTracker(settle=N)``). With ``FRESH_GAIN=G``
only "told" runs, beat lock's clock taking gain G for the first seconds of the new song
(``BeatLockParams.fresh_gain``; ``none`` = the steady-state gain, as before the fresh mode).
``SEEDS=0,100`` (the default) picks the sampling seeds; ``TRACKER="min_new_s=1.5"`` passes
keyword arguments to the engine's ``BeatTracker``, ``LOCK="fresh_s=5"`` fields of its
``BeatLockParams``; ``CORPUS`` (default data/synth, the
synthesized corpus the report reads) the corpus whose split the trials take.
"""
import functools
import json
import os
import sys

import torch

from core.engine import Engine, default_controls
from core.eval.responsiveness import responsiveness
from core.model.bundle import load_bundle

torch.set_num_threads(1)
bundle = load_bundle(None)
ctl = default_controls(bundle)
told = Engine._new_song_starts
settle = int(os.environ.get("SETTLE", "0"))
seeds = [int(s) for s in os.environ.get("SEEDS", "0,100").split(",")]
fresh = os.environ.get("FRESH_GAIN")
# LOCK="fresh_s=5": BeatLockParams fields over the engine's (FRESH_GAIN is one of them)
lock_kw = {k: float(v) for k, v in (kv.split("=") for kv in os.environ.get("LOCK", "").split(",") if kv)}
if fresh:
    lock_kw["fresh_gain"] = None if fresh == "none" else float(fresh)
if lock_kw:
    import dataclasses

    _orig_lock = Engine._beat_lock_params
    Engine._beat_lock_params = staticmethod(lambda c: dataclasses.replace(_orig_lock(c), **lock_kw))
# TRACKER="unbiased=1,min_new_s=1.5": BeatTracker keyword arguments for the engine's tracker
tracker_kw = {k: float(v) for k, v in (kv.split("=") for kv in os.environ.get("TRACKER", "").split(",") if kv)}
if settle or tracker_kw:
    import core.engine
    from core.audio.beat_tracker import BeatTracker

    core.engine.BeatTracker = functools.partial(BeatTracker, **({"settle": settle} if settle else {}), **tracker_kw)
out = {"command": "PYTHONPATH=. python docs/experiments/switch_relock_responsiveness.py OUT.json", "rows": {}}
splits = sys.argv[2:] or ["test", "val"]
corpus = os.environ.get("CORPUS", "data/synth")
for split in splits:
    for seed in seeds:
        variants = (("told", told), ("untold", lambda self, tau: False))
        for name, fn in (variants[:1] if settle or fresh or tracker_kw or lock_kw else variants):
            name = f"{name}, settle {settle}" if settle else name
            name = f"{name}, fresh gain {fresh}" if fresh else name
            name = f"{name}, tracker {os.environ['TRACKER']}" if tracker_kw else name
            name = f"{name}, lock {os.environ['LOCK']}" if os.environ.get("LOCK") else name
            Engine._new_song_starts = fn
            r = responsiveness(bundle, corpus, ctl, n_trials=12, seed=seed, split=split)
            ra = r["realign_beats"]["per_trial"]
            anti = r["realign_beats_antiphase"]["per_trial"]
            row = {"split": split, "seed": seed, "realign_beats": ra, "antiphase": anti,
                   "within_2": sum(x is not None and x <= 2 for x in ra),
                   "within_2_antiphase": sum(x is not None and x <= 2 for x in anti),
                   "stop_within_1s": sum(x is not None and x <= 1.0 for x in r["stop_s"]["per_trial"]),
                   "restart_within_1s": sum(x is not None and x <= 1.0 for x in r["restart_s"]["per_trial"]),
                   "bpm": [(t["bpm_a"], t["bpm_b"]) for t in r["trials"]],
                   "bas_after": [t["bas_after"] for t in r["trials"]]}
            out["rows"][f"{split} seed {seed} {name}"] = row
            print(f"{split} seed {seed} {name}: re-aligned within 2 beats {row['within_2']}/12 "
                  f"(half a beat off {row['within_2_antiphase']}/12), per trial {ra}", flush=True)
            json.dump(out, open(sys.argv[1], "w"), indent=1, default=float)
Engine._new_song_starts = told
