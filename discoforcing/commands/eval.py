"""``discoforcing eval [run|protocol|report] ...``

- ``eval [run] --pred DIR --gt DIR [--music DIR] [--protocol bailando|lodge] [--json]``: dance metrics of
  generated clips against ground truth (``core.eval.evaluate.evaluate_dirs``): ``fid_k``, ``fid_g``,
  ``div_k``, ``div_g``, ``div_k_gt``, ``div_g_gt``, ``bas``, ``fsr``, ``pfc``, clip and frame counts, ``warnings``.
- ``eval protocol --data CORPUS --out DIR [--checkpoint DIR] [--split test] [--max-clips N] [--seconds-cap S]
  [--seed S] [--sampler tg|cfg] [--encoder vqpae|librosa] [--window l] [--guidance ω] [--ctx l_ctx] [--hist l_hist]
  [--json]``: the streaming
  protocol (``core.eval.protocol.generate_split``): the live engine on a virtual clock generates one clip per
  test clip into DIR (with the GT beats), then the metrics against the train split.
- ``eval report --data CORPUS --out docs/report [--checkpoint DIR] [--quick] [--minutes M]
  [--ablation-checkpoint NAME=DIR ...] [--recorded CORPUS[:SPLIT]]``: protocol + ablations + responsiveness + long
  horizon + the held-out recorded songs (split ``recorded_test`` of ``--recorded``, default ``--data``; skipped with
  the reason where there are none), written as README.md, results.json and figures (``core.eval.report.run_report``).
- ``eval energy --data CORPUS [--checkpoint DIR] [--seconds 40] [--offset 0] [--seeds 2] [--max-clips 4] [--json]``:
  dancing energy (mean joint speed) per 5 s of stream on test clips, free-running vs teacher-forced history
  vs the ground truth (``core.eval.energy.energy_profile``): where a stream's energy goes; with the emitted
  latents' spread (share of the clip's own) and roughness per block.

- ``eval human --ref REAL [--set NAME=DIR[:SPLIT] ...] [--window-s 10] [--splits 20] [--doc docs/report/human_dance.md]
  [--json]``: distance to human dance (``core.eval.human``): FID_k / FID_g / Div of each set against the real dance
  imported by ``data import-g1moves`` (its ``train`` half), with the held-out half as the split-half floor.
- ``eval recorded --data RECORDED_CORPUS [--split test] [--checkpoint DIR] [--excerpt-seconds 30]
  [--synth SYNTH_CORPUS] [--max-clips N] [--seed S] [--out results.json] [--json]``: the model streamed on
  the held-out recorded songs (``core.eval.recorded``; 30 s from the middle of each): BAS against each
  song's own librosa beats and against another song's (chance), the gain, hit depth, stop-on-beat, per
  tempo band and per package, the corpus dancer on the same excerpts; with ``--synth``, the music probe
  (VQ-PAE vs librosa) on the recorded songs against the synthesized test split. ``--data`` may also be a
  ``data fetch-music`` cache: then ``--split`` is a recorded split of its packages (train, validation, test).
- ``eval tracker --data MUSIC_CACHE --split validation|test --out DIR [--trackers discoforcing,librosa_causal,
  aubio,librosa_offline] [--aubio-python PY] [--variants NAME,...] [--max-clips N] [--json]``: the causal beat
  tracker scored as beat trackers are (``core.eval.tracker_score``): F-measure (+-70 ms), CMLt, AMLt against
  librosa's offline beats, time to lock after a start and after a switch, beside library trackers; writes
  DIR/tracker.json and DIR/tracker.md.

Parser layout: an optional first positional ``action`` in {run, protocol, report}, default ``run``, so
``discoforcing eval --pred A --gt B`` and ``discoforcing eval run --pred A --gt B`` are the same.
"""
from __future__ import annotations

import argparse

ACTIONS = ("run", "protocol", "report", "energy", "human", "recorded", "tracker")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="FID_k/FID_g, diversity, BAS, FSR, PFC; the streaming protocol; the evaluation report",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("action", nargs="?", choices=ACTIONS, default="run",
                   help="run (default): metrics of two folders; protocol: generate the test split with the engine "
                        "and score it; report: the full evaluation report; energy: free-running vs "
                        "teacher-forced energy over stream time; recorded: the model on held-out recorded songs")
    p.add_argument("--pred", help="[run] folder of generated clips (.npz motion files or .npy (T, 22|24, 3) joints)")
    p.add_argument("--gt", help="[run] folder of ground-truth clips (same formats)")
    p.add_argument("--music", default=None,
                   help="[run] folder with, per pred clip stem, an audio file or a .npy of music-beat frame indices (30 fps); "
                        "default: each .npz's own 'beats'")
    p.add_argument("--protocol", choices=("bailando", "lodge"), default=None,
                   help="bailando: 1200 frames, first-frame-root-relative; lodge (FineDance): 1024 frames, 22 joints, "
                        "body-local (default: bailando; for protocol/report: lodge on a FineDance corpus)")
    p.add_argument("--flat-columns", choices=("drop", "keep"), default="drop",
                   help="feature columns constant over GT but not over pred: leave out of FID/diversity (default) "
                        "or keep them as the reference does (their z-scores divide by 1e-10)")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    g = p.add_argument_group("protocol / report")
    g.add_argument("--data", help="corpus directory (index.json; synth or imported AIST++/FineDance)")
    g.add_argument("--out", help="protocol: folder for the generated clips; report: the report folder (docs/report)")
    g.add_argument("--checkpoint", default=None, help="checkpoint directory (default: the shipped one)")
    g.add_argument("--split", default="test", help="[protocol] corpus split to generate (default test)")
    g.add_argument("--max-clips", type=int, default=None, help="use at most N test clips")
    g.add_argument("--seconds-cap", type=float, default=None, help="cut each clip to at most S seconds")
    g.add_argument("--seed", type=int, default=0, help="clip i is generated with seed + i")
    g.add_argument("--sampler", choices=("tg", "cfg"), default=None, help="[protocol] guidance (default tg)")
    g.add_argument("--encoder", choices=("vqpae", "librosa"), default=None, help="[protocol] music encoder")
    g.add_argument("--window", type=int, default=None, metavar="l",
                   help="[protocol, report, energy] the window l: tokens denoised together, = denoising steps per token")
    g.add_argument("--guidance", type=float, default=None, metavar="ω",
                   help="[protocol, report, energy] the guidance scale ω (v = v_hist + ω (v_cond − v_hist))")
    g.add_argument("--ctx", type=int, default=None, metavar="l_ctx",
                   help="[protocol, report, energy] l_ctx: clean context tokens before the window (trapezoid schedule)")
    g.add_argument("--hist", type=int, default=None, metavar="l_hist",
                   help="[protocol, report, energy] l_hist: tokens over which older history is noised (trapezoid schedule)")
    g.add_argument("--beat-lock", type=float, default=None, metavar="DEPTH",
                   help="[protocol, recorded, report] beat lock's depth (0 = off; default: the studio's)")
    g.add_argument("--no-hold", dest="hold", action="store_false", default=None,
                   help="[protocol, recorded, report] keep dancing through silences (no hold)")
    g.add_argument("--paper-stream", action="store_true",
                   help="[protocol, recorded, report] the paper's stream: no beat lock, no hold")
    g.add_argument("--quick", action="store_true", help="[report] a tiny smoke run (numbers mean nothing)")
    g.add_argument("--minutes", type=float, default=None, help="[report] long-horizon session length (default 30)")
    g.add_argument("--trials", type=int, default=None, help="[report] responsiveness trials (default 4)")
    g.add_argument("--ablation-checkpoint", action="append", default=[], metavar="NAME=DIR",
                   help="[report] an extra checkpoint to add as an ablation row (repeatable)")
    g.add_argument("--threads", type=int, default=1,
                   help="[protocol, report] torch threads (default 1: stable per-stream tick times on a shared machine)")
    g.add_argument("--work", default=None, help="[report] folder for the generated clips (default: a new temp dir)")
    g.add_argument("--recorded", default=None, metavar="CORPUS[:SPLIT]",
                   help="[report] the corpus holding the held-out recorded songs (data import-music) and their split "
                        "(default: --data and recorded_test)")
    g.add_argument("--refresh", action="append", default=None, metavar="SECTION",
                   choices=("ablations", "responsiveness", "long_horizon", "recorded", "targets"),
                   help="[report] re-run only this section of the report already in --out, keep the others from its "
                        "results.json (repeatable; the checkpoint's files must be unchanged)")
    g.add_argument("--seconds", type=float, default=40.0, help="[energy] seconds of each clip to stream (default 40)")
    g.add_argument("--offset", type=float, default=0.0, help="[energy] start this many seconds into each clip")
    g.add_argument("--seeds", type=int, default=2, help="[energy] streams per clip and mode (seeds seed..seed+N-1)")
    h = p.add_argument_group("human (distance to human dance)")
    h.add_argument("--ref", help="[human] the imported real dance (a 'data import-g1moves' folder)")
    h.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=DIR[:SPLIT]",
                   help="[human] a set to measure: a corpus folder (optionally one split) or a folder of clips (repeatable)")
    h.add_argument("--window-s", type=float, default=10.0, help="[human] window length in seconds (default 10)")
    h.add_argument("--splits", type=int, default=20, help="[human] random halvings of the real takes (default 20)")
    h.add_argument("--doc", default=None, help="[human] write the page (and its .json beside it) here")
    h.add_argument("--note", action="append", default=[], help="[human] a paragraph to add to the page (repeatable)")
    h.add_argument("--reference", default="train", choices=["train", "test"],
                   help="[human] the half of the real takes to measure against (test for sets made from the train "
                        "takes, e.g. the human-move corpus and models trained on it)")
    r = p.add_argument_group("recorded")
    r.add_argument("--excerpt-seconds", type=float, default=30.0,
                   help="[recorded] seconds from the middle of each song (default 30)")
    r.add_argument("--synth", default=None,
                   help="[recorded] the synthesized corpus: also run the music probe (fit on its train split; "
                        "scored on its test split and on the recorded songs)")
    r.add_argument("--no-stream", action="store_true", help="[recorded] only the music probe (needs --synth)")
    r.add_argument("--probe-train-songs", type=int, default=None,
                   help="[recorded] fit the probe also on at most N recorded train songs (0: leave that fit out)")
    t = p.add_argument_group("tracker")
    t.add_argument("--trackers", default="discoforcing,librosa_causal,librosa_offline",
                   help="[tracker] comma-separated rows: discoforcing, librosa_causal, aubio, librosa_offline")
    t.add_argument("--aubio-python", default=None,
                   help="[tracker] an interpreter with aubio installed (GPL-3; not a dependency), for the aubio row")
    t.add_argument("--variants", default="",
                   help="[tracker] comma-separated variants of the project's tracker (core.eval.tracker_score.VARIANTS)")
    p.set_defaults(func=handler)


def _controls(args):
    """The checkpoint's streaming defaults (what the studio starts with) with the flags on top."""
    from core.engine import PAPER_STREAM, default_controls
    from core.eval.engines import resolve_bundle

    names = {"sampler": "sampler", "encoder": "encoder", "window": "window", "guidance": "guidance", "ctx": "l_ctx",
             "hist": "l_hist", "beat_lock": "beat_lock", "hold": "hold"}
    changes = dict(PAPER_STREAM) if getattr(args, "paper_stream", False) else {}
    changes.update({key: getattr(args, arg) for arg, key in names.items() if getattr(args, arg, None) is not None})
    return default_controls(resolve_bundle(args.checkpoint), **changes)


def _need(args, names, action):
    missing = [f"--{n.replace('_', '-')}" for n in names if getattr(args, n) is None]
    if missing:
        raise ValueError(f"eval {action} needs {' and '.join(missing)}")


def _pairs(items):
    out = {}
    for it in items:
        name, sep, path = it.partition("=")
        if not sep or not name or not path:
            raise ValueError(f"--ablation-checkpoint expects NAME=DIR, got {it!r}")
        if name == "main" or name in out:
            raise ValueError(f"--ablation-checkpoint name {name!r} is reserved or repeated")
        out[name] = path
    return out


def _report_command(args: argparse.Namespace) -> str:
    """The ``eval report`` command line equivalent to the parsed ``args`` (for results.json)."""
    import shlex

    cmd = ["discoforcing", "eval", "report"]
    for opt in ("checkpoint", "data", "out", "recorded", "minutes", "trials", "max_clips", "seconds_cap", "work", "protocol",
                "sampler", "encoder", "window", "guidance", "ctx", "hist", "beat_lock"):
        v = getattr(args, opt, None)
        if v is not None:
            cmd += [f"--{opt.replace('_', '-')}", f"{v:g}" if isinstance(v, float) else str(v)]
    if getattr(args, "hold", None) is False:
        cmd.append("--no-hold")
    if getattr(args, "paper_stream", False):
        cmd.append("--paper-stream")
    if args.seed:
        cmd += ["--seed", str(args.seed)]
    if args.threads != 1:
        cmd += ["--threads", str(args.threads)]
    if args.quick:
        cmd.append("--quick")
    for sec in args.refresh or ():
        cmd += ["--refresh", sec]
    for pair in args.ablation_checkpoint:
        cmd += ["--ablation-checkpoint", pair]
    return shlex.join(cmd)


def handler(args: argparse.Namespace) -> int:
    from discoforcing.commands._util import emit

    if args.action == "report":
        _need(args, ("data", "out"), "report")
        import dataclasses

        from core.eval.report import ReportSettings, quick_settings, run_report

        st = quick_settings() if args.quick else ReportSettings()
        changes = {}
        if args.max_clips is not None:
            changes["max_clips"] = args.max_clips
        if args.seconds_cap is not None:
            changes["seconds_cap"] = args.seconds_cap
        if args.trials is not None:
            changes["n_trials"] = args.trials
        if args.recorded is not None:
            corpus, _, split = args.recorded.partition(":")
            changes["recorded_corpus"] = corpus
            if split:
                changes["recorded_split"] = split
        st = dataclasses.replace(st, **changes)
        command = _report_command(args)
        res = run_report(args.checkpoint, args.data, args.out, quick=args.quick, minutes=args.minutes,
                         ablation_checkpoints=_pairs(args.ablation_checkpoint), seed=args.seed,
                         controls=_controls(args), settings=st, work_dir=args.work, command=command,
                         protocol=args.protocol, threads=args.threads, refresh=args.refresh)
        summary = {"readme": f"{args.out}/README.md", "results": f"{args.out}/results.json",
                   "figures": res["figures"],
                   "runtime_s": res["refreshed"][-1]["runtime_s"] if args.refresh else res["runtime_s"], "work_dir": res["work_dir"],
                   "rows": {f"{r['group']}/{r['setting']}": {k: r.get(k) for k in ("fid_k", "fid_g", "bas", "fsr", "tick_ms_p50")}
                            for r in res["ablations"]["rows"]}}
        emit(summary, args.json)
        return 0
    if args.action == "human":
        _need(args, ("ref",), "human")
        return _human(args)
    if args.action == "tracker":
        _need(args, ("data", "out"), "tracker")
        from core.eval.tracker_score import write_tracker_table

        res = write_tracker_table(args.data, args.split, args.out, [t for t in args.trackers.split(",") if t],
                                  [v for v in args.variants.split(",") if v], args.aubio_python, args.max_clips,
                                  verbose=not args.json)
        emit({k: r["overall"] for k, r in res["rows"].items()}, args.json)
        return 0
    if args.action == "recorded":
        _need(args, ("data",), "recorded")
        import json
        from pathlib import Path

        import torch

        from core.eval.recorded import (beat_tracker_probe, middle_excerpts, music_probe_recorded, recorded_eval,
                                         tracker_lag)

        torch.set_num_threads(max(1, args.threads))
        if args.no_stream and args.synth is None:
            raise ValueError("eval recorded --no-stream needs --synth (the probe is all that is left)")
        middle_excerpts(args.data, args.split, args.excerpt_seconds, 1)  # a clear error before the model loads
        res = {}
        if not args.no_stream:
            ctl = _controls(args)
            if args.encoder is None:
                from core.eval.ablations import base_controls
                from core.eval.engines import resolve_bundle

                ctl = base_controls(resolve_bundle(args.checkpoint), ctl)
            res = recorded_eval(args.data, args.checkpoint, args.split, args.excerpt_seconds, ctl, args.seed,
                                args.max_clips, verbose=not args.json)
        # the beat tracker that times beat lock, at the shipped latency (the window + the lock's delay)
        lag = tracker_lag()
        res["beat_tracker"] = {"recorded": beat_tracker_probe(
            middle_excerpts(args.data, args.split, args.excerpt_seconds, args.max_clips), lag)}
        if args.synth is not None:
            res["beat_tracker"]["synth_test"] = beat_tracker_probe(
                middle_excerpts(args.synth, "test", 20.0, args.max_clips, source=None), lag)  # synth clips: 20-60 s
            res["music_probe"] = music_probe_recorded(args.data, args.synth, args.checkpoint, args.split,
                                                      args.excerpt_seconds, max_songs=args.max_clips,
                                                      train_songs=args.probe_train_songs)
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(json.dumps(res, indent=1, default=float) + "\n")
        emit(res, args.json)
        return 0
    if args.action == "energy":
        _need(args, ("data",), "energy")
        import torch

        from core.eval.energy import energy_profile

        torch.set_num_threads(max(1, args.threads))
        res = energy_profile(args.checkpoint, args.data, seconds=args.seconds, offset_s=args.offset,
                             seeds=range(args.seed, args.seed + max(1, args.seeds)),
                             max_clips=4 if args.max_clips is None else args.max_clips, controls=_controls(args),
                             verbose=not args.json)
        emit(res, args.json)
        return 0
    if args.action == "protocol":
        _need(args, ("data", "out"), "protocol")
        from pathlib import Path

        from core.eval.evaluate import evaluate_dirs
        from core.eval.protocol import generate_split, link_reference, protocol_for, timing_of

        from core.eval.ablations import base_controls
        from core.data.index import corpus_clips
        from core.eval.engines import resolve_bundle

        import torch

        torch.set_num_threads(max(1, args.threads))
        corpus_clips(args.data, args.split)  # a clear error before the model loads
        bundle = resolve_bundle(args.checkpoint)
        ctl = _controls(args)
        if args.encoder is None:  # the checkpoint's preferred encoder (VQ-PAE if it has one)
            ctl = base_controls(bundle, ctl)
        paths = generate_split(args.data, args.split, args.out, bundle, ctl, max_clips=args.max_clips,
                               seconds_cap=args.seconds_cap, seed=args.seed, verbose=not args.json)
        ref, used = link_reference(args.data, "train", Path(args.out).parent / (Path(args.out).name + "_reference"))
        result = evaluate_dirs(args.out, ref, protocol=args.protocol or protocol_for(args.data), flat_columns=args.flat_columns)
        timing = timing_of(paths)
        result.update({k: timing[k] for k in ("tick_ms_p50", "tick_ms_p99", "latency_frames", "latency_ms", "controls")})
        result.update(reference_split=used, reference_dir=str(ref), clips=[str(p) for p in paths])
        emit(result, args.json)
        return 0
    _need(args, ("pred", "gt"), "run")
    from core.eval.evaluate import evaluate_dirs

    result = evaluate_dirs(args.pred, args.gt, music_dir=args.music, protocol=args.protocol or "bailando",
                           flat_columns=args.flat_columns)
    emit(result, args.json)
    return 0


def _human(args: argparse.Namespace) -> int:
    import shlex
    import subprocess
    from pathlib import Path

    from core.eval.human import human_distance, write
    from discoforcing.commands._util import emit

    sets = {}
    for item in args.sets:
        name, sep, rest = item.partition("=")
        if not sep or not name or not rest:
            raise ValueError(f"--set expects NAME=DIR or NAME=DIR:SPLIT, got {item!r}")
        folder, split = rest, None
        if ":" in rest and not Path(rest).exists():
            folder, _, split = rest.rpartition(":")
        sets[name] = (folder, split or None)
    res = human_distance(args.ref, sets, window_s=args.window_s, n_splits=args.splits, seed=args.seed,
                         reference=args.reference)
    if args.doc:
        cmd = ["discoforcing", "eval", "human", "--ref", str(args.ref)]
        for item in args.sets:
            cmd += ["--set", item]
        cmd += ["--window-s", f"{args.window_s:g}", "--splits", str(args.splits), "--reference", args.reference,
                "--doc", str(args.doc)]
        try:
            commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                    check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            commit = ""
        write(res, args.doc, shlex.join(cmd), commit, tuple(args.note))
        res["doc"] = str(args.doc)
    emit(res, args.json)
    return 0
