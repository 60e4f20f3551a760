"""Is what you hear in step with what you see? (``python -m studio.avsync``)

The studio delays its sound by the engine's latency so that the avatar moves with what is
heard. This measures the result end to end, through a real audio stack and a real page:

1. a private PulseAudio server (``studio.pulse``) is the sound card; the studio plays into
   its null sink ``studio_out`` and ``parec`` records that sink's monitor, every chunk
   stamped with the wall clock on arrival (so each recorded sample has a capture time);
2. one headless Chromium page is connected; a hook on its WebSocket worker stamps, on the
   page's main thread, each avatar pose it receives (wall clock, ``performance.timeOrigin
   + performance.now()``);
3. the studio's own log says which frame each sent pose was (the pelvis orientation is
   matched to the frame that produced it) and so which music time it shows;
4. the recording is matched against the studio's own audio timeline (cross-correlation of
   one-second stretches): that gives the wall time at which each timeline sample was heard.

The offset of frame ``k`` is (time the page received the pose of music time ``k/30``) minus
(time the sound of music time ``k/30`` came out of the sink): positive means the picture is
late. It is measured on one track and again after a track switch.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

import numpy as np

from studio.audio import HOP, SR

HOOK = """
(() => {
  const W = window.Worker;
  window.__poses = [];
  window.Worker = class extends W {
    constructor(...args) {
      super(...args);
      this.addEventListener('message', (ev) => {
        const d = ev.data;
        if (!d || d.type !== 'message_batch') return;
        const t = performance.timeOrigin + performance.now();
        for (const m of d.messages) {
          if (m.type === 'SetBoneOrientationMessage' && m.name === '/avatar' && m.bone_index === 0) {
            window.__poses.push([t, m.wxyz[0], m.wxyz[1], m.wxyz[2], m.wxyz[3]]);
          }
        }
      });
    }
  };
})();
"""


def heard_times(rec: np.ndarray, rec_t0: float, timeline: np.ndarray, timeline_start: int,
                expect, search_s: float = 0.4, win_s: float = 1.0, step_s: float = 0.5) -> np.ndarray:
    """Rows (timeline sample, wall time it was heard, match quality) for one-second stretches
    of ``timeline`` found in ``rec`` (normalised cross-correlation by FFT), each searched
    within ``search_s`` of ``expect(sample)`` (its wall time by the clock plus the delay):
    music repeats bar by bar, so an unbounded search finds the wrong bar."""
    from scipy.signal import fftconvolve

    out = []
    w, st = int(win_s * SR), int(step_s * SR)
    rec = np.asarray(rec, np.float64)
    r2 = np.concatenate([[0.0], np.cumsum(rec**2)])
    for a in range(0, len(timeline) - w, st):
        y = np.asarray(timeline[a:a + w], np.float64)
        if np.sqrt(np.mean(y**2)) < 1e-3:
            continue  # silence cannot be located
        centre = int(round((expect(timeline_start + a) - rec_t0) * SR))
        lo, hi = max(0, centre - int(search_s * SR)), min(len(rec) - w, centre + int(search_s * SR))
        if hi <= lo:
            continue
        seg = rec[lo:hi + w]
        c = fftconvolve(seg, y[::-1], mode="valid")
        energy = np.sqrt(np.maximum(r2[lo + w:hi + w + 1] - r2[lo:hi + 1], 1e-12)) * np.linalg.norm(y)
        q = c[: len(energy)] / energy[: len(c)]
        i = int(np.argmax(q))
        out.append((timeline_start + a, rec_t0 + (lo + i) / SR, float(q[i])))
    return np.asarray(out, np.float64).reshape(-1, 3)


def measure(seconds: float = 12.0, folder: Path | None = None, track: int = 0, switch_to: int = 1,
            compensate_device: bool = True) -> dict:
    """Run the measurement (see the module docstring); returns offsets in ms per phase."""
    import sys as _sys

    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig
    from studio.browser import free_port, launch
    from studio.pulse import PulseNullSinks

    folder = Path(folder or tempfile.mkdtemp(prefix="studio-avsync-"))
    pa = PulseNullSinks(folder / "pulse").start()
    sd = _sys.modules.get("sounddevice")
    if sd is not None:  # PortAudio lists devices when it starts: restart it to see this server
        sd._terminate()
        sd._initialize()
    studio = None
    try:
        studio = Studio(StudioConfig(port=free_port(), sound=True, folder=folder / "studio"))
        if not studio.output.available:
            raise RuntimeError(f"the studio found no sound output in the PulseAudio server ({studio.output.reason})")
        studio.output.compensate_device = bool(compensate_device)
        tracks = studio.tracks.all()
        studio.play_track(tracks[track % len(tracks)])
        sent: list[tuple[int, np.ndarray]] = []
        show = studio.stage.show

        def logged_show(frame, robot_poses=None, silent=False):
            show(frame, robot_poses, silent=silent)
            if studio.stage.last_wxyzs is not None:
                sent.append((int(frame.index), np.asarray(studio.stage.last_wxyzs[0], np.float64).copy()))

        studio.stage.show = logged_show
        eng = studio.source
        music_frame: dict[int, int] = {}  # frame index -> the music frame it dances to (see Studio._on_frame)
        eng.subscribe(lambda f: music_frame.__setitem__(int(f.index), int(eng.tau) - 1 - int(eng.latency_frames)))
        phases = []
        with sync_playwright() as p:
            browser = launch(p)
            ctx = browser.new_context(viewport={"width": 1200, "height": 720})
            ctx.add_init_script(HOOK)
            page = ctx.new_page()
            page.goto(studio.url)
            page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=120_000)
            page.add_style_tag(content="canvas { display: none !important; }")  # keep the page's thread free
            time.sleep(2.0)
            rec = pa.recorder(rate=SR)
            clock_start = int(studio.clock.now_samples())
            wall_start = time.time()
            time.sleep(seconds)
            phases.append(("first track", time.time()))
            studio.play_track(tracks[switch_to % len(tracks)])
            t_switch = time.time()
            time.sleep(seconds)
            phases.append(("after a switch", time.time()))
            x, rec_t0 = rec.stop()
            clock_end = int(studio.clock.now_samples())
            wall_end = time.time()
            timeline = studio.program.read(clock_start, clock_end - clock_start)
            poses = np.asarray(page.evaluate("() => window.__poses"), np.float64).reshape(-1, 5)
            browser.close()
        lat = float(studio.source.latency_s)
        delay = float(getattr(studio.output, "delay_s", 0.0))
        out_lat = float(getattr(studio.output, "device_latency_s", float("nan")))
        underruns = int(getattr(studio.output, "underruns", -1))
        out_prio = getattr(studio.output, "priority", None)
    finally:
        if studio is not None:
            studio.close()
        pa.stop()

    rate = (wall_end - wall_start) / max(1, clock_end - clock_start)  # wall seconds per clock sample

    def expect(sample: int) -> float:  # when the sound of ``sample`` should come out: clock + delay
        return wall_start + (sample - clock_start) * rate + delay - (out_lat if compensate_device else 0.0)

    heard = heard_times(x, rec_t0, timeline, clock_start, expect)
    good = heard[heard[:, 2] > 0.6]
    if len(good) < 3:
        raise RuntimeError(f"the recording did not match the studio's audio (best match {heard[:, 2].max() if len(heard) else 0:.2f})")
    # heard wall time as a function of timeline sample: piecewise linear through the matches
    idx = np.array([k for k, _ in sent], np.int64)
    W = np.stack([w for _, w in sent]) if sent else np.zeros((0, 4))
    rows = []
    for t_ms, *q in poses:
        d = np.abs(W - np.asarray(q)).sum(1)
        j = int(np.argmin(d))
        if d[j] > 1e-4:
            continue
        k = music_frame.get(int(idx[j]))
        if k is None:
            continue
        s = k * HOP
        if not (good[0, 0] <= s <= good[-1, 0]):
            continue
        rows.append((t_ms / 1e3, k, t_ms / 1e3 - float(np.interp(s, good[:, 0], good[:, 1]))))
    rows_a = np.asarray(rows, np.float64).reshape(-1, 3)
    res: dict = {"engine_latency_ms": lat * 1e3, "sound_delay_ms": delay * 1e3,
                 "device_latency_ms": out_lat * 1e3, "output_underruns": underruns, "output_thread": out_prio,
                 "matched_stretches": int(len(good)), "stretches": int(len(heard)),
                 "poses_received": int(len(poses)), "poses_matched": int(len(rows_a))}
    start = -np.inf
    for (name, t_end), t_from in zip(phases, (-np.inf, t_switch + 2.0)):
        sel = rows_a[(rows_a[:, 0] > max(start, t_from)) & (rows_a[:, 0] <= t_end)]
        start = t_end
        if len(sel):
            off = sel[:, 2] * 1e3
            res[name] = {"offset_ms_median": float(np.median(off)), "offset_ms_p10": float(np.percentile(off, 10)),
                         "offset_ms_p90": float(np.percentile(off, 90)), "frames": int(len(sel))}
    # how steady the heard timeline is: residual of a straight line through the matches
    if len(good) >= 3:
        fit = np.polyfit(good[:, 0] / SR, good[:, 1], 1)
        res["heard_rate"] = float(fit[0])
        res["heard_residual_ms_max"] = float(np.abs(np.polyval(fit, good[:, 0] / SR) - good[:, 1]).max() * 1e3)
    return res


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Everything written to standard output inside the block goes to standard error instead:
    Python's own prints (viser's banner) and those of child processes (the PulseAudio tools,
    the browser), which write to file descriptor 1 directly. What is printed after the block is
    the only thing on stdout, so ``--json`` output parses."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studio.avsync", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=12.0, help="seconds on each track")
    ap.add_argument("--json", action="store_true",
                    help="(kept for symmetry: the output is always JSON, alone on stdout; logs go to stderr)")
    ap.add_argument("--no-device-compensation", action="store_true",
                    help="do not take the sound device's own buffering off the delay (the old behaviour)")
    a = ap.parse_args(argv)
    if a.seconds <= 0:
        ap.error(f"--seconds {a.seconds}: must be positive")
    with stdout_to_stderr():
        res = measure(a.seconds, compensate_device=not a.no_device_compensation)
    res["device_compensation"] = not a.no_device_compensation
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
