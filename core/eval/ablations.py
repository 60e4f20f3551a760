"""Ablations on the streaming protocol: the paper's Table "ablations", on this corpus.

Every row generates the same test clips with the same seeds (clip i: seed + i) through the live
engine and scores them with ``evaluate_dirs`` against one reference set (the train split):

- Music encoder: librosa vs VQ-PAE (when the checkpoint has both diffusion models);
- Guidance: CFG vs temporal guidance (TG: v = v_hist + ω (v_cond − v_hist), the paper's Alg. 1);
- Denoising steps (the paper's "Time-steps"): window l = 5 / 10 / 20 (in FIFO diffusion forcing every
  token is refined once per window position, so l IS the number of denoising steps per token), with
  per-tick compute (tick ms) and the algorithmic latency (frames);
- Beat lock: off (the paper's stream, the baseline) vs the shipped depth and hold
  (``core.motion.beat_lock``, this project's addition);
- extra checkpoints (``name=DIR``: e.g. a model trained on the random schedule only instead of the
  hybrid random / monotonic / trapezoid mix);
- the non-diffusion AR baseline (``Bundle.ar``), streamed by ``ARStream``;
- GT: the test split's own motion scored like a method (the ceiling), and a floor: the same GT
  motion scored against another test clip's beats (shuffled music; BAS only).

Rows sharing a setting (TG = VQ-PAE = l 10, as in the paper) are generated once.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from core.audio import HOP
from core.data.index import corpus_clips
from core.engine import PAPER_STREAM, Controls, Frame
from core.eval.engines import log, make_engine, resolve_bundle, warm_up
from core.eval.protocol import generate_split, link_reference, protocol_for, timing_of, write_gt_clips
from core.eval.tracks import load_track
from core.timebase import FPS

METRICS = ("fid_k", "fid_g", "div_k", "div_g", "bas", "fsr", "pfc")


# ----------------------------------------------------------------------------------- AR baseline
class ARStream:
    """The AR baseline (``core.model.ar_baseline.ARBaseline``) behind the Engine's streaming
    surface, so ``core.generate.generate`` drives it unchanged: per tick, the hop of audio at the
    playhead -> its music encoder's causal stream -> ``ar.step`` -> the Engine's own VAE /
    272-D / FK decode. It emits frame ``tau`` at tick ``tau`` (latency 1 frame) and starts from
    the rest-pose latent, like the diffusion stream."""

    def __init__(self, bundle, controls: Controls = Controls()):
        from core.audio.encoder import make_encoder

        if bundle.ar is None:
            raise ValueError("the checkpoint has no AR baseline (ar.safetensors / ar.json)")
        self.ar = bundle.ar.eval()
        kind = str(self.ar.cfg.music_encoder)
        ctl = dataclasses.replace(controls, encoder=kind if kind in bundle.denoisers else next(iter(bundle.denoisers)))
        # An Engine provides the program, the rest latent and the decoder; its sampler is unused.
        self._engine = make_engine(bundle, ctl)
        self.program = self._engine.program
        enc = make_encoder(kind, self._engine.music_checkpoint)
        if int(enc.dim) != int(self.ar.cfg.music_dim):
            raise ValueError(f"AR baseline expects {self.ar.cfg.music_dim}-D {kind} features, the encoder gives {enc.dim}")
        self.enc_stream = enc.stream()
        self.state = self.ar.init_state(1, self._engine._rest_latent()[None])
        self._controls = dataclasses.replace(ctl, encoder=kind)
        self.errors: list[str] = []
        self.tau = 0
        self.latency_frames = 1

    @property
    def controls(self) -> Controls:
        return self._controls

    def set_controls(self, **changes):
        if "muted" in changes and bool(changes["muted"]) != self._controls.muted:
            self.program.set_muted(bool(changes["muted"]))
        self._controls = dataclasses.replace(self._controls, **{k: v for k, v in changes.items() if k == "muted"})
        return self._controls, []

    def tick(self) -> list[Frame]:
        t0 = time.perf_counter()
        tau = self.tau
        self.program.ensure((tau + 1) * HOP)
        c = np.asarray(self.enc_stream.step(self.program.read(tau * HOP, HOP)), dtype=np.float32)
        t1 = time.perf_counter()
        with torch.no_grad():
            z, self.state = self.ar.step(torch.from_numpy(c)[None], self.state)
        if not torch.isfinite(z).all():
            self.errors.append(f"[frame {tau}] ar: non-finite latent; restarted from rest")
            self.state = self.ar.init_state(1, self._engine._rest_latent()[None])
            z = self.state[0]
        t2 = time.perf_counter()
        d = self._engine._decode(z, tau)
        t3 = time.perf_counter()
        self.tau += 1
        timings = {"music_ms": (t1 - t0) * 1e3, "sampler_ms": (t2 - t1) * 1e3, "decode_ms": (t3 - t2) * 1e3}
        return [Frame(index=tau, music_time_s=tau / FPS, energy=0.0, beat_phase=0.0, tempo_bpm=0.0,
                      tick_ms=(t3 - t0) * 1e3, timings=timings, **d)]


def ar_factory(bundle, controls: Controls) -> ARStream:
    return ARStream(bundle, controls)


# ----------------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Setting:
    """One row: a class (the paper's group), a name, which checkpoint, which controls."""

    group: str
    name: str
    controls: Controls
    checkpoint: str = "main"  # key into the checkpoints dict
    runner: str = "df"  # "df" | "ar"
    chosen: bool = False  # the design the shipped engine uses (underlined in the paper)


def base_controls(bundle, controls: Controls | None = None) -> Controls:
    """The shipped design: VQ-PAE (if the checkpoint has it), TG, window l = 10 (clamped to the model)."""
    c = controls or Controls()
    enc = c.encoder if c.encoder in bundle.denoisers else ("vqpae" if "vqpae" in bundle.denoisers else next(iter(bundle.denoisers)))
    return dataclasses.replace(c, encoder=enc, window=int(min(c.window, max_window(bundle))))


def max_window(bundle) -> int:
    """The largest window l the ablation tries: 20, or T - 4 for a model that attends to T tokens."""
    den = next(iter(bundle.denoisers.values()))
    return int(min(20, int(den.cfg.max_tokens) - 4))


def default_settings(bundle, controls: Controls | None = None, extra: Sequence[str] = (),
                     windows: Sequence[int] = (5, 10, 20)) -> list[Setting]:
    base = base_controls(bundle, controls)
    rows: list[Setting] = [Setting("Ours", "DiscoForcing", base, chosen=True)]
    if {"librosa", "vqpae"} <= set(bundle.denoisers):
        rows += [Setting("Music encoder", "Librosa", dataclasses.replace(base, encoder="librosa")),
                 Setting("Music encoder", "VQ-PAE", dataclasses.replace(base, encoder="vqpae"), chosen=base.encoder == "vqpae")]
    rows += [Setting("Guidance", "CFG", dataclasses.replace(base, sampler="cfg")),
             Setting("Guidance", "TG", dataclasses.replace(base, sampler="tg"), chosen=base.sampler == "tg")]
    wmax = max_window(bundle)
    for w in windows:
        rows.append(Setting("Denoising steps", f"{w}" if w <= wmax else f"{w} (clamped to {wmax})",
                            dataclasses.replace(base, window=int(min(w, wmax))), chosen=min(w, wmax) == base.window))
    # Beat lock (core.motion.beat_lock) is this project's addition after the sampler: the paper's
    # stream is its baseline row, measured in the same run as the shipped one.
    if base.beat_lock > 0.0 or base.hold:
        rows += [Setting("Beat lock", "off (the paper's stream)", dataclasses.replace(base, **PAPER_STREAM)),
                 Setting("Beat lock", f"{base.beat_lock:g}" + (" + hold" if base.hold else ""), base, chosen=True)]
    for name in extra:
        rows.append(Setting("Checkpoint", name, base, checkpoint=name))
    if bundle.ar is not None:
        rows.append(Setting("Baseline", "AR (GRU, no diffusion)", base, runner="ar"))
    return rows


# ----------------------------------------------------------------------------------- running
def _key(s: Setting) -> tuple:
    c = s.controls if s.runner == "df" else dataclasses.replace(s.controls, sampler="-", window=0, guidance=0.0)
    return (s.checkpoint, s.runner, tuple(sorted(dataclasses.asdict(c).items())))


def _row(metrics: dict, timing: dict, s: Setting | None, group: str, name: str, **extra) -> dict[str, Any]:
    row = {"group": group, "setting": name, "chosen": bool(s.chosen) if s else False}
    row.update({k: metrics.get(k) for k in METRICS})
    row.update(div_k_gt=metrics.get("div_k_gt"), div_g_gt=metrics.get("div_g_gt"),
               n_clips=metrics.get("n_pred_clips"), n_frames=metrics.get("n_pred_frames"))
    row.update({k: timing.get(k) for k in ("tick_ms_p50", "tick_ms_p99", "latency_frames", "latency_ms", "n_errors")})
    ctl = timing.get("controls") or {}
    if s is not None and s.runner == "df" and ctl:
        row["window"] = ctl.get("window")
        row["denoise_steps"] = int(ctl.get("window", 0)) * int(ctl.get("steps", 1))
    row["controls"] = ctl
    row["warnings"] = list(metrics.get("warnings", []))
    row.update(extra)
    return row


def run_ablations(checkpoints: dict[str, Any] | Any, corpus_dir: str | Path, work_dir: str | Path,
                  settings: Sequence[Setting] | None = None, controls: Controls | None = None,
                  max_clips: int | None = None, seconds_cap: float | None = None, seed: int = 0,
                  split: str = "test", reference_split: str = "train", protocol: str | None = None,
                  windows: Sequence[int] = (5, 10, 20), verbose: bool = False) -> dict[str, Any]:
    """All rows (see the module doc). ``checkpoints``: a checkpoint (dir / Bundle / None) or a
    dict name -> checkpoint with the main one under ``"main"``. Generated clips go to
    ``work_dir/<row>/``. Returns {"rows": [...], "reference": ..., "protocol": ..., ...}."""
    from core.eval.evaluate import evaluate_dirs

    if not isinstance(checkpoints, dict):
        checkpoints = {"main": checkpoints}
    if "main" not in checkpoints:
        raise ValueError("checkpoints needs a 'main' entry")
    bundles = {k: resolve_bundle(v) for k, v in checkpoints.items()}
    main = bundles["main"]
    work = Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    protocol = protocol or protocol_for(corpus_dir)
    ref_dir, ref_used = link_reference(corpus_dir, reference_split, work / "reference")
    extra = [k for k in checkpoints if k != "main"]
    settings = list(settings) if settings is not None else default_settings(main, controls, extra, windows)
    done: dict[tuple, tuple[Path, dict, dict]] = {}
    rows = []
    t_all = time.perf_counter()
    for b in bundles.values():
        warm_up(b)
    for i, s in enumerate(settings):
        key = _key(s)
        if key not in done:
            b = bundles[s.checkpoint]
            ctl = s.controls
            if s.runner == "df":
                ctl = base_controls(b, ctl)  # an extra checkpoint may lack the main's encoder
            d = work / f"row{len(done):02d}_{''.join(ch if ch.isalnum() else '_' for ch in s.group + '_' + s.name)}"
            t0 = time.perf_counter()
            paths = generate_split(corpus_dir, split, d, b, ctl, max_clips=max_clips, seconds_cap=seconds_cap,
                                     seed=seed, stream_factory=ar_factory if s.runner == "ar" else None, verbose=verbose)
            metrics = evaluate_dirs(d, ref_dir, protocol=protocol)
            timing = timing_of(paths)
            timing["wall_s"] = time.perf_counter() - t0
            done[key] = (d, metrics, timing)
            log(verbose, f"ablation {s.group} / {s.name}: fid_k {metrics['fid_k']}, bas {metrics['bas']}, "
                            f"tick p50 {timing['tick_ms_p50']:.1f} ms ({timing['wall_s']:.0f} s)")
        d, metrics, timing = done[key]
        rows.append(_row(metrics, timing, s, s.group, s.name, dir=str(d), runner=s.runner, checkpoint=s.checkpoint,
                         wall_s=timing["wall_s"]))
    # GT ceiling and shuffled-music floor
    gt_dir = work / "gt_test"
    gt_paths = write_gt_clips(corpus_dir, split, gt_dir, max_clips=max_clips, seconds_cap=seconds_cap)
    gt_metrics = evaluate_dirs(gt_dir, ref_dir, protocol=protocol)
    rows.insert(0, _row(gt_metrics, {}, None, "Reference", "Ground truth (test split)", dir=str(gt_dir), runner="gt"))
    if len(gt_paths) >= 2:
        tracks = [load_track(c) for c in corpus_clips(corpus_dir, split)[: max_clips or None]]
        rolled = [tracks[(j + 1) % len(tracks)].beats for j in range(len(tracks))]
        sh_dir = work / "gt_shuffled_music"
        write_gt_clips(corpus_dir, split, sh_dir, max_clips=max_clips, seconds_cap=seconds_cap, beats_from=rolled)
        sh = evaluate_dirs(sh_dir, ref_dir, protocol=protocol)
        floor = {k: None for k in METRICS}
        floor.update(bas=sh["bas"], n_pred_clips=sh["n_pred_clips"], n_pred_frames=sh["n_pred_frames"],
                     warnings=sh["warnings"])
        rows.insert(1, _row(floor, {}, None, "Reference", "GT motion, shuffled music (BAS floor)",
                            dir=str(sh_dir), runner="gt-shuffled"))
    return {"rows": rows, "reference_split": ref_used, "reference_dir": str(ref_dir), "protocol": protocol,
            "split": split, "max_clips": max_clips, "seconds_cap": seconds_cap, "seed": seed,
            "n_generated_settings": len(done), "wall_s": time.perf_counter() - t_all}
