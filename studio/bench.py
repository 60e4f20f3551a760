"""Does the engine keep its tick budget while browsers watch? (``python -m studio.bench``)

Starts the studio on the shipped checkpoint (no sound device), connects N headless Chromium
pages, and reads the engine's own per-tick timings for ``seconds`` with each N. Chromium
renders through SwiftShader here, so on a 2-core machine the browsers also compete with the
engine for the CPU: the figure is an upper bound on what a real GPU browser costs.

Per N: wall time of a tick (p50/p99, what the budget is about) and the engine thread's own CPU
time (``cpu_ms``; wall minus CPU is waiting for a core or for the GIL), and the scheduling the
engine thread got (``core.engine.thread_priority``: real-time where the OS allows it).
"""
from __future__ import annotations

import json
import socket
import sys
import time

import numpy as np

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_browsers(clients=(0, 1, 4), seconds: float = 20.0, realtime: bool = True) -> dict:
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    studio = Studio(StudioConfig(port=_free_port(), sound=False, realtime=realtime))
    ticks: list[tuple[float, float, float]] = []
    studio.source.subscribe(lambda f: ticks.append((time.monotonic(), f.tick_ms, f.timings.get("cpu_ms", float("nan")))))
    out: dict = {}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            pages = []
            for n in clients:
                while len(pages) < n:
                    pg = browser.new_page(viewport={"width": 1200, "height": 720})
                    pg.goto(studio.url)
                    pg.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=120_000)
                    pages.append(pg)
                time.sleep(2.0)
                t0 = time.monotonic()
                time.sleep(seconds)
                sel = np.array([(ms, cpu) for t, ms, cpu in ticks if t >= t0]).reshape(-1, 2)
                q = lambda col, pct: float(np.percentile(sel[:, col], pct)) if len(sel) else None  # noqa: E731
                out[str(n)] = {"ticks": int(len(sel)), "tick_ms_p50": q(0, 50), "tick_ms_p99": q(0, 99),
                               "cpu_ms_p50": q(1, 50), "cpu_ms_p99": q(1, 99), "frames_per_s": len(sel) / seconds}
            browser.close()
        out["engine_thread"] = getattr(studio.source, "priority", None)
    finally:
        studio.close()
    return out


if __name__ == "__main__":
    # python -m studio.bench [SECONDS] [--normal]   (--normal: no real-time request for the engine thread)
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    secs = float(args[0]) if args else 20.0
    print(json.dumps(bench_browsers(seconds=secs, realtime="--normal" not in sys.argv), indent=2))
