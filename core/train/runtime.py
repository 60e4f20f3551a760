"""Training plumbing shared by every recipe: device and DDP setup, EMA, resumable state,
Ctrl-C handling, logging (log.jsonl, report.json, loss.png).

Determinism and resume: all randomness of a step (crops, schedules, noise, condition
dropout) comes from a generator seeded by (seed, step, rank), so a run resumed from step s
repeats exactly what an uninterrupted run would have done. The resumable state lives in
``<out>/train_<name>/``: ``model.safetensors`` (raw weights), ``ema.safetensors``,
``optimizer.safetensors`` + ``optimizer.json`` (AdamW state, no pickles), ``state.json``
(step, seed, world size). The shipped weights (written by the recipe) are the EMA ones.
"""
from __future__ import annotations

import copy
import json
import math
import os
import signal
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import torch
import torch.distributed as dist
import torch.nn as nn

from core.model.checkpoint import load_state_checked, load_tensors, save_tensors, write_json


@dataclass
class TrainConfig:
    steps: int = 1000
    batch: int = 64
    lr: float = 1e-3
    warmup: int = 100
    min_lr_frac: float = 0.1  # cosine decay to lr * min_lr_frac
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    crop: int = 64  # frames per training crop (VAE, AR); the DF crop is DenoiserConfig.max_tokens
    p_short_crop: float = 0.0  # DF: fraction of steps trained on a shorter buffer (stream start)
    p_event_crop: float = 0.0  # DF/AR: share of crops ending just after the music stops or restarts
    log_every: int = 25
    val_every: int = 250
    ckpt_every: int = 500
    val_batches: int = 4
    # wall-clock budget (seconds, over all resumed pieces of the run). When set, the cosine
    # decay follows max(step / steps, elapsed / budget) and training stops at the budget, so a
    # slow or shared machine still finishes on time with an annealed LR (not bit-reproducible).
    time_budget_s: float | None = None


# -- device and processes --------------------------------------------------------------
@dataclass(frozen=True)
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def setup(device: str = "auto", threads: int | None = 2) -> tuple[torch.device, Dist]:
    """Pick the device (auto = cuda if available) and join the process group under torchrun
    (env WORLD_SIZE > 1: gloo on CPU, nccl on CUDA)."""
    if device not in ("auto", "cpu", "cuda") and not device.startswith("cuda:"):
        raise ValueError(f"--device must be auto, cpu or cuda, got {device!r}")
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError("--device cuda requested but CUDA is not available")
    world = int(os.environ.get("WORLD_SIZE", "1"))
    d = Dist()
    if world > 1:
        d = Dist(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")))
        if device.startswith("cuda"):
            torch.cuda.set_device(d.local_rank)
            device = f"cuda:{d.local_rank}"
        if not dist.is_initialized():
            dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
    if threads is not None and not device.startswith("cuda"):
        local = int(os.environ.get("LOCAL_WORLD_SIZE", str(d.world)))
        torch.set_num_threads(max(1, threads // max(1, local)))  # share the cores between local ranks
    return torch.device(device), d


def barrier(d: Dist) -> None:
    if d.world > 1 and dist.is_initialized():
        dist.barrier()


def step_generator(seed: int, step: int, rank: int, device: torch.device | None = None) -> torch.Generator:
    g = torch.Generator(device="cpu")
    g.manual_seed((seed * 1_000_003 + step * 7919 + rank * 104_729) % (2**63 - 1))
    return g


class LossModule(nn.Module):
    """Routes DDP's forward to ``model.loss`` so gradients are synchronized."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, *args, **kwargs):
        return self.model.loss(*args, **kwargs)


@torch.no_grad()
def ema_update(ema: nn.Module, model: nn.Module, decay: float) -> None:
    for e, p in zip(ema.parameters(), model.parameters()):
        e.lerp_(p, 1.0 - decay)
    for e, b in zip(ema.buffers(), model.buffers()):
        e.copy_(b)


def progress(step: int, elapsed: float, tc: TrainConfig) -> float:
    p = (step - tc.warmup) / max(1, tc.steps - tc.warmup)
    if tc.time_budget_s:
        p = max(p, elapsed / tc.time_budget_s)
    return min(1.0, max(0.0, p))


def lr_at(step: int, tc: TrainConfig, p: float | None = None) -> float:
    if step < tc.warmup:
        return tc.lr * (step + 1) / tc.warmup
    p = progress(step, 0.0, tc) if p is None else p
    return tc.lr * (tc.min_lr_frac + (1 - tc.min_lr_frac) * 0.5 * (1 + math.cos(math.pi * p)))


# -- optimizer state without pickles -----------------------------------------------------
def save_optimizer(opt: torch.optim.Optimizer, stem: Path) -> None:
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for pid, st in sd["state"].items():
        for key, v in st.items():
            if torch.is_tensor(v):
                tensors[f"{pid}.{key}"] = v
            else:
                scalars[f"{pid}.{key}"] = v
    save_tensors(stem.with_suffix(".safetensors"), tensors)
    write_json(stem.with_suffix(".json"), {"param_groups": sd["param_groups"], "scalars": scalars})


def load_optimizer(opt: torch.optim.Optimizer, stem: Path) -> None:
    tensors = load_tensors(stem.with_suffix(".safetensors"))
    meta = json.loads(stem.with_suffix(".json").read_text())
    state: dict[int, dict[str, Any]] = {}
    for name, v in list(tensors.items()) + list(meta["scalars"].items()):
        pid, key = name.split(".", 1)
        state.setdefault(int(pid), {})[key] = v
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


# -- the loop ------------------------------------------------------------------------------
class _Stop:
    """First Ctrl-C: finish the current step, save, raise KeyboardInterrupt. Second: default."""

    def __init__(self):
        self.flag = False
        self._old = None

    def __enter__(self):
        try:
            self._old = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread
            self._old = None
        return self

    def _handle(self, signum, frame):
        if self.flag:
            raise KeyboardInterrupt
        self.flag = True
        print("\ninterrupt: saving a resumable checkpoint after this step (Ctrl-C again to abort)", file=sys.stderr)

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def run(
    name: str,
    model: nn.Module,
    batch_loss: Callable[[nn.Module, torch.Generator], tuple[torch.Tensor, dict[str, float]]],
    val_loss: Callable[[nn.Module], float] | None,
    tc: TrainConfig,
    out_dir: Path,
    device: torch.device,
    d: Dist,
    seed: int = 0,
    resume: bool = True,
    callback: Callable[[int], None] | None = None,
    meta: dict[str, Any] | None = None,
) -> tuple[nn.Module, dict[str, Any]]:
    """Train ``model`` for ``tc.steps`` steps; returns (EMA model, report dict).

    ``batch_loss(loss_module, generator)`` draws a batch and returns (loss, logs): call
    ``loss_module(...)`` (it forwards to ``model.loss``) so DDP syncs gradients.
    ``callback(step)`` runs after each completed step (tests raise KeyboardInterrupt there).
    """
    state_dir = Path(out_dir) / f"train_{name}"
    model.to(device)
    ema = copy.deepcopy(model).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    decay, no_decay = [], []
    for n, p in model.named_parameters():
        (decay if p.dim() >= 2 and not n.endswith(("pos", "ada_table")) else no_decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": tc.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
                            lr=tc.lr, betas=(0.9, 0.99))
    start, elapsed0 = 0, 0.0
    if resume and (state_dir / "state.json").exists():
        st = json.loads((state_dir / "state.json").read_text())
        load_state_checked(model, load_tensors(state_dir / "model.safetensors"), str(state_dir / "model.safetensors"))
        load_state_checked(ema, load_tensors(state_dir / "ema.safetensors"), str(state_dir / "ema.safetensors"))
        load_optimizer(opt, state_dir / "optimizer")
        start = int(st["step"])
        elapsed0 = float(st.get("elapsed_s", 0.0))
        if d.main:
            print(f"[{name}] resuming from step {start} ({state_dir})", file=sys.stderr)
    elif d.main and state_dir.exists():
        (state_dir / "log.jsonl").unlink(missing_ok=True)
    loss_mod: nn.Module = LossModule(model)
    if d.world > 1:
        from torch.nn.parallel import DistributedDataParallel as DDP

        loss_mod = DDP(loss_mod, device_ids=[device.index] if device.type == "cuda" else None)
    if d.main:
        state_dir.mkdir(parents=True, exist_ok=True)
    log_path = state_dir / "log.jsonl"

    def log(rec: dict[str, Any]) -> None:
        if d.main:
            with open(log_path, "a") as fh:
                fh.write(json.dumps(rec) + "\n")

    def save_state(step: int) -> None:
        if not d.main:
            return
        el = elapsed0 + time.perf_counter() - t0
        save_tensors(state_dir / "model.safetensors", model.state_dict())
        save_tensors(state_dir / "ema.safetensors", ema.state_dict())
        save_optimizer(opt, state_dir / "optimizer")
        write_json(state_dir / "state.json", {"step": step, "seed": seed, "steps": tc.steps, "world": d.world, "elapsed_s": el,
                                              "train": asdict(tc), **(meta or {})})

    def validate(step: int) -> float | None:
        if val_loss is None or not d.main:
            return None
        v = float(val_loss(ema))
        log({"step": step, "val_loss": v})
        return v

    from tqdm import tqdm

    bar = tqdm(total=tc.steps, initial=start, desc=name, disable=not d.main, mininterval=2.0, dynamic_ncols=True, file=sys.stderr)
    t0, step, smooth, last_val, stopped_by = time.perf_counter(), start, None, None, "steps"
    sync = torch.zeros(2, device=device)  # [progress, stop] from rank 0 so every rank agrees
    model.train()
    with _Stop() as stop:
        try:
            while step < tc.steps:
                elapsed = elapsed0 + time.perf_counter() - t0
                if d.world == 1 and tc.time_budget_s is not None and elapsed >= tc.time_budget_s:
                    stopped_by = "time_budget"
                    break
                sync[0] = progress(step, elapsed, tc)
                if d.world > 1:
                    dist.broadcast(sync, 0)
                lr = lr_at(step, tc, float(sync[0]))
                for gr in opt.param_groups:
                    gr["lr"] = lr
                g = step_generator(seed, step, d.rank)
                loss, logs = batch_loss(loss_mod, g)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                gn = torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
                opt.step()
                ema_update(ema, model, min(tc.ema_decay, (1 + step) / (10 + step)))
                step += 1
                li = float(loss.item())
                smooth = li if smooth is None else 0.98 * smooth + 0.02 * li
                bar.update(1)
                if step % tc.log_every == 0 or step == tc.steps:
                    el = time.perf_counter() - t0
                    log({"step": step, "loss": li, "loss_smooth": smooth, "lr": lr, "grad_norm": float(gn),
                         "it_s": (step - start) / max(el, 1e-9), **logs})
                    bar.set_postfix(loss=f"{smooth:.4f}", refresh=False)
                if step % tc.val_every == 0 and step < tc.steps:
                    last_val = validate(step)
                if step % tc.ckpt_every == 0 and step < tc.steps:
                    save_state(step)
                if callback is not None:
                    callback(step)
                if d.world > 1:
                    f = torch.tensor([float(stop.flag)], device=device)
                    dist.all_reduce(f)
                    stop.flag = bool(f.item() > 0)
                    if tc.time_budget_s is not None:  # rank 0's clock decides for everyone
                        tb = torch.tensor([elapsed0 + time.perf_counter() - t0], device=device)
                        dist.broadcast(tb, 0)
                        if tb.item() >= tc.time_budget_s:
                            stopped_by = "time_budget"
                            break
                if stop.flag:
                    raise KeyboardInterrupt
        except KeyboardInterrupt:
            bar.close()
            save_state(step)
            if d.main:
                print(f"[{name}] interrupted at step {step}; resume with the same command (state in {state_dir})", file=sys.stderr)
            raise
    bar.close()
    wall = time.perf_counter() - t0
    last_val = validate(step) if val_loss is not None else last_val
    save_state(step)
    report = {"name": name, "steps": step, "resumed_from": start, "stopped_by": stopped_by,
              "elapsed_s_total": elapsed0 + wall, "train_loss_smooth": smooth, "val_loss": last_val,
              "wall_s": wall, "it_s": (step - start) / max(wall, 1e-9), "device": str(device), "world": d.world,
              "batch": tc.batch, "params": sum(p.numel() for p in model.parameters()), **(meta or {})}
    if d.main:
        write_json(state_dir / "report.json", report)
        plot_log(log_path, state_dir / "loss.png", name)
    return ema, report


def plot_log(log_path: Path, png: Path, title: str) -> None:
    if not log_path.exists():
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = [json.loads(x) for x in log_path.read_text().splitlines() if x.strip()]
    tr = [(r["step"], r["loss_smooth"]) for r in recs if "loss_smooth" in r]
    va = [(r["step"], r["val_loss"]) for r in recs if "val_loss" in r]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if tr:
        ax.plot(*zip(*tr), label="train (smoothed)")
    if va:
        ax.plot(*zip(*va), "o-", label="val (EMA)")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
