"""Does the engine keep its tick budget while browsers watch? (``python -m studio.bench``)

Starts the studio on the shipped checkpoint (no sound device), connects N headless Chromium
pages, and reads the engine's own per-tick timings for ``seconds`` with each N. Chromium
renders through SwiftShader here, so on a 2-core machine the browsers also compete with the
engine for the CPU: the figure is an upper bound on what a real GPU browser costs.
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


def bench_browsers(clients=(0, 1, 4), seconds: float = 20.0) -> dict:
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    studio = Studio(StudioConfig(port=_free_port(), sound=False))
    ticks: list[tuple[float, float]] = []
    studio.source.subscribe(lambda f: ticks.append((time.monotonic(), f.tick_ms)))
    out = {}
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
                sel = np.array([ms for t, ms in ticks if t >= t0])
                out[str(n)] = {"ticks": int(len(sel)), "tick_ms_p50": float(np.median(sel)) if len(sel) else None,
                               "tick_ms_p99": float(np.percentile(sel, 99)) if len(sel) else None,
                               "frames_per_s": len(sel) / seconds}
            browser.close()
    finally:
        studio.close()
    return out


if __name__ == "__main__":
    secs = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    print(json.dumps(bench_browsers(seconds=secs), indent=2))
