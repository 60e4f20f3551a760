"""Training recipes: ``train_vae``, ``train_music`` (the VQ-PAE, ``core.train.music``), ``train_df``,
``train_rollout`` (own-history fine-tune of a trained df; the shipped recipe runs it on
df_vqpae), ``train_ar``
and ``train_all`` (the shipped recipe, in order, into one checkpoint dir).

Every recipe reads a corpus dir, writes its shipped EMA weights as ``<out>/<name>.safetensors``
+ ``.json`` and keeps resumable state, ``log.jsonl``, ``report.json`` and ``loss.png`` in
``<out>/train_<name>/`` (see core.train.runtime). Running the same command again resumes.

Presets: ``tiny`` (seconds, for tests) and ``default`` (the shipped recipe; step counts are set
from measured it/s so that vae + music + df_vqpae + its rollout fine-tune + df_librosa + ar fit
in about 70 minutes on a 2-core CPU).
"""
from __future__ import annotations

import dataclasses
import shutil
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from core.data.dataset import FrameCrops, LatentCrops, encode_latents, load_corpus, music_features
from core.model.ar_baseline import ARBaseline, ARConfig
from core.model.checkpoint import load_module, read_meta, save_module, save_tensors
from core.model.denoiser import Denoiser, DenoiserConfig
from core.model.schedules import ScheduleConfig, sample_hybrid_schedule
from core.model.vae import MotionVAE, VAEConfig
from core.motion.normalize import Normalizer
from core.train.rollout import RolloutConfig, RolloutPool
from core.train.runtime import TrainConfig, barrier, run, setup


@dataclass
class Preset:
    vae: VAEConfig
    vae_train: TrainConfig
    df: DenoiserConfig
    schedule: ScheduleConfig
    df_train: dict[str, TrainConfig]  # by music encoder
    ar: ARConfig
    ar_train: TrainConfig
    music_steps: int | None = None  # None: core.audio's own preset decides
    # rollout fine-tune of df_<encoder> (core.train.rollout), by music encoder; absent: none
    rollout_train: dict[str, TrainConfig] = dataclasses.field(default_factory=dict)
    rollout: RolloutConfig = RolloutConfig()
    # denoiser output by music encoder where it differs from df.prediction
    df_prediction: dict[str, str] = dataclasses.field(default_factory=dict)


PRESETS: dict[str, Preset] = {
    "tiny": Preset(
        vae=VAEConfig(latent_dim=8, channels=32, enc_layers=1, dec_dilations=(1, 2)),
        vae_train=TrainConfig(steps=12, batch=4, lr=3e-3, warmup=2, crop=24, log_every=4, val_every=6, ckpt_every=6, val_batches=1),
        df=DenoiserConfig(d_model=32, n_layers=1, n_heads=2, max_tokens=12, window=4, l_ctx=2, l_hist=4),
        schedule=ScheduleConfig(window=(2, 4), l_ctx=(1, 3), l_hist=(1, 4)),
        df_train={e: TrainConfig(steps=12, batch=4, lr=3e-3, warmup=2, p_short_crop=0.2, log_every=4, val_every=6,
                                 ckpt_every=6, val_batches=1) for e in ("vqpae", "librosa")},
        ar=ARConfig(hidden=32, n_layers=1),
        ar_train=TrainConfig(steps=8, batch=4, lr=3e-3, warmup=2, crop=16, log_every=4, val_every=4, ckpt_every=4, val_batches=1),
        music_steps=10,
        rollout_train={e: TrainConfig(steps=6, batch=4, lr=1e-4, warmup=1, min_lr_frac=1.0, log_every=2, val_every=3,
                                      ckpt_every=3, val_batches=1) for e in ("vqpae", "librosa")},
        rollout=RolloutConfig(rows=2, streams=3, forced=3, free=10, min_free=8, every=2, reuse=1),
        df_prediction={"librosa": "x0"},  # as the default's
    ),
    # Sized for a shared 2-core CPU: each stage has a wall-clock budget (see TrainConfig.time_budget_s)
    # and a step cap. Budgets: vae 10 min, df_vqpae 34 min (its validation loss still falls at
    # 24 min), its rollout fine-tune 10 min, df_librosa 10 min, ar 3 min (+ music ~2.5 min,
    # core.audio's) = ~70 min.
    "default": Preset(
        vae=VAEConfig(),
        vae_train=TrainConfig(steps=6000, batch=32, lr=1e-3, warmup=200, crop=64, val_every=500, ckpt_every=500,
                              time_budget_s=600),
        df=DenoiserConfig(),
        schedule=ScheduleConfig(),
        df_train={
            "vqpae": TrainConfig(steps=40000, batch=32, lr=5e-4, warmup=300, p_short_crop=0.1, p_event_crop=0.25,
                                 val_every=1000, ckpt_every=500, time_budget_s=2040),
            "librosa": TrainConfig(steps=20000, batch=32, lr=5e-4, warmup=300, p_short_crop=0.1, p_event_crop=0.25,
                                   val_every=1000, ckpt_every=500, time_budget_s=600),
        },
        ar=ARConfig(),
        ar_train=TrainConfig(steps=1500, batch=32, lr=1e-3, warmup=100, crop=64, p_event_crop=0.25, val_every=500,
                             ckpt_every=500, time_budget_s=180),
        # `train rollout` (a `train all` stage): 10 min at a constant small LR from the trained
        # df_vqpae, a quarter of every batch own-history rows (rollouts take ~40% of the time).
        rollout_train={"vqpae": TrainConfig(steps=20000, batch=32, lr=1e-4, warmup=50, min_lr_frac=1.0, ema_decay=0.998,
                                            p_event_crop=0.25, val_every=1000, ckpt_every=500, time_budget_s=600)},
        rollout=RolloutConfig(),
        # v-prediction (the default) + the rollout fine-tune for the shipped encoder: the pair keeps
        # the corpus's energy free-running and stands still in a mute. The librosa baseline has no
        # rollout stage, and a v-model without one slides, so it is x0.
        df_prediction={"librosa": "x0"},
    ),
}

def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (choose from {sorted(PRESETS)})")
    return PRESETS[name]


def _with_steps(tc: TrainConfig, steps: int | None, budget_scale: float | None = 1.0) -> TrainConfig:
    """Apply --steps and --budget-scale (0 or None: no wall-clock budget, run every step)."""
    if tc.time_budget_s is not None:
        tc = replace(tc, time_budget_s=tc.time_budget_s * budget_scale if budget_scale else None)
    if steps is None:
        return tc
    if steps < 1:
        raise ValueError(f"--steps must be >= 1, got {steps}")
    return replace(tc, steps=steps, warmup=min(tc.warmup, max(1, steps // 10)))


def _splits(data_dir: Path):
    train = load_corpus(data_dir, ("train",))
    try:
        val = load_corpus(data_dir, ("val",))
    except ValueError:  # no val clips: validate on the training clips
        val = train
    return train, val


def _val_fn(sample: Callable[[torch.Generator], tuple], loss: Callable[[torch.nn.Module, tuple, torch.Generator], torch.Tensor],
            n_batches: int) -> Callable[[torch.nn.Module], float]:
    """Validation loss of a module on fixed batches (same generator seeds every time)."""
    batches = []
    for i in range(n_batches):
        g = torch.Generator().manual_seed(10_000 + i)
        batches.append(sample(g))

    @torch.no_grad()
    def fn(model: torch.nn.Module) -> float:
        vals = []
        for i, b in enumerate(batches):
            vals.append(float(loss(model, b, torch.Generator().manual_seed(20_000 + i))))
        return float(np.mean(vals))

    return fn


# -- VAE ---------------------------------------------------------------------------------------
def train_vae(data_dir, out_dir, preset: str = "default", steps: int | None = None, device: str = "auto", seed: int = 0,
              resume: bool = True, callback=None, threads: int | None = 2, budget_scale: float | None = 1.0) -> dict[str, Any]:
    """Fit the feature normalizer, train the VAE, write vae.*, feature_norm, latent_norm."""
    P = get_preset(preset)
    tc = _with_steps(P.vae_train, steps, budget_scale)
    dev, d = setup(device, threads)
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    train, val = _splits(data_dir)
    norm = Normalizer.fit(np.concatenate([c.features for c in train]))
    if d.main:
        out_dir.mkdir(parents=True, exist_ok=True)
        norm.save(out_dir / "feature_norm.safetensors")
    crops, vcrops = FrameCrops(train, norm, tc.crop), FrameCrops(val, norm, tc.crop)
    torch.manual_seed(seed)
    model = MotionVAE(P.vae)

    def batch_loss(lm, g):
        return lm(crops.sample(tc.batch, g).to(dev), g)

    val_fn = _val_fn(lambda g: vcrops.sample(tc.batch, g), lambda m, b, g: m.loss(b.to(dev), g)[1]["rec"], tc.val_batches)
    ema, report = run("vae", model, batch_loss, val_fn, tc, out_dir, dev, d, seed, resume, callback,
                      meta={"preset": preset, "clips": len(train)})
    if d.main:
        save_module(out_dir / "vae", ema.cpu(), "vae", extra={"preset": preset, "receptive_field": P.vae.receptive_field})
        mus = encode_latents(ema, train, norm)
        lnorm = Normalizer.fit(np.concatenate(mus), eps=1e-3)
        save_tensors(out_dir / "latent_norm.safetensors", {"mean": torch.from_numpy(lnorm.mean), "std": torch.from_numpy(lnorm.std)})
        report["latent_std_mean"] = float(np.mean(lnorm.std))
    barrier(d)
    return report


# -- music ---------------------------------------------------------------------------------------
def train_music(data_dir, out_dir, preset: str = "default", steps: int | None = None, device: str = "auto", seed: int = 0,
                config: dict[str, Any] | None = None):
    """Train the VQ-PAE music encoder (``core.train.music``) into ``out_dir``; ``config``:
    ``VQPAEConfig`` fields over the preset's."""
    from core.train.music import train_music as _train_music

    if steps is None:
        steps = get_preset(preset).music_steps
    return _train_music(data_dir, out_dir, preset, steps, device, seed, config=config)


def make_music_encoder(kind: str, music_dir: Path):
    """The music encoder of ``kind`` (core.audio.make_encoder, imported lazily)."""
    try:
        from core.audio import make_encoder
    except ImportError as e:
        raise RuntimeError(f"music encoder is not available (core.audio: {e})") from e
    return make_encoder(kind, music_dir)


def _shares(clips, recorded_share: float | None) -> dict[str, Any]:
    """LatentCrops' keyword arguments for a share of crops from recorded songs (none: by length)."""
    if recorded_share is None:
        return {}
    return {"groups": [c.source for c in clips], "shares": {"recorded": float(recorded_share)}}


def _latent_data(data_dir: Path, out_dir: Path, vae_dir: Path, music_dir: Path, encoder: str, music_encoder, d):
    """(vae, train/val latents normalized, train/val music feats)."""
    train, val = _splits(data_dir)
    if music_encoder is None and encoder == "vqpae" and not (music_dir / "music.safetensors").exists():
        raise FileNotFoundError(f"{music_dir}: no music.safetensors (train the VQ-PAE first: "
                                f"`discoforcing train music --data ... --out {music_dir}`, or pass --music DIR)")
    for need in ("vae.json", "vae.safetensors", "feature_norm.safetensors", "latent_norm.safetensors"):
        if not (vae_dir / need).exists():
            raise FileNotFoundError(f"{vae_dir}: no {need} (train the VAE first: `discoforcing train vae --out {vae_dir}`, or pass --vae DIR)")
    enc = music_encoder if music_encoder is not None else make_music_encoder(encoder, music_dir)
    vae = load_module(vae_dir / "vae", kind="vae")
    norm = Normalizer.load(vae_dir / "feature_norm.safetensors")
    ln = Normalizer.load(vae_dir / "latent_norm.safetensors")
    lat = lambda cs: [ln.normalize(m) for m in encode_latents(vae, cs, norm)]  # noqa: E731
    cache = out_dir / "cache"
    if not d.main:
        barrier(d)  # rank 0 fills the cache first
    mus_tr = music_features(train, enc.encode_offline, encoder, music_dir, cache)
    mus_va = music_features(val, enc.encode_offline, encoder, music_dir, cache) if val is not train else mus_tr
    if d.main:
        barrier(d)
    return vae, lat(train), (lat(val) if val is not train else None), mus_tr, mus_va, train


def _df_val_fn(vcrops: LatentCrops, sched: ScheduleConfig, N: int, tc: TrainConfig, dev) -> Callable[[torch.nn.Module], float]:
    """Validation loss of a denoiser on fixed hybrid-schedule batches of ``vcrops``."""
    def vsample(g):
        z, c = vcrops.sample(tc.batch, g)
        return z, c, sample_hybrid_schedule(tc.batch, N, sched, g)[0]

    return _val_fn(vsample, lambda m, b, g: m.loss(b[0].to(dev), b[1].to(dev), b[2].to(dev), g)[0], tc.val_batches)


def _music_stats(mus: list[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    m = Normalizer.fit(np.concatenate(mus), eps=1e-2)
    return torch.from_numpy(m.mean), torch.from_numpy(m.std)


# -- diffusion forcing -----------------------------------------------------------------------------
def train_df(data_dir, out_dir, encoder: str = "vqpae", vae_dir=None, music_dir=None, preset: str = "default",
             steps: int | None = None, device: str = "auto", seed: int = 0, prediction: str | None = None,
             schedule: str = "hybrid", resume: bool = True, callback=None, music_encoder=None,
             threads: int | None = 2, budget_scale: float | None = 1.0,
             recorded_share: float | None = None) -> dict[str, Any]:
    """Train the latent diffusion-forcing denoiser on ``encoder`` music features -> df_<encoder>.*

    ``recorded_share``: the share of training crops drawn from recorded songs (clips whose
    source is "recorded"); None draws every clip in proportion to its length.

    ``vae_dir`` (default ``out_dir``) holds vae.*, feature_norm, latent_norm; ``music_dir``
    (default ``out_dir``) the music encoder checkpoint. ``music_encoder`` (an object with
    ``encode_offline(audio) -> (T, D)``) overrides core.audio.make_encoder (tests)."""
    if encoder not in ("vqpae", "librosa"):
        raise ValueError(f"--encoder must be vqpae or librosa, got {encoder!r}")
    if schedule not in ("hybrid", "random"):
        raise ValueError(f"--schedule must be hybrid or random, got {schedule!r}")
    P = get_preset(preset)
    tc = _with_steps(P.df_train[encoder], steps, budget_scale)
    dev, d = setup(device, threads)
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    vae_dir = Path(vae_dir) if vae_dir is not None else out_dir
    music_dir = Path(music_dir) if music_dir is not None else out_dir
    vae, lat_tr, lat_va, mus_tr, mus_va, train_clips = _latent_data(data_dir, out_dir, vae_dir, music_dir, encoder, music_encoder, d)
    n_clips = len(train_clips)
    events = [c.transitions() for c in train_clips]
    cfg = replace(P.df, latent_dim=vae.cfg.latent_dim, music_dim=int(mus_tr[0].shape[1]), music_encoder=encoder,
                  prediction=prediction or P.df_prediction.get(encoder, P.df.prediction))
    sched = P.schedule if schedule == "hybrid" else replace(P.schedule, p_random=1.0, p_mono=0.0, p_trap=0.0)
    torch.manual_seed(seed)
    model = Denoiser(cfg)
    model.music_mean.copy_(_music_stats(mus_tr)[0])
    model.music_std.copy_(_music_stats(mus_tr)[1])
    crops = LatentCrops(lat_tr, mus_tr, cfg.max_tokens, events, tc.p_event_crop, **_shares(train_clips, recorded_share))
    vcrops = LatentCrops(lat_va, mus_va, cfg.max_tokens) if lat_va is not None else crops
    N = cfg.max_tokens

    def batch_loss(lm, g):
        z, c = crops.sample(tc.batch, g)
        n = N
        if tc.p_short_crop > 0 and float(torch.rand((), generator=g)) < tc.p_short_crop:
            n = int(torch.randint(1, N, (), generator=g))  # a stream that has just started
            z, c = z[:, -n:], c[:, -n:]
        k, _ = sample_hybrid_schedule(tc.batch, n, sched, g)
        return lm(z.to(dev), c.to(dev), k.to(dev), g)

    val_fn = _df_val_fn(vcrops, sched, N, tc, dev)
    name = f"df_{encoder}"
    ema, report = run(name, model, batch_loss, val_fn, tc, out_dir, dev, d, seed, resume, callback,
                      meta={"preset": preset, "encoder": encoder, "prediction": cfg.prediction, "schedule": schedule,
                            "clips": n_clips, **({"recorded_share": recorded_share} if recorded_share is not None else {})})
    if d.main:
        save_module(out_dir / name, ema.cpu(), "denoiser",
                    extra={"preset": preset, "schedule": dataclasses.asdict(sched), "train_schedule": schedule,
                           **({"recorded_share": recorded_share} if recorded_share is not None else {})})
    barrier(d)
    return report


# -- rollout fine-tune -------------------------------------------------------------------------------
def rollout_done(out_dir, encoder: str = "vqpae") -> bool:
    """Whether ``<out>/df_<encoder>`` is already the rollout fine-tune (its JSON says so)."""
    stem = Path(out_dir) / f"df_{encoder}"
    return stem.with_suffix(".json").exists() and "rollout" in read_meta(stem)


def train_rollout(data_dir, out_dir, encoder: str = "vqpae", vae_dir=None, music_dir=None, preset: str = "default",
                  steps: int | None = None, device: str = "auto", seed: int = 0, resume: bool = True, callback=None,
                  music_encoder=None, threads: int | None = 2, budget_scale: float | None = 1.0,
                  recorded_share: float | None = None) -> dict[str, Any]:
    """Fine-tune ``<out>/df_<encoder>`` on own-history rollouts (core.train.rollout) and write
    it back in place, its JSON extended with ``"rollout"`` (the settings). The weights it
    started from are kept as ``train_df_<encoder>_rollout/base.*``; running it again on a
    fine-tuned model is refused (train df again first). A resumed run refills its rollout
    pool from the saved weights, so it is not bit-identical to an uninterrupted one."""
    P = get_preset(preset)
    if encoder not in P.rollout_train:
        raise ValueError(f"preset {preset!r} has no rollout fine-tune for encoder {encoder!r} "
                         f"(it has {sorted(P.rollout_train)})")
    tc = _with_steps(P.rollout_train[encoder], steps, budget_scale)
    dev, d = setup(device, threads)
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    name = f"df_{encoder}"
    stem, state_dir = out_dir / name, out_dir / f"train_{name}_rollout"
    if not stem.with_suffix(".json").exists():
        raise FileNotFoundError(f"{out_dir}: no {name}.json (train it first: `discoforcing train df --encoder {encoder} --out {out_dir}`)")
    if rollout_done(out_dir, encoder):
        raise ValueError(f"{stem}.json: already rollout fine-tuned (its base is in {state_dir}/base.*); "
                         f"train df again to start over")
    base = state_dir / "base"
    if d.main:
        fresh = not base.with_suffix(".safetensors").exists() or (
            base.with_suffix(".safetensors").read_bytes() != stem.with_suffix(".safetensors").read_bytes())
        if fresh:  # a new base (first run, or df was retrained): old fine-tune state is stale
            shutil.rmtree(state_dir, ignore_errors=True)
            state_dir.mkdir(parents=True)
            for ext in (".safetensors", ".json"):
                shutil.copyfile(stem.with_suffix(ext), base.with_suffix(ext))
    barrier(d)
    vae_dir = Path(vae_dir) if vae_dir is not None else out_dir
    music_dir = Path(music_dir) if music_dir is not None else out_dir
    vae, lat_tr, lat_va, mus_tr, mus_va, train_clips = _latent_data(data_dir, out_dir, vae_dir, music_dir, encoder, music_encoder, d)
    model = load_module(base, kind="denoiser")
    cfg, meta = model.cfg, read_meta(base)
    sched = ScheduleConfig(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in meta.get("schedule", {}).items()})
    rc = P.rollout
    if not 0 < rc.rows < tc.batch:
        raise ValueError(f"rollout rows must be in [1, batch - 1] = [1, {tc.batch - 1}], got {rc.rows}")
    events = [c.transitions() for c in train_clips]
    share = _shares(train_clips, recorded_share)
    crops = LatentCrops(lat_tr, mus_tr, cfg.max_tokens, events, tc.p_event_crop, **share)
    vcrops = LatentCrops(lat_va, mus_va, cfg.max_tokens) if lat_va is not None else crops
    pool = RolloutPool(lat_tr, mus_tr, cfg.max_tokens, cfg.window, rc, events=events, p_event=tc.p_event_crop,
                       schedule=sched, **share)
    N, n_corpus = cfg.max_tokens, tc.batch - rc.rows
    model.train()

    def batch_loss(lm, g):
        z, c = crops.sample(n_corpus, g)
        k, _ = sample_hybrid_schedule(n_corpus, N, sched, g)
        zr, cr, kr, mr = pool.take(model, rc.rows, g)
        mask = torch.cat([torch.ones(n_corpus, N, dtype=torch.bool), mr])
        loss, logs = lm(torch.cat([z, zr]).to(dev), torch.cat([c, cr]).to(dev), torch.cat([k, kr]).to(dev), g,
                        loss_mask=mask.to(dev))
        return loss, {**logs, "refills": pool.refills}

    val_fn = _df_val_fn(vcrops, sched, N, tc, dev)
    ema, report = run(f"{name}_rollout", model, batch_loss, val_fn, tc, state_dir.parent, dev, d, seed, resume, callback,
                      meta={"preset": preset, "encoder": encoder, "clips": len(train_clips), "rollout": dataclasses.asdict(rc),
                            **({"recorded_share": recorded_share} if recorded_share is not None else {})})
    if d.main:
        extra = {k: v for k, v in meta.items() if k not in ("kind", "version", "config")}
        rs = {"rollout_recorded_share": recorded_share} if recorded_share is not None else {}
        save_module(stem, ema.cpu(), "denoiser", extra={**extra, "rollout": dataclasses.asdict(rc), **rs})
    barrier(d)
    return report


# -- AR baseline -------------------------------------------------------------------------------------
def train_ar(data_dir, out_dir, encoder: str = "vqpae", vae_dir=None, music_dir=None, preset: str = "default",
             steps: int | None = None, device: str = "auto", seed: int = 0, resume: bool = True, callback=None,
             music_encoder=None, threads: int | None = 2, budget_scale: float | None = 1.0) -> dict[str, Any]:
    """Train the GRU next-latent regressor (evaluation baseline) -> ar.*"""
    P = get_preset(preset)
    tc = _with_steps(P.ar_train, steps, budget_scale)
    dev, d = setup(device, threads)
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    vae_dir = Path(vae_dir) if vae_dir is not None else out_dir
    music_dir = Path(music_dir) if music_dir is not None else out_dir
    vae, lat_tr, lat_va, mus_tr, mus_va, train_clips = _latent_data(data_dir, out_dir, vae_dir, music_dir, encoder, music_encoder, d)
    n_clips = len(train_clips)
    cfg = replace(P.ar, latent_dim=vae.cfg.latent_dim, music_dim=int(mus_tr[0].shape[1]), music_encoder=encoder)
    crops = LatentCrops(lat_tr, mus_tr, tc.crop, [c.transitions() for c in train_clips], tc.p_event_crop)
    vcrops = LatentCrops(lat_va, mus_va, tc.crop) if lat_va is not None else crops
    torch.manual_seed(seed)
    model = ARBaseline(cfg)
    mm, ms = _music_stats(mus_tr)
    model.music_mean.copy_(mm)
    model.music_std.copy_(ms)

    def batch_loss(lm, g):
        z, c = crops.sample(tc.batch, g)
        return lm(z.to(dev), c.to(dev), g)

    val_fn = _val_fn(lambda g: vcrops.sample(tc.batch, g), lambda m, b, g: m.loss(b[0].to(dev), b[1].to(dev), g)[0], tc.val_batches)
    ema, report = run("ar", model, batch_loss, val_fn, tc, out_dir, dev, d, seed, resume, callback,
                      meta={"preset": preset, "encoder": encoder, "clips": n_clips})
    if d.main:
        save_module(out_dir / "ar", ema.cpu(), "ar", extra={"preset": preset})
    barrier(d)
    return report


# -- everything --------------------------------------------------------------------------------------
def train_all(data_dir, out_dir, preset: str = "default", device: str = "auto", seed: int = 0,
              encoders: tuple[str, ...] = ("vqpae", "librosa"), with_ar: bool = True, music_encoders: dict | None = None,
              threads: int | None = 2, budget_scale: float | None = 1.0, recorded_share: float | None = None,
              music_config: dict[str, Any] | None = None, vae_data: str | Path | None = None) -> dict[str, Any]:
    """The shipped recipe: vae -> music (VQ-PAE) -> df per encoder -> the rollout fine-tune of
    those the preset has one for -> ar, into ``out_dir``. Each stage resumes if its state
    exists; a finished stage is skipped. ``recorded_share`` goes to the denoiser stages,
    ``music_config`` (``VQPAEConfig`` fields) to the VQ-PAE. ``vae_data`` (default
    ``data_dir``) is the corpus the VAE and its normalizers are fitted on: a VAE trained on
    recorded clips too cost the synthesized beat (docs/experiments/recorded_music.md)."""
    out_dir = Path(out_dir)
    times: dict[str, Any] = {}

    def done(name: str) -> bool:
        return (out_dir / f"{name}.json").exists() and (out_dir / f"train_{name}" / "report.json").exists()

    def stage(name: str, fn, finished=None):
        t = time.perf_counter()
        if (finished or done)(name):
            print(f"[train all] {name}: already trained, skipping", file=sys.stderr)
            times[name] = "skipped"
            return
        print(f"[train all] {name} ...", file=sys.stderr)
        fn()
        times[name] = round(time.perf_counter() - t, 1)

    me = music_encoders or {}
    vae_data = data_dir if vae_data is None else vae_data
    stage("vae", lambda: train_vae(vae_data, out_dir, preset, device=device, seed=seed, threads=threads, budget_scale=budget_scale))
    if "vqpae" in encoders and "vqpae" not in me:
        t = time.perf_counter()
        if (out_dir / "music.json").exists():
            times["music"] = "skipped"
        else:
            print("[train all] music ...", file=sys.stderr)
            train_music(data_dir, out_dir, preset, device=device, seed=seed, config=music_config)
            times["music"] = round(time.perf_counter() - t, 1)
    for enc in encoders:
        stage(f"df_{enc}", lambda enc=enc: train_df(data_dir, out_dir, enc, preset=preset, device=device, seed=seed,
                                                   music_encoder=me.get(enc), threads=threads, budget_scale=budget_scale,
                                                   recorded_share=recorded_share))
    for enc in (e for e in encoders if e in get_preset(preset).rollout_train):
        # the fine-tune writes df_<enc> in place: its JSON says whether it is done
        stage(f"df_{enc}_rollout", lambda enc=enc: train_rollout(
            data_dir, out_dir, enc, preset=preset, device=device, seed=seed, music_encoder=me.get(enc), threads=threads,
            budget_scale=budget_scale, recorded_share=recorded_share), finished=lambda _, enc=enc: rollout_done(out_dir, enc))
    if with_ar:
        enc = encoders[0]
        stage("ar", lambda: train_ar(data_dir, out_dir, enc, preset=preset, device=device, seed=seed,
                                     music_encoder=me.get(enc), threads=threads, budget_scale=budget_scale))
    return {"out": str(out_dir), "stage_seconds": times}
