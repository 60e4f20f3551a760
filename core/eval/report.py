"""``discoforcing eval report``: the evaluation report of a checkpoint on a corpus.

Runs the streaming protocol and the ablations (``core.eval.ablations``), the responsiveness
script (``core.eval.responsiveness``), the long-horizon session (``core.eval.long_horizon``),
the recorded songs (``core.eval.recorded``) and the timing targets, the shipped stream beside
the paper's (``core.eval.targets``), then writes into ``out`` (tables, figures, the paragraph and the README each in a
``report_*`` module of their own):

- ``README.md``: metric tables in the paper's layout, the figures, the long-horizon blocks and a
  paragraph, generated from the measured numbers, on how they relate to the paper's tables;
- ``results.json``: every number, the settings and the exact command that produced them;
- ``latency_vs_steps.png``, ``reaction_curves.png``, ``transition_poses.png``, ``long_horizon.png``.

``quick=True`` is a smoke run (two clips of 1.5 s, one 5 s responsiveness trial, a 6 s
"long" session) for tests; its numbers mean nothing.

``refresh=("responsiveness",)`` (``--refresh``) re-runs only the named sections of the report
already in ``out`` and keeps the others from its ``results.json``: the ablation rows may need
checkpoints that no longer exist, and a section can be re-measured (say, with more trials)
without them. The checkpoint's files must hash as they did when the report was made, and the
README names each refresh with its own command and date.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import json
import os
import platform
import shlex
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from core.data.index import corpus_clips, read_index
from core.engine import Controls
from core.eval.engines import checkpoint_name, resolve_bundle
from core.eval.long_horizon import long_horizon
from core.eval.report_figures import plot_latency_vs_steps, plot_long_horizon, plot_pose_strips, plot_reaction_curves
from core.eval.report_paper import PAPER_AIST_ABLATION, PAPER_FINEDANCE, comparison_paragraph
from core.eval.report_readme import write_readme
from core.eval.responsiveness import Script, responsiveness

SECTIONS = ("ablations", "responsiveness", "long_horizon", "recorded", "targets")
# the settings each section is measured with (a refresh takes them anew; the rest stay the old run's)
SECTION_SETTINGS = {"ablations": ("max_clips", "seconds_cap", "windows"), "responsiveness": ("n_trials", "script"),
                    "long_horizon": ("minutes", "block_minutes", "switch_s"),
                    "recorded": ("recorded_corpus", "recorded_split", "excerpt_seconds", "recorded_max_songs"),
                    "targets": ("max_clips", "seconds_cap", "n_trials", "script", "target_seeds")}


def checkpoint_digest(checkpoint_dir: str | Path) -> str:
    """sha1 of the files of a checkpoint directory (names and bytes, sorted): what a refresh
    checks so that its sections and the kept ones measure the same weights."""
    h = hashlib.sha1()
    for f in sorted(Path(checkpoint_dir).iterdir()):
        if f.is_file() and f.suffix in (".json", ".safetensors"):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


@dataclasses.dataclass(frozen=True)
class ReportSettings:
    max_clips: int | None = None
    seconds_cap: float | None = None
    n_trials: int = 4
    script: Script = Script()
    minutes: float = 30.0
    block_minutes: float = 5.0
    switch_s: float = 40.0
    windows: tuple[int, ...] = (5, 10, 20)
    # the recorded-music section: held-out recorded songs (``data import-music``) of this corpus
    # (None: the report's own corpus) and split; skipped, with the reason, where there are none
    recorded_corpus: str | None = None
    recorded_split: str = "recorded_test"
    excerpt_seconds: float = 30.0
    recorded_max_songs: int | None = None
    # the timing targets (shipped against the paper's stream): the sampling seeds of their sessions
    target_seeds: tuple[int, ...] = (0, 100)


def quick_settings() -> ReportSettings:
    return ReportSettings(max_clips=2, seconds_cap=1.5, n_trials=1, script=Script(1.5, 1.0, 1.0, 1.5),
                          minutes=0.1, block_minutes=0.025, switch_s=3.0, excerpt_seconds=4.0, recorded_max_songs=2,
                          target_seeds=(0,))


def default_command(checkpoint, data, out, quick, minutes, ablation_checkpoints, seed, refresh=None,
                    recorded=None) -> str:
    cmd = ["discoforcing", "eval", "report"]
    if checkpoint is not None:
        cmd += ["--checkpoint", str(checkpoint)]
    cmd += ["--data", str(data), "--out", str(out)]
    if recorded is not None:
        cmd += ["--recorded", str(recorded)]
    if quick:
        cmd.append("--quick")
    elif minutes != 30.0:
        cmd += ["--minutes", f"{minutes:g}"]
    for k, v in (ablation_checkpoints or {}).items():
        cmd += ["--ablation-checkpoint", f"{k}={v}"]
    if seed:
        cmd += ["--seed", str(seed)]
    for sec in refresh or ():
        cmd += ["--refresh", sec]
    return shlex.join(cmd)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.floating, float)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    return o


def run_report(checkpoint=None, data: str | Path = "data", out: str | Path = "docs/report", quick: bool = False,
               minutes: float | None = None, ablation_checkpoints: dict[str, Any] | None = None, seed: int = 0,
               controls: Controls | None = None, settings: ReportSettings | None = None,
               work_dir: str | Path | None = None, command: str | None = None, protocol: str | None = None,
               threads: int | None = 1, verbose: bool = True, refresh: Sequence[str] | None = None) -> dict[str, Any]:
    """Run everything and write the report into ``out``; returns the results dict (also in
    ``out/results.json``). ``minutes`` overrides the long-horizon length (default 30).

    ``refresh``: names from ``SECTIONS``; re-run only those, with ``settings``' values for them,
    and keep the rest of the report already in ``out`` (see the module doc).

    ``threads``: torch threads for the run (default 1; None keeps torch's setting). On a shared
    2-core machine two threads that must meet at every op wait for each other: a tiny model's
    tick went from 8 ms to 280 ms under load. One thread gives stable, per-stream tick times."""
    import torch

    old_threads = torch.get_num_threads()
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        torch.set_num_threads(int(threads))
    try:
        return _run_report(checkpoint, data, out, quick, minutes, ablation_checkpoints, seed, controls, settings,
                           work_dir, command, protocol, verbose, refresh)
    finally:
        torch.set_num_threads(old_threads)


def _checkpoint_dir(checkpoint) -> Path | None:
    from core.model.bundle import DEFAULT_CHECKPOINT_DIR

    if checkpoint is None:
        return DEFAULT_CHECKPOINT_DIR
    if hasattr(checkpoint, "vae"):  # a Bundle
        return Path(checkpoint.checkpoint_dir) if checkpoint.checkpoint_dir is not None else None
    return Path(checkpoint)


def streamed_model(bundle, encoder: str, checkpoint_dir: Path | None) -> dict[str, Any]:
    """What the report says of the diffusion model it streams, in the paper's names: ``T`` (the
    tokens it attends to) and, where its ``df_<encoder>.json`` records them, the shares of the
    hybrid training schedule's three kinds (random / monotonic / trapezoid)."""
    out: dict[str, Any] = {"encoder": encoder, "T": int(bundle.denoisers[encoder].cfg.max_tokens)}
    meta_path = checkpoint_dir / f"df_{encoder}.json" if checkpoint_dir is not None else None
    if meta_path is not None and meta_path.is_file():
        meta = json.loads(meta_path.read_text())
        sch = meta.get("schedule") or {}
        if all(k in sch for k in ("p_random", "p_mono", "p_trap")):
            out["schedule"] = {"random": sch["p_random"], "monotonic": sch["p_mono"], "trapezoid": sch["p_trap"]}
        if meta.get("train_schedule"):
            out["train_schedule"] = meta["train_schedule"]
    return out


def _previous_report(out: Path, refresh: Sequence[str], checkpoint, quick: bool, digest: str | None) -> dict[str, Any]:
    """The results.json a refresh keeps its other sections from, after checking that it is a
    report of the same checkpoint (same files) and kind (quick or not)."""
    bad = [x for x in refresh if x not in SECTIONS]
    if bad or not refresh:
        raise ValueError(f"refresh: unknown or no section(s) {bad or list(refresh)}; choose from {', '.join(SECTIONS)}")
    path = out / "results.json"
    if not path.exists():
        raise FileNotFoundError(f"{path}: no report to refresh (run `discoforcing eval report` without --refresh first)")
    try:
        prev = json.loads(path.read_text())
        missing = [k for k in ("checkpoint", "settings", "ablations", "corpus", "command", "created") if k not in prev]
    except (json.JSONDecodeError, TypeError) as e:
        raise ValueError(f"{path}: not a report's results.json ({e})") from None
    if missing:
        raise ValueError(f"{path}: not a report's results.json (no {', '.join(missing)})")
    if prev["checkpoint"] != checkpoint_name(checkpoint):
        raise ValueError(f"{path} reports checkpoint {prev['checkpoint']!r}, not {checkpoint_name(checkpoint)!r}: "
                         "refresh it with the same --checkpoint, or make a new report")
    if bool(prev.get("quick")) != bool(quick):
        raise ValueError(f"{path} is {'a' if prev.get('quick') else 'not a'} --quick report: refresh it the same way")
    # the newest digest on record: a refresh of a report made before digests were kept records its own
    old = next((r.get("checkpoint_digest") for r in reversed(prev.get("refreshed", [])) if r.get("checkpoint_digest")),
               prev.get("checkpoint_digest"))
    if old is not None and digest is not None and old != digest:
        raise ValueError(f"the files of {prev['checkpoint']!r} changed since {path} was made ({old} -> {digest}): "
                         "its kept sections would measure other weights; make a new report")
    return prev


def _settings_from(d: dict) -> ReportSettings:
    known = {f.name for f in dataclasses.fields(ReportSettings)}
    d = {k: v for k, v in d.items() if k in known}
    if isinstance(d.get("script"), dict):
        d["script"] = Script(**d["script"])
    for k in ("windows", "target_seeds"):
        if d.get(k) is not None:
            d[k] = tuple(d[k])
    return ReportSettings(**d)


def _run_report(checkpoint, data, out, quick, minutes, ablation_checkpoints, seed, controls, settings, work_dir,
                command, protocol, verbose, refresh=None) -> dict[str, Any]:
    from core.eval.ablations import base_controls, run_ablations

    t_start = time.perf_counter()
    load_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    st = settings or (quick_settings() if quick else ReportSettings())
    if minutes is not None:
        if minutes <= 0:
            raise ValueError(f"--minutes must be positive, got {minutes}")
        st = dataclasses.replace(st, minutes=float(minutes), block_minutes=min(st.block_minutes, float(minutes)))
    data = Path(data)
    index = read_index(data)
    test = corpus_clips(data, "test")  # clear errors before any model is loaded
    out = Path(out)
    ck_dir = _checkpoint_dir(checkpoint)
    digest = checkpoint_digest(ck_dir) if ck_dir is not None and ck_dir.is_dir() else None
    prev = _previous_report(out, refresh, checkpoint, quick, digest) if refresh is not None else None
    todo = set(SECTIONS) if prev is None else set(refresh)
    if prev is not None:  # kept sections keep the settings they were measured with
        kept = _settings_from(prev["settings"])
        st = dataclasses.replace(kept, **{k: getattr(st, k) for sec in todo for k in SECTION_SETTINGS[sec]})
    out.mkdir(parents=True, exist_ok=True)
    work = Path(work_dir) if work_dir is not None else None  # the ablations' clips; a temp dir unless given
    bundle = resolve_bundle(checkpoint)
    extra = {k: resolve_bundle(v) for k, v in (ablation_checkpoints or {}).items()}
    base = base_controls(bundle, controls)
    times: dict[str, float] = {}
    figs = dict(prev.get("figures") or {}) if prev is not None else {}

    if "ablations" in todo:
        t = time.perf_counter()
        work = work or Path(tempfile.mkdtemp(prefix="discoforcing-report-"))
        abl = run_ablations({"main": bundle, **extra}, data, work, controls=base, max_clips=st.max_clips,
                            seconds_cap=st.seconds_cap, seed=seed, windows=st.windows, protocol=protocol,
                            verbose=verbose)
        times["protocol_and_ablations"] = time.perf_counter() - t
        p = plot_latency_vs_steps(abl["rows"], out / "latency_vs_steps.png")
        if p:
            figs["latency_vs_steps"] = p.name
    else:
        abl = prev["ablations"]

    if "responsiveness" in todo:
        t = time.perf_counter()
        resp = responsiveness(bundle, data, base, n_trials=st.n_trials, seed=seed, script=st.script,
                                return_joints=True, verbose=verbose)
        times["responsiveness"] = time.perf_counter() - t
        joints0 = resp.pop("joints")[0]
        figs["reaction_curves"] = plot_reaction_curves(resp, out / "reaction_curves.png").name
        figs["transition_poses"] = plot_pose_strips(joints0, resp["events_frames"], out / "transition_poses.png").name
    else:
        resp = prev.get("responsiveness")

    if "long_horizon" in todo:
        t = time.perf_counter()
        lh = long_horizon(bundle, data, minutes=st.minutes, block_minutes=st.block_minutes, switch_s=st.switch_s,
                            controls=base, seed=seed, verbose=verbose)
        times["long_horizon"] = time.perf_counter() - t
        figs["long_horizon"] = plot_long_horizon(lh, out / "long_horizon.png").name
    else:
        lh = prev.get("long_horizon")

    if "recorded" in todo:
        from core.eval.recorded import recorded_section

        t = time.perf_counter()
        rec = recorded_section(st.recorded_corpus or data, data, bundle, ck_dir, base, split=st.recorded_split,
                               seconds=st.excerpt_seconds, seed=seed, max_songs=st.recorded_max_songs, verbose=verbose)
        times["recorded"] = time.perf_counter() - t
    else:
        rec = prev.get("recorded")

    if "targets" in todo:
        from core.eval.targets import timing_targets

        t = time.perf_counter()
        # the clips and the shipped stream's sessions this run already made at these settings
        made: dict[str, Any] = {}
        if "ablations" in todo:
            by = {(r["group"], r["setting"]): r["dir"] for r in abl["rows"]}
            made = {"clips": {"gt": by.get(("Reference", "Ground truth (test split)")),
                              "shipped": by.get(("Ours", "DiscoForcing")),
                              "paper_stream": by.get(("Beat lock", "off (the paper's stream)"))},
                    "ref_dir": abl["reference_dir"]}
            made["clips"] = {k: v for k, v in made["clips"].items() if v}
        if "responsiveness" in todo:
            made["sessions"] = {("shipped", seed): resp}
        tg = timing_targets(bundle, data, base, Path(tempfile.mkdtemp(prefix="discoforcing-targets-")),
                            max_clips=st.max_clips, seconds_cap=st.seconds_cap, n_trials=st.n_trials, script=st.script,
                            seeds=st.target_seeds, seed=seed, verbose=verbose, **made)
        times["targets"] = time.perf_counter() - t
    else:
        tg = prev.get("targets")

    import torch

    now = _dt.datetime.now().isoformat(timespec="seconds")
    machine = {"cores": os.cpu_count(), "threads": torch.get_num_threads(), "device": "cpu",
               "load_avg_start": load_start, "load_avg_end": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
               "cpu": platform.processor() or platform.machine(), "python": platform.python_version(),
               "torch": torch.__version__}
    this_command = command or default_command(checkpoint if not hasattr(checkpoint, "vae") else None, data, out,
                                              quick, st.minutes, {k: str(v) for k, v in (ablation_checkpoints or {}).items()},
                                              seed, refresh, st.recorded_corpus)
    if prev is None:
        ref_n = len(list(Path(abl["reference_dir"]).glob("*.npz")))
        res: dict[str, Any] = {
            "command": this_command, "created": now, "quick": bool(quick),
            "checkpoint": checkpoint_name(checkpoint), "checkpoint_digest": digest,
            "ablation_checkpoints": {k: checkpoint_name(v) for k, v in (ablation_checkpoints or {}).items()},
            "corpus": {"dir": str(data), "source": index.get("source", "?"), "n_test": len(test),
                       "n_test_used": min(len(test), st.max_clips or len(test)), "n_reference": ref_n},
            "seed": seed, "controls": dataclasses.asdict(base), "machine": machine, "work_dir": str(work),
            "paper": {"aist_ablation": PAPER_AIST_ABLATION, "finedance": PAPER_FINEDANCE},
        }
    else:
        res = dict(prev)
        res["refreshed"] = list(prev.get("refreshed", [])) + [
            {"sections": [x for x in SECTIONS if x in todo], "command": this_command, "created": now,
             "checkpoint_digest": digest, "seed": seed, "controls": dataclasses.asdict(base), "machine": machine}]
        if "ablations" in todo:  # the rows' clips, and the corpus they were scored on, are the new run's
            res["work_dir"] = str(work)
            res["corpus"] = {**prev["corpus"], "n_test_used": min(len(test), st.max_clips or len(test)),
                             "n_reference": len(list(Path(abl["reference_dir"]).glob("*.npz")))}
    res.update({"settings": _jsonable(dataclasses.asdict(st)), "ablations": abl, "responsiveness": resp,
                "long_horizon": lh, "recorded": rec, "targets": tg, "figures": figs, "model": streamed_model(bundle, base.encoder, ck_dir)})
    res["comparison"] = comparison_paragraph(abl["rows"], resp, lh, str(index.get("source", "?")), res["corpus"]["n_test_used"])
    times["total"] = time.perf_counter() - t_start
    if prev is None:
        res["runtime_s"] = times
    else:
        res["refreshed"][-1]["runtime_s"] = times
    res = _jsonable(res)
    write_readme(res, out)
    (out / "results.json").write_text(json.dumps(res, indent=1))
    return res
