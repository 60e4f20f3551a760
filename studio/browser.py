"""The studio's page in a browser: Debian's Chromium driven headless through Playwright.

What the benchmark, the soak and the A/V-sync measurement share: the browser's command line,
a free port for a studio, opening the page and waiting until it is connected, hiding the 3D
canvas while the panel is driven, and still pictures of the page (``first_look`` is what
``python -m studio.bench --screenshot PNG`` takes).
"""
from __future__ import annotations

import contextlib
import os
import shlex
import shutil
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1400, "height": 1000}


def launch(playwright: Any, nice: int = 0) -> Any:
    """Headless Chromium (Debian's) through ``playwright``. ``nice`` > 0 starts it, and every
    process it spawns, at that lower CPU priority (``nice -n``, which needs no privilege): on
    a 2-core machine a software-rendered page otherwise takes the cores from the studio it
    shows, which a user's own GPU-rendered browser does not do. The tests use it; the
    benchmarks do not (they measure the worst case)."""
    exe = CHROMIUM
    if nice > 0 and shutil.which("nice"):
        folder = Path(tempfile.mkdtemp(prefix="df-chromium-"))
        exe = str(folder / "chromium")
        Path(exe).write_text(f'#!/bin/sh\nexec nice -n {int(nice)} {shlex.quote(CHROMIUM)} "$@"\n')
        os.chmod(exe, 0o755)
    return playwright.chromium.launch(executable_path=exe, args=ARGS)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def panel_only(page):
    """Hide the 3D canvas while driving the panel (software WebGL on 2 busy cores otherwise
    takes seconds per input event); the scene keeps being sent."""
    style = page.add_style_tag(content="canvas { display: none !important; }")
    try:
        yield
    finally:
        style.evaluate("e => e.remove()")


def open_page(browser, url: str, viewport: dict = VIEWPORT):
    page = browser.new_page(viewport=viewport, accept_downloads=True)
    page.goto(url)
    page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=120_000)
    return page


def hide_webgl_warning(page) -> None:
    page.evaluate("""() => { for (const el of document.querySelectorAll('div')) {
        const r = el.getBoundingClientRect();
        if (r.width < 400 && (el.innerText || '').startsWith('Software WebGL rendering detected')) el.style.display = 'none';
    } }""")


def screenshot(studio, page, path: str | Path, settle_s: float = 3.0, timeout_s: float = 180.0) -> Path:
    """A still picture of the page (software WebGL blurs a scene that changes every frame,
    so the scene is held for the shot). A software-rendered frame on a busy 2-core machine
    can take well over Playwright's default 30 s, hence ``timeout_s``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    hide_webgl_warning(page)
    studio.stage.hold = True
    try:
        time.sleep(settle_s)
        page.screenshot(path=str(path), timeout=timeout_s * 1e3)
    finally:
        studio.stage.hold = False
    return path


def first_look(path: str | Path, muted: bool = False) -> Path:
    """The page as a first-time user sees it, 1400x1000, with the dancer in view; ``muted``:
    after Mute, both bodies come to rest (standing at ease)."""
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    studio = Studio(StudioConfig(port=free_port(), sound=False, folder=Path(tempfile.mkdtemp(prefix="studio-shot-"))))
    try:
        with sync_playwright() as p:
            browser = launch(p)
            page = open_page(browser, studio.url)
            time.sleep(15.0)  # the scene fades in; software WebGL on a busy machine takes a while
            if muted:
                studio.set_muted(True)
                time.sleep(float(studio.source.latency_s) + 4.0)  # the ease to rest, and the G1 after it
            out = screenshot(studio, page, path, settle_s=8.0, timeout_s=600.0)
            browser.close()
    finally:
        studio.close()
    return out
