"""The timing targets in one run: the shipped stream beside the paper's stream (its baseline).

For each stream, on the synthesized test split:

- **beat gain**: BAS minus the same motion's BAS against another clip's beats (the chance level),
  next to the corpus dancers' own gain on the same clips (the target is a share of it);
- **hit depth** (the speed on the beat over the largest speed between beats) and
  **stop-on-beat** (the share of beat intervals whose speed minimum lies near a beat);
- **mute / return / switch**, counted over the report's scripted sessions
  (:func:`core.eval.responsiveness.responsiveness`) for each sampling seed: stops within 1 s of
  a mute, dances again within 1 s of the music's return, re-aligned within 2 beats after a
  switch (and the same against B's beats moved half a beat: chance).

The targets are those of ``TARGETS``; a run of one checkpoint says nothing about the spread
between trainings (``docs/experiments/training-seeds.md`` holds two).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

from core.engine import PAPER_STREAM, Controls
from core.eval.evaluate import evaluate_dirs
from core.eval.protocol import generate_split, link_reference, protocol_for, write_gt_clips
from core.eval.responsiveness import Script, responsiveness

# beat gain as a share of the corpus dancers', hit depth at most, stop-on-beat at least, and
# counts of trials (out of n_trials) for mute, return and switch
TARGETS = {"gain_share": 0.6, "hit_depth": 0.25, "stop_on_beat": 0.85,
           "stop_within_1s": 10, "restart_within_1s": 11, "realign_within_2": 10}
TARGETS_OF_TRIALS = 12  # the counts above are out of this many trials


def session_counts(resp: dict[str, Any]) -> dict[str, Any]:
    """The three counts of one responsiveness run (``None`` per trial = never, counts as a miss)."""
    def count(key: str, limit: float) -> int:
        return sum(x is not None and x <= limit for x in resp[key]["per_trial"])

    return {"n_trials": len(resp["stop_s"]["per_trial"]),
            "stop_within_1s": count("stop_s", 1.0), "restart_within_1s": count("restart_s", 1.0),
            "realign_within_2": count("realign_beats", 2), "realign_within_2_antiphase": count("realign_beats_antiphase", 2),
            "realign_beats": list(resp["realign_beats"]["per_trial"])}


def timing_targets(bundle, corpus_dir: str | Path, controls: Controls, work_dir: str | Path, *,
                   max_clips: int | None = None, seconds_cap: float | None = None, n_trials: int = 12,
                   script: Script = Script(), seeds: Sequence[int] = (0, 100), seed: int = 0,
                   clips: dict[str, str | Path] | None = None, ref_dir: str | Path | None = None,
                   sessions: dict[tuple[str, int], dict[str, Any]] | None = None,
                   verbose: bool = False) -> dict[str, Any]:
    """The shipped stream (``controls``) and the paper's stream (beat lock and hold off) on the
    test split of ``corpus_dir``: clip metrics on ``max_clips`` clips of at most ``seconds_cap`` s
    (seed ``seed + i``, as the report's tables), and the scripted sessions' counts for each of
    ``seeds``. Returns ``{"rows": {stream: {...}}, "corpus_dancers": {...}, "targets": ...}``.

    What the report already made in this run at the same settings is not made again: ``clips``
    (folders of the "gt", "shipped" and "paper_stream" clips; the ablation rows'), ``ref_dir``
    (the FID reference) and ``sessions`` (``responsiveness`` results by (stream, seed))."""
    work = Path(work_dir)
    clips, sessions = dict(clips or {}), dict(sessions or {})
    protocol = protocol_for(corpus_dir)
    if ref_dir is None:
        ref_dir, _ = link_reference(corpus_dir, "train", work / "reference")
    if "gt" not in clips:
        clips["gt"] = work / "gt_test"
        write_gt_clips(corpus_dir, "test", clips["gt"], max_clips=max_clips, seconds_cap=seconds_cap)
    gt = evaluate_dirs(clips["gt"], ref_dir, protocol=protocol)
    dancers = {k: gt.get(k) for k in ("bas", "bas_chance", "bas_gain", "hit_depth", "stop_on_beat")}
    rows: dict[str, Any] = {}
    for name, ctl in (("shipped", controls), ("paper_stream", dataclasses.replace(controls, **PAPER_STREAM))):
        d = clips.get(name)
        if d is None:
            d = work / f"timing_{name}"
            generate_split(corpus_dir, "test", d, bundle, ctl, max_clips=max_clips, seconds_cap=seconds_cap, seed=seed)
        m = evaluate_dirs(d, ref_dir, protocol=protocol)
        row = {k: m.get(k) for k in ("bas", "bas_chance", "bas_gain", "hit_depth", "stop_on_beat")}
        gain_gt = dancers.get("bas_gain")
        row["gain_share"] = None if row["bas_gain"] is None or not gain_gt else row["bas_gain"] / gain_gt
        row["sessions"] = {}
        for s in seeds:
            r = sessions.get((name, s)) or responsiveness(bundle, corpus_dir, ctl, n_trials=n_trials, seed=s,
                                                          script=script, split="test", verbose=verbose)
            row["sessions"][str(s)] = session_counts(r)
        row["met"] = targets_met(row)
        rows[name] = row
    return {"rows": rows, "corpus_dancers": dancers, "targets": dict(TARGETS), "targets_of_trials": TARGETS_OF_TRIALS,
            "seeds": list(seeds), "n_trials": n_trials, "max_clips": max_clips, "seconds_cap": seconds_cap}


def targets_met(row: dict[str, Any]) -> dict[str, bool | None]:
    """Per target, whether ``row`` meets it (counts scaled to the trials run); None where unmeasured."""
    def ge(x, t):
        return None if x is None else bool(x >= t)

    out: dict[str, bool | None] = {"gain_share": ge(row.get("gain_share"), TARGETS["gain_share"]),
                                   "hit_depth": None if row.get("hit_depth") is None else bool(row["hit_depth"] <= TARGETS["hit_depth"]),
                                   "stop_on_beat": ge(row.get("stop_on_beat"), TARGETS["stop_on_beat"])}
    runs = list(row.get("sessions", {}).values())
    for key in ("stop_within_1s", "restart_within_1s", "realign_within_2"):
        out[key] = None if not runs else all(r[key] >= TARGETS[key] * r["n_trials"] / TARGETS_OF_TRIALS for r in runs)
    return out
