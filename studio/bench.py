"""Does the engine keep its tick budget while browsers watch? (``python -m studio.bench``)

Three uses:

``python -m studio.bench [SECONDS] [--normal]``
    Starts the studio on the shipped checkpoint (no sound device), connects 0, 1 and 4
    headless Chromium pages, and reads the engine's own per-tick timings for ``SECONDS`` with
    each. Chromium renders through SwiftShader here, so on a 2-core machine the browsers also
    compete with the engine for the CPU: the figure is an upper bound on what a real GPU
    browser costs.

``python -m studio.bench --soak MINUTES [--out FILE.json] [--screenshot-after PNG]``
    One page for ``MINUTES`` with a scripted user (switches tracks, mutes and un-mutes,
    records a take and downloads it, uploads a song, flips the camera mode). Reports the
    studio's memory over time, tick p50/p99, ticks over the frame and over two frames, music
    frames the engine skipped, every error (studio, engine, robot, page console, the user's
    own steps), and for each tick how long the engine thread waited for a core
    (``/proc/thread-self/schedstat``, the run-queue wait): a tick that is long because other
    processes held the cores shows that wait; one that is long for our own reasons does not.

``python -m studio.bench --screenshot PNG [--muted]``
    The page as a first-time user sees it (1400x1000), a few seconds after it opens; with
    ``--muted``, after Mute, both bodies standing at ease.

The per-tick figures (wall, CPU, run-queue wait) are ``studio.ticklog``'s; the soak is
``studio.soak``; the page in a browser is ``studio.browser``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from studio.browser import first_look, free_port, launch, open_page
from studio.ticklog import TickLog, tick_summary


def bench_browsers(clients=(0, 1, 4), seconds: float = 20.0, realtime: bool = True) -> dict:
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    studio = Studio(StudioConfig(port=free_port(), sound=False, realtime=realtime))
    log = TickLog()
    studio.source.subscribe(log)
    out: dict = {}
    try:
        with sync_playwright() as p:
            browser = launch(p)
            pages = []
            for n in clients:
                while len(pages) < n:
                    pages.append(open_page(browser, studio.url, {"width": 1200, "height": 720}))
                time.sleep(2.0)
                t0 = time.monotonic()
                time.sleep(seconds)
                s = tick_summary(log.array(t0))
                out[str(n)] = {k: s.get(k) for k in ("ticks", "tick_ms_p50", "tick_ms_p99", "cpu_ms_p50", "wait_ms_p99",
                                                     "over_budget", "over_2x_budget", "frames_per_s")}
            browser.close()
        out["engine_thread"] = getattr(studio.source, "priority", None)
    finally:
        studio.close()
    return out


def main(argv: list[str] | None = None) -> int:
    import faulthandler
    import signal

    faulthandler.register(signal.SIGUSR1)  # kill -USR1 PID: where is everyone (a stuck soak)
    ap = argparse.ArgumentParser(prog="python -m studio.bench", description=__doc__.splitlines()[0])
    ap.add_argument("seconds", nargs="?", type=float, default=20.0, help="seconds per browser count (plain bench)")
    ap.add_argument("--normal", action="store_true", help="no real-time request for the engine thread")
    ap.add_argument("--soak", type=float, metavar="MINUTES", help="one browser and a scripted user for MINUTES")
    ap.add_argument("--out", type=Path, help="write the soak's JSON here (and the per-tick rows beside it, .ticks.npy)")
    ap.add_argument("--screenshot-after", type=Path, help="soak: a screenshot of the page at the end")
    ap.add_argument("--screenshot", type=Path, help="only take a screenshot of the page as a new user sees it")
    ap.add_argument("--muted", action="store_true", help="--screenshot: after Mute (both bodies at rest)")
    a = ap.parse_args(argv)
    if a.screenshot is not None:
        print(first_look(a.screenshot, muted=a.muted))
        return 0
    if a.soak is not None:
        if a.soak <= 0:
            ap.error(f"--soak {a.soak}: the number of minutes must be positive")
        from studio.soak import soak

        res = soak(a.soak, out=a.out, screenshot_after=a.screenshot_after)
        brief = {k: res.get(k) for k in ("minutes", "engine_thread", "studio_rss_growth_after_warmup_mb",
                                         "studio_frames_skipped", "user_steps", "wander", "takes")}
        brief["ticks_all"] = {k: v for k, v in res["ticks_all"].items() if k != "over_2x_ticks"}
        brief["errors"] = res["errors"]
        print(json.dumps(brief, indent=1))
        return 0
    print(json.dumps(bench_browsers(seconds=a.seconds, realtime=not a.normal), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
