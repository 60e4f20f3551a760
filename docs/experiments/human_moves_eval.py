"""The human-move corpus and the models trained on it, measured in one protocol (the record:
docs/experiments/human-moves.md). Run from the repository root:

    PYTHONPATH=. python docs/experiments/human_moves_eval.py generate NAME CHECKPOINT EVAL_CORPUS OUT_DIR
    PYTHONPATH=. python docs/experiments/human_moves_eval.py beats NAME CHECKPOINT CORPUS OUT.json
    PYTHONPATH=. python docs/experiments/human_moves_eval.py measure OUT.json REAL CORPUS_HM EVAL_HM \
        [procedural=EVAL_PROC] NAME=PRED_DIR ...

- ``generate``: the shipped stream (beat lock, the checkpoint's default controls, sampling seed
  0 + i for clip i) on every clip of an evaluation corpus (``data synth --seed 100``: music that no
  training corpus holds), one clip per song, its full length. At ~30 s a song, 20 minutes of music
  give more than 100 windows of 10 s.
- ``beats``: BAS on those songs against their own beats, against another song's (chance) and the
  gain; the 12 scripted sessions (mute within 1 s, re-aligned within 2 beats after a switch) on the
  corpus's test split, sampling seed 0.
- ``measure``: distance to the held-out real takes (``core.eval.human`` with ``reference="test"``,
  the takes no corpus here is cut from: FID_k with its bootstrap interval, KID_k, Div_k; the
  split-half floor, the train takes against them, beside), and each model against its
  own corpus: the reference is the corpus's train split, the floor its own choreographer's dance to
  the evaluation songs (held out from the reference, as the model's are); the movement table.
  ``procedural=EVAL_PROC``: the procedural choreographer's dance to the same songs (``data synth
  --seed 100`` without ``--moves``), the baseline corpus row. Models whose name starts with
  ``shipped`` learned from the procedural corpus and are not measured against the human-move one.
"""
import json
import sys
from pathlib import Path

import numpy as np
import torch

torch.set_num_threads(1)


def _generate(name: str, ck: str, corpus: str, out: str) -> None:
    from core.engine import default_controls
    from core.eval.ablations import base_controls
    from core.eval.protocol import generate_split
    from core.model.bundle import load_bundle

    bundle = load_bundle(ck)
    ctl = base_controls(bundle, default_controls(bundle))
    for i, split in enumerate(("train", "val", "test")):
        generate_split(corpus, split, out, bundle, ctl, seed=1000 * i)
    print(name, "generated", len(list(Path(out).glob("*.npz"))), "clips into", out, flush=True)


def _beats(name: str, ck: str, corpus: str, out: str) -> None:
    from core.engine import default_controls
    from core.eval.ablations import base_controls
    from core.eval.responsiveness import responsiveness
    from core.model.bundle import load_bundle

    bundle = load_bundle(ck)
    ctl = base_controls(bundle, default_controls(bundle))
    r = responsiveness(bundle, corpus, ctl, n_trials=12, seed=0, split="test")
    ra = r["realign_beats"]["per_trial"]
    row = {"stop_within_1s": sum(x is not None and x <= 1.0 for x in r["stop_s"]["per_trial"]),
           "realign_within_2": sum(x is not None and x <= 2 for x in ra), "trials": len(ra)}
    Path(out).write_text(json.dumps({name: row}, indent=1))
    print(name, row, flush=True)


def _bas_rows(pred: Path) -> dict:
    from core.data.quality import bas
    from core.motion.io import load_motion

    files = sorted(pred.glob("*.npz"))
    own, chance = [], []
    for i, f in enumerate(files):
        m = load_motion(f)
        other = load_motion(files[(i + 1) % len(files)])
        own.append(bas(m.joints, m.beats))
        chance.append(bas(m.joints, other.beats[other.beats < len(m)]))
    return {"bas": float(np.mean(own)), "bas_chance": float(np.mean(chance)),
            "bas_gain": float(np.mean(own) - np.mean(chance)), "clips": len(files)}


def _measure(out: str, real: str, corpus_hm: str, eval_hm: str, rest: list[str]) -> None:
    from core.eval import human as H

    named = dict(a.split("=", 1) for a in rest)
    proc = named.pop("procedural", None)
    preds = named
    sets = {"corpus, human moves (evaluation songs)": (eval_hm, None)}
    if proc:
        sets["corpus, procedural moves (evaluation songs)"] = (proc, None)
    sets.update({f"model {k}": (v, None) for k, v in preds.items()})
    # the human-move corpus is cut from the train takes: every set is measured against the test takes
    res = {"human": H.human_distance(real, sets, n_splits=10, reference="test")}
    # each model against its own corpus: reference its train split, floor the choreographer on the evaluation songs
    ref, _ = H.featurize("reference", H.set_files(corpus_hm, "train"))
    floor, _ = H.featurize("floor", H.set_files(eval_hm, None))
    own = {"floor (the corpus's choreographer, evaluation songs)": {**H.distance(floor, ref), "interval": H.intervals(floor, ref)}}
    for k in preds:
        if k.startswith("shipped"):
            continue
        ws, _ = H.featurize(k, H.set_files(preds[k], None))
        own[f"model {k}"] = {**H.distance(ws, ref), "interval": H.intervals(ws, ref)}
    res["own_corpus"] = own
    res["beats"] = {k: _bas_rows(Path(v)) for k, v in preds.items()}
    res["beats"]["corpus, human moves (evaluation songs)"] = _bas_rows(Path(eval_hm) / "motion")
    if proc:
        res["beats"]["corpus, procedural moves (evaluation songs)"] = _bas_rows(Path(proc) / "motion")
    res["command"] = "PYTHONPATH=. python docs/experiments/human_moves_eval.py " + " ".join(sys.argv[1:])
    Path(out).write_text(json.dumps(res, indent=1, default=float) + "\n")
    print(json.dumps({"movement": res["human"]["movement"], "beats": res["beats"]}, indent=1, default=float))


if __name__ == "__main__":
    cmd, args = sys.argv[1], sys.argv[2:]
    if cmd == "generate":
        _generate(*args)
    elif cmd == "beats":
        _beats(*args)
    elif cmd == "measure":
        _measure(args[0], args[1], args[2], args[3], args[4:])
    else:
        raise SystemExit(f"unknown command {cmd!r}: generate, beats or measure")
