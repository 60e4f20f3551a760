"""How far the studio's dancer strays, and where its takes start (``python -m studio.wander``).

The studio runs for ``MINUTES`` on the shipped checkpoint (no sound device, no browser: the
page is not what moves the dancer) while a scripted user drives it through the studio's own
calls, as the page's buttons do: every round (``period_s``, a minute) it switches to the next
track, mutes for 3 s and un-mutes, records a 5-s take and exports it (motion .npz and .bvh);
every third round it uploads a song of its own, every fourth it presses *Reset (re-seed)*.

It reports how far the pelvis strays over the floor from where the stream began (the largest
distance, and the largest in each 10 minutes: ``studio.soak.Wander``), and for each take where
its first frame is (it should be the origin), where the dancer then was in the studio's world
(``meta["world_start"]``), and how far the BVH's joints are from the .npz's. The record is
``docs/experiments/takes_and_wander.md``.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _take_check(studio, folder: Path, k: int) -> dict:
    """Export the recorder's take as the page's downloads do and read both files back."""
    from core.motion.bvh import read_bvh
    from core.motion.io import load_motion
    from studio.recorder import bvh_bytes, motion_npz_bytes

    m = studio.recorder.motion()
    npz, bvh = folder / f"take_{k}.npz", folder / f"take_{k}.bvh"
    npz.write_bytes(motion_npz_bytes(m))
    bvh.write_bytes(bvh_bytes(m))
    a, b = load_motion(npz), read_bvh(bvh)
    w = a.meta.get("world_start", {})
    return {"frames": len(a), "start_from_origin_m": round(float(np.linalg.norm(a.root[0, [0, 2]])), 5),
            "world_from_origin_m": round(float(np.linalg.norm(w.get("root_xz_m", [np.nan, np.nan]))), 3),
            "world_heading_deg": round(float(w.get("heading_deg", np.nan)), 1),
            "bvh_vs_npz_joints_max_m": round(float(np.abs(b.joints - a.joints).max()), 6),
            "events": len(a.meta.get("music_events", []))}


def wander(minutes: float, period_s: float = 60.0, out: Path | None = None) -> dict:
    """Run the studio for ``minutes`` with the scripted user; see the module docstring."""
    import soundfile as sf

    from studio.app import Studio, StudioConfig
    from studio.audio import SR
    from studio.browser import free_port
    from studio.soak import Wander
    from studio.ticklog import TickLog, tick_summary
    from studio.tracks import synth_loop

    if minutes <= 0:
        raise ValueError(f"minutes must be positive, got {minutes}")
    folder = Path(tempfile.mkdtemp(prefix="studio-wander-"))
    studio = Studio(StudioConfig(port=free_port(), sound=False, folder=folder / "studio"))
    path, log = Wander(), TickLog()
    studio.source.subscribe(path)
    studio.source.subscribe(log)
    song = folder / "my_song.wav"
    sf.write(song, synth_loop(118.0, seconds=20.0, seed=5, bright=0.7), SR)
    res: dict = {"minutes": minutes, "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                 "steps": {}, "takes": [], "errors": []}
    done = res["steps"]
    t_start = time.monotonic()
    deadline = t_start + 60.0 * minutes

    def at(t: float) -> bool:  # wait until ``t`` s into the round; False once the time is up
        while time.monotonic() < min(t, deadline):
            time.sleep(0.05)
        return time.monotonic() < deadline

    try:
        k = 0
        while time.monotonic() < deadline - 1.0:
            t0 = time.monotonic()
            tracks = studio.tracks.all()
            studio.play_track(tracks[k % len(tracks)])
            done["switch"] = done.get("switch", 0) + 1
            if k % 4 == 3:
                studio.source.reset()
                done["reset"] = done.get("reset", 0) + 1
            if not at(t0 + 12.0):
                break
            studio.set_muted(True)
            at(t0 + 15.0)
            studio.set_muted(False)
            done["mute"] = done.get("mute", 0) + 1
            if not at(t0 + 25.0):
                break
            studio.recorder.start(studio._take_meta())
            at(t0 + 30.0)
            studio.recorder.stop()
            try:
                res["takes"].append({"t_min": round((time.monotonic() - t_start) / 60.0, 2), **_take_check(studio, folder, k)})
                done["take"] = done.get("take", 0) + 1
            except Exception as e:
                res["errors"].append(f"take {k}: {type(e).__name__}: {e}")
            if k % 3 == 1 and at(t0 + 40.0):
                if studio.upload(f"my_song_{k}.wav", song.read_bytes()) is None:
                    res["errors"].append(f"upload {k}: {studio.upload_message}")
                done["upload"] = done.get("upload", 0) + 1
            at(t0 + period_s)
            k += 1
        res["wander"] = path.summary()
        res["ticks"] = {key: v for key, v in tick_summary(log.array()).items() if key != "over_2x_ticks"}
        res["engine_thread"] = getattr(studio.source, "priority", None)
        res["errors"] += [str(e) for e in getattr(studio.source, "errors", [])][-10:] + list(studio.errors)[-10:]
    finally:
        studio.close()
    starts = [t["start_from_origin_m"] for t in res["takes"]]
    res["takes_start_from_origin_max_m"] = max(starts) if starts else None
    res["takes_bvh_vs_npz_max_m"] = max((t["bvh_vs_npz_joints_max_m"] for t in res["takes"]), default=None)
    res["ended_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=1))
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studio.wander", description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="how long the studio runs")
    ap.add_argument("--period", type=float, default=60.0, help="seconds per round of the scripted user")
    ap.add_argument("--out", type=Path, help="write the JSON here too")
    a = ap.parse_args(argv)
    if a.minutes <= 0 or a.period < 35.0:
        ap.error("--minutes must be positive and --period at least 35 s (a round: switch, mute, a 5-s take)")
    from studio.avsync import stdout_to_stderr

    with stdout_to_stderr():
        res = wander(a.minutes, a.period, a.out)
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
