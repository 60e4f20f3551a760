"""The real-time engine: one background thread that turns the audio playhead into frames.

Each tick (one per 30 Hz music frame): read the hop of audio that ends at the playhead,
encode it causally, take one sampler step, decode the emitted latent, run FK, publish a
``Frame``. Live controls are an immutable ``Controls`` snapshot swapped atomically and read
once per tick; no lock is held while the model runs. Offline runs (tests, ``generate``,
``eval``, ``bench``) drive the same ``tick()`` from a virtual clock as fast as the CPU
allows, so the real-time path and the tested path are one code path.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import torch

from core.audio import HOP, SR
from core.model.vae import NumpyStreamingDecoder
from core.audio.beat_tracker import BeatTracker
from core.motion.beat_lock import BeatLock, BeatLockParams
from core.motion.fk import forward_kinematics
from core.motion.ik import ground_pose
from core.motion.rep272 import StreamingDecoder272
from core.motion.smoothing import OneEuroPose
from core.motion.skeleton import REST_OFFSETS
from core.sampling.fifo import SamplerParams, StreamingSampler

from core.timebase import FPS


@dataclass(frozen=True)
class Controls:
    """Live controls. Swapped whole; the engine reads one snapshot per tick."""

    guidance: float = 1.0  # omega, the guidance scale; swept 0.75-3 on the shipped model: only 1 re-aligns after every tempo switch (docs/experiments/guidance-sweep.md)
    l_ctx: int = 8  # l_ctx: clean context before the window
    l_hist: int = 8  # l_hist: ramp of the re-noised distant history
    window: int = 10  # l: tokens denoised at once (the latency in frames)
    steps: int = 1  # solver steps per emitted token
    sampler: str = "tg"
    encoder: str = "vqpae"
    seed: int = 0
    muted: bool = False
    # Beat lock (core.motion.beat_lock): the stream re-timed on a causal beat tracker's clock so
    # the body slows into each beat; 0 is the paper's stream. Adds BeatLockParams.delay frames.
    beat_lock: float = 0.9
    hold: bool = True  # stand still while the music is silent (the tracker hears it ahead of the shown frame)


CONTROL_RANGES: dict[str, Any] = {
    "guidance": (0.0, 6.0),
    "l_ctx": (0, 24),
    "l_hist": (1, 24),
    "window": (2, 20),
    "steps": (1, 4),
    "sampler": ("tg", "cfg"),
    "encoder": ("vqpae", "librosa"),
    "seed": (0, 2**31 - 1),
    "muted": (False, True),
    "beat_lock": (0.0, 0.95),
    "hold": (False, True),
}

# The paper's stream: no beat lock, no hold. The baseline row of every timing comparison.
PAPER_STREAM = {"beat_lock": 0.0, "hold": False}


def clamp_controls(current: Controls, changes: dict[str, Any], ranges: dict[str, Any] = CONTROL_RANGES) -> tuple[Controls, list[str]]:
    """Apply ``changes`` to ``current``, clamping each value into its range. Returns the new
    snapshot and one warning per value that was clamped or refused."""
    warnings: list[str] = []
    fields = {f.name: f for f in dataclasses.fields(Controls)}
    out: dict[str, Any] = {}
    for name, value in changes.items():
        if name not in fields:
            warnings.append(f"unknown control '{name}' ignored")
            continue
        rng = ranges[name]
        typ = type(getattr(current, name))
        if typ is bool:
            out[name] = bool(value)
        elif typ is str:
            if value not in rng:
                warnings.append(f"{name}={value!r} is not one of {list(rng)}; kept {getattr(current, name)!r}")
                continue
            out[name] = value
        else:
            try:
                v = typ(value)
                if isinstance(v, float) and not np.isfinite(v):
                    raise ValueError
            except (TypeError, ValueError):
                warnings.append(f"{name}={value!r} is not a number; kept {getattr(current, name)!r}")
                continue
            lo, hi = rng
            if v < lo or v > hi:
                warnings.append(f"{name}={value} clamped to [{lo}, {hi}]")
                v = typ(min(max(v, lo), hi))
            out[name] = v
    return dataclasses.replace(current, **out), warnings


@dataclass(frozen=True)
class Frame:
    """One emitted 30 Hz frame of the avatar."""

    index: int  # music frame this pose belongs to (negative during the start-up window)
    music_time_s: float
    joints: np.ndarray  # (22, 3) FK of rotations/root/offsets (what the avatar shows)
    rotations: np.ndarray  # (22, 3, 3) parent-relative, root global
    root: np.ndarray  # (3,)
    offsets: np.ndarray  # (22, 3)
    features: np.ndarray  # (272,)
    energy: float
    beat_phase: float
    tempo_bpm: float
    tick_ms: float
    timings: dict[str, float]
    events: tuple = ()
    joints_decoded: np.ndarray | None = None  # (22, 3) from the position channels
    latent: np.ndarray | None = None  # (Dz,) this frame's emitted latent, normalized


def default_controls(bundle, **changes: Any) -> Controls:
    """The checkpoint's own streaming defaults (its first encoder, VQ-PAE where present; the
    window, l_ctx and l_hist in its ``df_<encoder>.json``), with ``changes`` on top: what the
    studio starts with, and what ``generate``, ``bench`` and ``eval`` use unless told otherwise."""
    avail = [k for k in ("vqpae", "librosa") if k in bundle.denoisers]
    if not avail:
        raise ValueError("the checkpoint has no diffusion model (df_vqpae / df_librosa)")
    enc = changes.get("encoder", avail[0])
    cfg = bundle.denoisers[enc if enc in bundle.denoisers else avail[0]].cfg
    base = Controls(encoder=avail[0], window=int(getattr(cfg, "window", 10)), l_ctx=int(getattr(cfg, "l_ctx", 8)),
                    l_hist=int(getattr(cfg, "l_hist", 8)))
    return dataclasses.replace(base, **changes)


class Engine:
    """Streaming dance generator driven by an audio clock."""

    def __init__(self, bundle, program=None, clock=None, controls: Controls | None = None,
                 offsets: np.ndarray | None = None, music_checkpoint: str | Path | None = None,
                 foot_ik: bool = True, smoothing: bool = True, realtime: bool = False) -> None:
        from core.audio.clock import MonotonicClock
        from core.audio.program import AudioProgram

        self.bundle = bundle
        self.program = program if program is not None else AudioProgram()
        self.clock = clock if clock is not None else MonotonicClock()
        self.offsets = np.asarray(REST_OFFSETS if offsets is None else offsets, dtype=np.float64)
        self.foot_ik = foot_ik
        # Ask for real-time scheduling of the engine thread when it starts (``thread_priority``).
        self.realtime = bool(realtime)
        self.priority = "not started"
        # The jitter filter (core.motion.smoothing); an attribute, so it can be switched live.
        self.smoothing = bool(smoothing)
        self.smoother = OneEuroPose()
        self.music_checkpoint = music_checkpoint if music_checkpoint is not None else getattr(bundle, "music_checkpoint_dir", None)
        avail = tuple(k for k in ("vqpae", "librosa") if k in bundle.denoisers)
        if not avail:
            raise ValueError("the checkpoint has no diffusion model (df_vqpae / df_librosa)")
        self.control_ranges = dict(CONTROL_RANGES, encoder=avail)
        den0 = bundle.denoisers[avail[0]]
        self.max_tokens = int(den0.cfg.max_tokens)
        self.control_ranges["window"] = (2, min(20, self.max_tokens - 4))
        # Without explicit controls, start from the streaming defaults the model was trained for.
        c = controls or default_controls(bundle)
        self._controls, _ = clamp_controls(Controls(encoder=avail[0]), dataclasses.asdict(c), self.control_ranges)
        self._applied: Controls | None = None
        self._subscribers: list[Callable[[Frame], None]] = []
        self._latest: Frame | None = None
        self._lock = threading.Lock()
        self.errors: list[str] = []
        self.tau = 0  # ticks done = music frames consumed
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._pending_reset = False
        self._encoders: dict[str, Any] = {}
        self.tracker = BeatTracker()
        self._program_events = 0  # program events seen (a source switch tells the tracker: a new song)
        self.beat_lock = BeatLock(self._beat_lock_params(self._controls))
        self._build_stream(self._controls)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_checkpoint(cls, checkpoint_dir: str | Path | None = None, clock=None, program=None,
                        controls: Controls | None = None, offsets: np.ndarray | None = None,
                        realtime: bool = False) -> "Engine":
        from core.model.bundle import load_bundle

        return cls(load_bundle(checkpoint_dir), program=program, clock=clock, controls=controls, offsets=offsets,
                   realtime=realtime)

    def _encoder(self, kind: str):
        if kind not in self._encoders:
            from core.audio.encoder import make_encoder

            self._encoders[kind] = make_encoder(kind, self.music_checkpoint)
        return self._encoders[kind]

    def _rest_latent(self) -> torch.Tensor:
        """The normalized latent of standing still at ease (the stream's start): arms down, not
        SMPL's T-pose, so the first page never shows a body with its arms straight out."""
        b = self.bundle
        from core.motion.at_ease import at_ease
        from core.motion.rep272 import encode_272

        T = 16
        rest = at_ease(self.offsets)  # t = 0: breathed out, still
        rot = np.tile(rest["rotations"], (T, 1, 1, 1))
        root = np.tile(rest["root"], (T, 1))
        feats = encode_272(rot, root, self.offsets)
        m = torch.from_numpy(b.normalizer.normalize(feats)).float()[None]
        with torch.no_grad():
            mu, _ = b.vae.encode(m)
        z = (mu[0, -4:].mean(0) - torch.as_tensor(b.latent_mean)) / torch.as_tensor(b.latent_std)
        return z.float()

    def _build_stream(self, ctl: Controls) -> None:
        """(Re)create the music stream and sampler; body continuity is kept by the caller."""
        b = self.bundle
        den = b.denoisers[ctl.encoder]
        enc = self._encoder(ctl.encoder)
        self.enc_stream = enc.stream()
        silence = enc.encode_offline(np.zeros(HOP * 8, dtype=np.float32))[-1]
        for d in b.denoisers.values():  # trace the steady-state graphs now, not on a live tick
            if not d.training:
                d.warm_up(2)  # both guidance branches of one stream
        self.sampler = StreamingSampler(
            den, latent_dim=int(den.cfg.latent_dim), music_dim=int(den.cfg.music_dim), max_tokens=self.max_tokens,
            params=self._sampler_params(ctl), batch=1, seed=ctl.seed,
            init_latent=self._rest_latent(), init_music=torch.from_numpy(np.asarray(silence, dtype=np.float32)),
        )
        if getattr(self, "_vae_decoder", None) is None or self._vae_decoder_of is not b.vae:
            self._vae_decoder = NumpyStreamingDecoder(b.vae)  # weights frozen here, once per model
            self._vae_decoder_of = b.vae
        self._vae_decoder.reset(1)
        self._latent_std = np.asarray(b.latent_std, dtype=np.float32).reshape(-1)
        self._latent_mean = np.asarray(b.latent_mean, dtype=np.float32).reshape(-1)
        self.decoder = StreamingDecoder272()
        self.smoother.reset()
        self._applied = ctl

    @staticmethod
    def _beat_lock_params(ctl: Controls) -> BeatLockParams:
        # fresh_gain 1: after a switch the beat clock takes the tracker's phase at once, where the
        # steady state's gain (0.15 a frame) cost the dance 2-4 beats (docs/experiments/switch-relock.md)
        return BeatLockParams(depth=float(ctl.beat_lock), hold=bool(ctl.hold), fresh_gain=1.0)

    @staticmethod
    def _sampler_params(ctl: Controls) -> SamplerParams:
        return SamplerParams(window=ctl.window, guidance=ctl.guidance, l_ctx=ctl.l_ctx, l_hist=ctl.l_hist,
                             steps=ctl.steps, sampler=ctl.sampler)

    # ------------------------------------------------------------ controls
    @property
    def controls(self) -> Controls:
        return self._controls

    def set_controls(self, **changes: Any) -> tuple[Controls, list[str]]:
        """Clamp and swap in new controls; they take effect at the next tick."""
        new, warnings = clamp_controls(self._controls, changes, self.control_ranges)
        self._controls = new  # one reference assignment: atomic for readers
        for w in warnings:
            self._error(f"control: {w}", log_only=True)
        return new, warnings

    def reset(self) -> None:
        """Re-seed the stream; the body continues from where it is."""
        self._pending_reset = True

    @property
    def latency_frames(self) -> int:
        """Frames between a frame's music and the tick that shows it: the sampler's window, plus
        beat lock's delay when it is on."""
        return self.sampler.latency_frames + self.beat_lock.params.latency_frames

    @property
    def latency_s(self) -> float:
        return self.latency_frames / FPS

    def _apply_controls(self, ctl: Controls) -> None:
        old = self._applied
        if ctl == old and not self._pending_reset:
            return
        if ctl.muted != old.muted:
            self.program.set_muted(ctl.muted)
        if ctl.encoder != old.encoder:
            self._switch_encoder(ctl.encoder)
        if ctl.seed != old.seed or self._pending_reset:
            self.sampler.gen.manual_seed(int(ctl.seed) + (7919 * self.tau if self._pending_reset else 0))
            self._pending_reset = False
        self.sampler.set_params(self._sampler_params(ctl))
        self.beat_lock.set_params(self._beat_lock_params(ctl))
        self._applied = ctl

    def _switch_encoder(self, kind: str) -> None:
        """Swap music encoder and its diffusion model mid-stream: replay the buffered audio
        through the new encoder so every token in the buffer gets its new feature."""
        enc = self._encoder(kind)
        stream = enc.stream()
        n = self.sampler.x.shape[1]
        start = max(0, self.tau - n - 64)
        feats = []
        for t in range(start, self.tau):
            feats.append(np.asarray(stream.step(self.program.read(t * HOP, HOP)), dtype=np.float32))
        den = self.bundle.denoisers[kind]
        c = torch.zeros(1, n, int(den.cfg.music_dim))
        if feats:
            f = torch.from_numpy(np.stack(feats)[-n:])
            c[0, n - len(f):] = f
        self.enc_stream = stream
        self.sampler.model = den
        self.sampler.dc = int(den.cfg.music_dim)
        self.sampler.c = c

    # ------------------------------------------------------------ the tick
    def tick(self) -> list[Frame]:
        """Consume music frame ``tau`` and return the frames emitted (one in steady state;
        none or several for a few ticks after the window length changes). Never raises on
        bad audio or a bad model step: errors are recorded and the stream goes on."""
        t0, cpu0 = time.perf_counter(), time.thread_time()
        ctl = self._controls
        try:
            self._apply_controls(ctl)
        except Exception as e:  # a bad control must not stop the stream
            self._error(f"controls: {e}")
        tau = self.tau
        try:
            self.program.ensure((tau + 1) * HOP)
            samples = self.program.read(tau * HOP, HOP)
            new_song = self._new_song_starts(tau)
            if new_song and callable(getattr(self.enc_stream, "new_song", None)):
                self.enc_stream.new_song()  # an encoder with a beat tracker of its own
            c = np.asarray(self.enc_stream.step(samples), dtype=np.float32)
            readout = self.enc_stream.readout()
            self.tracker.lag = self.latency_frames  # the tracker answers for the frame being shown
            if new_song:
                self.tracker.new_song()
            self.tracker.step(samples)
        except Exception as e:
            self._error(f"music: {e}")
            c = np.zeros(self.sampler.dc, dtype=np.float32)
            readout = {}
        t1 = time.perf_counter()
        resets = self.sampler.nan_resets
        emitted = [(j, z.detach().cpu().numpy().astype(np.float32)[0]) for j, z in self.sampler.step(torch.from_numpy(c)[None])]
        if self.sampler.nan_resets != resets:
            self._error("sampler: non-finite values; window rebuilt from history", log_only=True)
        t2 = time.perf_counter()
        decoded = [d for index, z in emitted for d in self._lock_beat(index, self._decode(z, index))]
        t3 = time.perf_counter()
        self.tau += 1
        events = tuple(self._drain_events())
        # cpu_ms: this thread's own CPU time; wall minus cpu is time spent waiting (for a core
        # or for the GIL), which is what other processes and threads cost the tick
        timings = {"music_ms": (t1 - t0) * 1e3, "sampler_ms": (t2 - t1) * 1e3, "decode_ms": (t3 - t2) * 1e3,
                   "cpu_ms": (time.thread_time() - cpu0) * 1e3}
        frames = [
            Frame(index=index, music_time_s=index / FPS, energy=float(readout.get("energy", 0.0)),
                  beat_phase=float(readout.get("phase", 0.0)), tempo_bpm=float(readout.get("bpm", 0.0)),
                  tick_ms=(t3 - t0) * 1e3, timings=timings, events=events if i == 0 else (), **d)
            for i, (index, d) in enumerate(decoded)
        ]
        for f in frames:
            self._publish(f)
        return frames

    def _new_song_starts(self, tau: int) -> bool:
        """Whether the program switched source (a track, an upload, the microphone) within or
        before music frame ``tau``, since the last tick that looked: read when that audio is
        consumed, so what the tracker does stays causal in music time."""
        events = getattr(self.program, "events", None)
        if not callable(events):
            return False
        end = (tau + 1) * HOP
        new = False
        for e in events(self._program_events):
            if e.sample >= end:
                break
            self._program_events += 1
            new = new or (e.kind == "switch" and e.sample > 0)
        return new

    def _decode(self, z: np.ndarray, index: int) -> dict:
        """One frame's normalized latent -> VAE (causal, streaming) -> 272-D -> heading
        integration -> FK."""
        b = self.bundle
        zn = np.asarray(z, dtype=np.float32).reshape(1, -1)
        zz = zn * self._latent_std + self._latent_mean
        m = self._vae_decoder.step(zz)
        feat = b.normalizer.denormalize(m[0].astype(np.float64))
        smoothed = self.smoother.step(feat)  # always stepped, so switching it on never jumps
        if self.smoothing:
            feat = smoothed
        d = self.decoder.step(feat)
        rot, root = d["rotations"], d["root"]
        if self.foot_ik:  # land the rotation-driven legs on the position channels' feet
            rot, root, joints = ground_pose(rot, root, self.offsets, d["joints"], with_joints=True)
        else:
            joints = forward_kinematics(rot, root, self.offsets)
        return {"joints": joints.astype(np.float32), "rotations": rot.astype(np.float32),
                "root": root.astype(np.float32), "offsets": self.offsets.astype(np.float32),
                "features": feat.astype(np.float32), "joints_decoded": d["joints"].astype(np.float32),
                "latent": zn[0].copy()}

    def _lock_beat(self, index: int, pose: dict) -> list[tuple[int, dict]]:
        """The newest generated pose -> the poses to publish this tick: with beat lock or hold on,
        the re-timed pose of frame ``index - delay`` (none while its buffer fills;
        :mod:`core.motion.beat_lock`); off, the pose unchanged (after any frames the lock still
        held when it was switched off)."""
        bl = self.beat_lock
        if not bl.params.active:
            return bl.flush(pose, index)
        shown = index - bl.params.delay
        phase, period = self.tracker.phase_at(shown)
        silent = self.tracker.silent(shown, bl.params.hold_after, bl.params.hold_db)
        start = self.tracker.song_start
        out = bl.push(pose, index, phase, silent, period, None if start is None else shown - start)
        return [] if out is None else [out]

    def _drain_events(self) -> list:
        ev = getattr(self.program, "pop_events", None)
        return list(ev()) if callable(ev) else []

    def _publish(self, frame: Frame) -> None:
        with self._lock:
            self._latest = frame
            subs = list(self._subscribers)
        for fn in subs:
            try:
                fn(frame)
            except Exception as e:
                self._error(f"subscriber {getattr(fn, '__name__', fn)}: {e}")

    def _error(self, msg: str, log_only: bool = False) -> None:
        entry = f"[frame {self.tau}] {msg}"
        if not log_only:
            entry += "\n" + traceback.format_exc(limit=3)
        self.errors.append(entry)
        del self.errors[:-50]

    # ------------------------------------------------------------ consumers
    def latest(self) -> Frame | None:
        return self._latest

    def subscribe(self, fn: Callable[[Frame], None]) -> Callable[[], None]:
        """Call ``fn(frame)`` from the engine thread for every frame; returns an unsubscribe."""
        with self._lock:
            self._subscribers.append(fn)

        def unsubscribe() -> None:
            with self._lock:
                if fn in self._subscribers:
                    self._subscribers.remove(fn)

        return unsubscribe

    # ------------------------------------------------------------ running
    def run_offline(self, n_ticks: int) -> list[Frame]:
        """Tick ``n_ticks`` times as fast as possible (virtual time), returning the frames."""
        return [f for _ in range(n_ticks) for f in self.tick()]

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="discoforcing-engine", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def _loop(self) -> None:
        """Tick whenever the playhead has passed the end of the next music frame."""
        self.priority = thread_priority() if self.realtime else "normal"
        rt = self.priority.startswith("real-time")
        started = False
        while not self._stop.is_set():
            try:
                due = int(self.clock.now_samples()) // HOP
                if self.tau < due:
                    if not started:  # the clock ran while the app loaded: join the music now, no error
                        self.tau = max(self.tau, due - 1)
                    elif due - self.tau > 3 * FPS:  # fell far behind (e.g. paused debugger): skip ahead
                        self._error(f"engine: {due - self.tau} frames behind; skipping ahead", log_only=True)
                        self.tau = due - 1
                    started = True
                    self.tick()
                    if rt and due - self.tau > 1:
                        # catching up at real-time priority: leave the core to others between ticks
                        self._stop.wait(0.0005)
                    continue
                wait = ((self.tau + 1) * HOP - self.clock.now_samples()) / SR
                self._stop.wait(min(max(wait, 0.001), 0.02))
            except Exception as e:  # keep the loop alive whatever happens inside a tick
                self._error(f"engine: {e}")
                self._stop.wait(0.01)


def thread_priority(rt_priority: int = 10) -> str:
    """Ask the OS to run the CALLING thread under real-time round-robin scheduling
    (``SCHED_RR``, priority ``rt_priority``), as audio software does for its callback thread.
    A tick needs ~5 ms of CPU every 33 ms; under normal scheduling, busy processes on a small
    machine (software-rendered browser pages on the same 2 cores) keep it waiting for a core
    for tens of ms (``studio.bench``). Where the OS refuses (no CAP_SYS_NICE / RLIMIT_RTPRIO,
    not Linux), nothing changes. Returns what the thread got, for the page and the logs."""
    return _request_rr(0, rt_priority)


def _request_rr(tid: int, rt_priority: int) -> str:
    """``SCHED_RR`` at ``rt_priority`` for thread ``tid`` (0: the calling thread); what it got."""
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_RR"):
        return "normal (real-time scheduling is not available on this OS)"
    try:
        os.sched_setscheduler(tid, os.SCHED_RR, os.sched_param(int(rt_priority)))
    except (OSError, ValueError) as e:
        return f"normal (real-time scheduling refused: {getattr(e, 'strerror', None) or e})"
    return f"real-time (SCHED_RR {int(rt_priority)})"


def share_nice(threads: Iterable[threading.Thread], nice: int = 5) -> dict[str, str]:
    """Where real-time scheduling is refused: give ``threads`` (the engine's neighbours) a
    lower CPU priority, ``nice`` (raising one's own niceness needs no privilege; on Linux it
    is per thread), so that the engine thread, left at 0, runs first when they compete.
    (``docs/experiments/studio_soak.md``: fewer ticks over the frame with a page open.)
    Returns each thread's name -> what it got."""
    if not hasattr(os, "setpriority") or not sys.platform.startswith("linux"):
        return {}
    out = {}
    for t in threads:
        tid = getattr(t, "native_id", None)
        if tid is None or not t.is_alive():
            continue
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, int(nice))
            out[t.name] = f"nice {os.getpriority(os.PRIO_PROCESS, tid)}"
        except OSError as e:
            out[t.name] = f"normal ({e.strerror or e})"
    return out


def share_realtime(threads: Iterable[threading.Thread], rt_priority: int = 5) -> dict[str, str]:
    """Give ``threads`` (the engine's neighbours in this Python process: the web server, the
    robot, the studio loop) real-time round-robin scheduling at ``rt_priority``, below the
    engine's. They hold the GIL the engine thread needs: at normal priority, a busy machine
    (a software-rendered browser page) takes the core from them while they hold it, and the
    real-time engine waits asleep for a thread that does not run, for hundreds of ms
    (``docs/experiments/studio_soak.md``). At real-time priority they run until they let go of
    the GIL. Where the OS refuses, nothing changes. Returns each thread's name -> what it got."""
    return {t.name: _request_rr(t.native_id, rt_priority) for t in threads
            if getattr(t, "native_id", None) is not None and t.is_alive()}
