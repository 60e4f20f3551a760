"""The engine's tick with one page open, on a machine that refuses real-time scheduling.

Run it where the engine cannot have SCHED_RR, e.g. as root without CAP_SYS_NICE:

    capsh --drop=cap_sys_nice -- -c "PYTHONPATH=. .venv/bin/python docs/experiments/refused_realtime_probe.py"
    capsh --drop=cap_sys_nice -- -c "PYTHONPATH=. .venv/bin/python docs/experiments/refused_realtime_probe.py --no-request"

Default: the studio asks for real-time scheduling, is refused, and runs the engine's
neighbours niced below it (``core.engine.share_nice``). ``--no-request``: the studio asks for
nothing (``StudioConfig(realtime=False)``), so the neighbours stay at the engine's priority.
``--page-nice N`` starts Chromium at nice N (the tests use 10). Prints one JSON line: the
engine's tick p50/p99, ticks over the 33 ms frame, the run-queue wait p99 and the engine's
errors (a skip ahead is one), over ``--seconds`` after an 8-s settle.
"""
from __future__ import annotations

import argparse
import json
import time

from playwright.sync_api import sync_playwright

from studio.app import Studio, StudioConfig
from studio.browser import free_port, launch, open_page
from studio.ticklog import TickLog, tick_summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--page-nice", type=int, default=0)
    ap.add_argument("--no-request", action="store_true", help="ask for no real-time scheduling")
    args = ap.parse_args()
    studio = Studio(StudioConfig(port=free_port(), sound=False, realtime=not args.no_request))
    log = TickLog()
    studio.source.subscribe(log)
    try:
        with sync_playwright() as p:
            browser = launch(p, nice=args.page_nice)
            open_page(browser, studio.url, {"width": 1200, "height": 720})
            time.sleep(8.0)
            errors0, t0 = len(studio.source.errors), time.monotonic()
            time.sleep(args.seconds)
            s = tick_summary(log.array(t0))
            browser.close()
        out = {k: s.get(k) for k in ("ticks", "tick_ms_p50", "tick_ms_p99", "cpu_ms_p50", "wait_ms_p99",
                                     "over_budget", "over_2x_budget", "frames_per_s")}
        out.update(engine=studio.source.priority, page_nice=args.page_nice, requested=not args.no_request,
                   errors=studio.source.errors[errors0:])
        print(json.dumps(out))
    finally:
        studio.close()


if __name__ == "__main__":
    main()
