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

``python -m studio.bench --screenshot PNG``
    The page as a first-time user sees it (1400x1000), a few seconds after it opens.

Per tick: wall time (``tick_ms``, what the budget is about), the engine thread's CPU time
(``cpu_ms``), and its run-queue wait since the previous tick (``wait_ms``); wall minus CPU
minus wait is time blocked inside our own process (the GIL, locks).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1400, "height": 1000}
BUDGET_MS = 1000.0 / 30.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --------------------------------------------------------------------------- /proc readers
def thread_schedstat() -> tuple[float, float]:
    """(CPU ms, run-queue wait ms) of the calling thread since it started (Linux schedstat);
    (nan, nan) where the kernel does not provide it."""
    try:
        with open("/proc/thread-self/schedstat") as f:
            run_ns, wait_ns, _ = f.read().split()
        return int(run_ns) / 1e6, int(wait_ns) / 1e6
    except (OSError, ValueError):
        return float("nan"), float("nan")


def rss_mb(pid: int | str = "self") -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def descendants(pid: int) -> list[int]:
    """Process ids below ``pid`` (the Playwright driver and the Chromium it starts)."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def loadavg() -> float:
    try:
        with open("/proc/loadavg") as f:
            return float(f.read().split()[0])
    except OSError:
        return float("nan")


class TickLog:
    """Subscribed to the engine: one row per frame, taken on the engine thread itself, into a
    preallocated array (the log must not grow the memory it helps to measure)."""

    COLS = ("t", "index", "tick_ms", "cpu_ms", "wait_ms", "music_s")

    def __init__(self, capacity: int = 30 * 60 * 130) -> None:
        self._a = np.full((int(capacity), 6), np.nan)
        self.n = 0
        self._last_wait: float | None = None
        self.tid: int | None = None

    def __len__(self) -> int:
        return self.n

    def __call__(self, f) -> None:
        _, wait = thread_schedstat()
        if self.tid is None:
            self.tid = threading.get_native_id()
        d_wait = wait - self._last_wait if self._last_wait is not None else 0.0
        self._last_wait = wait
        if self.n < len(self._a):
            self._a[self.n] = (time.monotonic(), f.index, f.tick_ms, f.timings.get("cpu_ms", np.nan), d_wait, f.music_time_s)
            self.n += 1

    def array(self, t0: float = 0.0) -> np.ndarray:
        a = self._a[: self.n]
        return a[a[:, 0] >= t0]


def tick_summary(a: np.ndarray) -> dict:
    """Tick statistics of TickLog rows; ticks over two frames split by who held the core."""
    if not len(a):
        return {"ticks": 0}
    tick, cpu, wait = a[:, 2], a[:, 3], a[:, 4]
    over2 = np.flatnonzero(tick > 2 * BUDGET_MS)
    # A long tick is another process's doing when, without the time the engine thread spent
    # waiting for a core (run-queue wait, which no thread of ours causes at real-time
    # priority), it would have fitted in two frames.
    blocked = np.minimum(wait, np.maximum(tick - np.nan_to_num(cpu, nan=0.0), 0.0))
    others = [int(i) for i in over2 if tick[i] - blocked[i] <= 2 * BUDGET_MS]
    ours = [int(i) for i in over2 if i not in set(others)]
    idx = a[:, 1].astype(np.int64)
    gaps = np.diff(idx)
    return {
        "ticks": int(len(a)),
        "tick_ms_p50": float(np.median(tick)), "tick_ms_p99": float(np.percentile(tick, 99)),
        "tick_ms_max": float(tick.max()),
        "cpu_ms_p50": float(np.nanmedian(cpu)) if np.isfinite(cpu).any() else None,
        "wait_ms_p50": float(np.median(wait)), "wait_ms_p99": float(np.percentile(wait, 99)),
        "over_budget": int((tick > BUDGET_MS).sum()), "over_budget_share": float((tick > BUDGET_MS).mean()),
        "over_2x_budget": int(len(over2)),
        "over_2x_caused_by_other_processes": len(others),
        "over_2x_not_explained_by_waiting": len(ours),
        "over_2x_ticks": [{"t_s": round(float(a[i, 0] - a[0, 0]), 2), "tick_ms": round(float(tick[i]), 1),
                           "cpu_ms": round(float(cpu[i]), 1), "wait_ms": round(float(wait[i]), 1),
                           "cause": "other processes" if i in others else "unexplained"} for i in over2[:200]],
        "frames_skipped": int(np.clip(gaps - 1, 0, None).sum()) if len(gaps) else 0,
        "frames_per_s": float(len(a) / max(1e-9, a[-1, 0] - a[0, 0])) if len(a) > 1 else 0.0,
    }


# --------------------------------------------------------------------------- the page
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


def screenshot(studio, page, path: str | Path, settle_s: float = 3.0) -> Path:
    """A still picture of the page (software WebGL blurs a scene that changes every frame,
    so the scene is held for the shot)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    hide_webgl_warning(page)
    studio.stage.hold = True
    try:
        time.sleep(settle_s)
        page.screenshot(path=str(path))
    finally:
        studio.stage.hold = False
    return path


def _song(path: Path, seconds: float = 2.0, bpm: float = 118.0) -> Path:
    import soundfile as sf

    from studio.audio import SR
    from studio.tracks import synth_loop

    sf.write(path, synth_loop(bpm, seconds=seconds, seed=5, bright=0.7), SR)
    return path


class ScriptedUser:
    """What a person does, in a loop: switch track, mute and un-mute, record and download,
    upload a song (every third round), flip the camera mode and back (every fourth).

    The page's 3D canvas is hidden while it runs: software WebGL at 1400x1000 on two busy
    cores stalls the page's main thread for seconds to minutes. The scene is still sent to
    the page and taken in by it. Clicks are dispatched as DOM events (what a click does in
    the page, without Playwright's wait for the page to paint, which a starved renderer may
    not do for minutes); the song goes straight into the button's file input."""

    def __init__(self, studio, page, folder: Path) -> None:
        self.studio, self.page, self.folder = studio, page, folder
        self.log: list[dict] = []
        self.errors: list[str] = []
        self.song = _song(folder / "my_song.wav")
        self.round = 0

    def _step(self, name: str, fn) -> None:
        t0 = time.monotonic()
        try:
            fn()
            self.log.append({"step": name, "s": round(time.monotonic() - t0, 2), "ok": True})
        except Exception as e:
            self.errors.append(f"{time.strftime('%H:%M:%S')} user step {name}: {type(e).__name__}: {str(e)[:300]}")
            self.log.append({"step": name, "s": round(time.monotonic() - t0, 2), "ok": False})
        print(json.dumps({**self.log[-1], "error": None if self.log[-1]["ok"] else self.errors[-1]}), flush=True)

    def _wait(self, cond, timeout: float, what: str) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if cond():
                return
            time.sleep(0.1)
        raise TimeoutError(what)

    def switch_track(self) -> None:
        pg, st = self.page, self.studio
        before = st.current.label if st.current else None
        pg.get_by_role("combobox").first.dispatch_event("click")
        opts = pg.get_by_role("option")
        opts.first.wait_for(state="attached")
        n = opts.count()
        target = None
        for i in range(n):
            txt = opts.nth(i).inner_text().strip()
            if txt and txt != before and "(yours)" not in txt:
                target = txt
                if i >= self.round % max(1, n):
                    break
        if target is None:
            raise RuntimeError(f"no other track to switch to among {n} options")
        pg.get_by_role("option", name=target, exact=True).dispatch_event("click")
        self._wait(lambda: st.current is not None and st.current.label == target, 10, f"track {target!r} plays")

    def mute_and_back(self) -> None:
        pg, st = self.page, self.studio
        pg.get_by_label("Mute").dispatch_event("click")
        self._wait(lambda: st.source.controls.muted, 10, "muted")
        time.sleep(3.0)
        pg.get_by_label("Mute").dispatch_event("click")
        self._wait(lambda: not st.source.controls.muted, 10, "un-muted")

    def record_and_download(self) -> None:
        pg, st = self.page, self.studio
        say = lambda m: print(f"  record: {m}", flush=True) if os.environ.get("DF_SOAK_DEBUG") else None  # noqa: E731
        rec = pg.get_by_role("button", name="Record", exact=True).element_handle()  # relabelled "Stop recording"
        rec.dispatch_event("click")
        say("clicked")
        self._wait(lambda: st.recorder.recording, 30, "recording")
        time.sleep(5.0)
        rec.dispatch_event("click")
        say("stop clicked")
        self._wait(lambda: not st.recorder.recording, 30, "stopped")
        btn = pg.get_by_role("button", name="Download motion .npz")
        self._wait(btn.is_enabled, 60, "download enabled")
        say("enabled")
        with pg.expect_download(timeout=60_000) as dl:
            btn.dispatch_event("click")
        say("downloading")
        p = dl.value.path()
        say("downloaded")
        if p is None or Path(p).stat().st_size < 1000:
            raise RuntimeError("the downloaded take is empty")

    def upload(self) -> None:
        pg, st = self.page, self.studio
        n = len(st.tracks.all())
        # the button's own file input (what the button's click opens); a new name each time: an
        # input given the file it already holds fires no change, so nothing would be sent
        song = self.song.with_name(f"my_song_{self.round}.wav")
        song.write_bytes(self.song.read_bytes())
        pg.locator("input[type=file]").first.set_input_files(str(song))
        self._wait(lambda: len(st.tracks.all()) > n and st.current is not None and st.current.uploaded, 30, "upload plays")

    def flip_view(self) -> None:
        st = self.studio
        for label in ("Camera follows the dancers", "Keep both on their marks"):
            self.page.get_by_role("combobox").nth(3).dispatch_event("click")
            self.page.get_by_role("option", name=label, exact=True).dispatch_event("click")
            want = "follow" if "follows" in label else "recentre"
            self._wait(lambda: st.stage.mode == want, 10, f"view {want}")
            time.sleep(2.0)

    def one_round(self, stop: threading.Event, period_s: float = 60.0) -> None:
        """About ``period_s`` of use; returns early when ``stop`` is set."""
        t0 = time.monotonic()
        plan = [("switch track", self.switch_track, 0.0), ("mute", self.mute_and_back, 12.0),
                ("record", self.record_and_download, 25.0)]
        if self.round % 3 == 1:
            plan.append(("upload", self.upload, 40.0))
        if self.round % 4 == 2:
            plan.append(("camera mode", self.flip_view, 48.0))
        for name, fn, at in plan:
            if at > period_s - 5.0 and at > 0:
                continue
            if stop.wait(max(0.0, t0 + at - time.monotonic())):
                return
            self._step(name, fn)
        self.round += 1
        stop.wait(max(0.0, t0 + period_s - time.monotonic()))


def _all_errors(studio) -> list[str]:
    errs = [str(e) for e in getattr(studio.source, "errors", [])]
    errs += [str(e) for e in (studio.robot.last_error(), getattr(studio.output, "last_error", None)) if e]
    return errs + list(studio.errors)


def soak(minutes: float, out: Path | None = None, screenshot_after: Path | None = None,
         sample_s: float = 10.0, warmup_min: float = 10.0) -> dict:
    """One browser and a scripted user for ``minutes``; see the module docstring."""
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    folder = Path(tempfile.mkdtemp(prefix="studio-soak-"))
    studio = Studio(StudioConfig(port=_free_port(), sound=False, folder=folder / "studio"))
    log = TickLog()
    studio.source.subscribe(log)
    console: list[str] = []
    mem: list[dict] = []
    stop = threading.Event()
    t_start = time.monotonic()
    result: dict = {"minutes": minutes, "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "engine_thread": None, "cores": os.cpu_count()}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = open_page(browser, studio.url)
            page.set_default_timeout(60_000)
            hidden = page.add_style_tag(content="canvas { display: none !important; }")
            page.on("console", lambda m: console.append(f"console {m.type}: {m.text[:300]}") if m.type == "error" else None)
            page.on("pageerror", lambda e: console.append(f"page error: {str(e)[:300]}"))
            user = ScriptedUser(studio, page, folder)

            def sample() -> None:  # memory and load every sample_s, on its own thread (reads /proc only)
                while not stop.is_set():
                    kids = descendants(os.getpid())
                    mem.append({"t_min": round((time.monotonic() - t_start) / 60.0, 3), "studio_rss_mb": round(rss_mb(), 1),
                                "browser_rss_mb": round(float(np.nansum([rss_mb(k) for k in kids])), 1),
                                "load1": loadavg(), "ticks": len(log)})
                    print(json.dumps(mem[-1]), flush=True)
                    stop.wait(sample_s)

            sampler = threading.Thread(target=sample, name="soak-sampler", daemon=True)
            sampler.start()
            deadline = t_start + 60.0 * minutes
            while time.monotonic() < deadline - 1.0:
                user.one_round(stop, period_s=min(60.0, deadline - time.monotonic()))
            stop.set()
            sampler.join(timeout=5)
            if screenshot_after is not None:
                try:
                    hidden.evaluate("e => e.remove()")
                    time.sleep(5.0)
                    screenshot(studio, page, screenshot_after, settle_s=6.0)
                    result["screenshot_after"] = str(screenshot_after)
                except Exception as e:
                    result["screenshot_after"] = f"failed: {type(e).__name__}: {str(e)[:300]}"
            result["panel_errors_text"] = studio.gui.errors.content
            result["panel_readouts_text"] = studio.gui.numbers.content
            with contextlib.suppress(Exception):
                browser.close()
        result["engine_thread"] = getattr(studio.source, "priority", None)
        result["engine_tid"] = log.tid
        a = log.array()
        result["ticks_all"] = tick_summary(a)
        warm = a[a[:, 0] >= t_start + 60.0 * min(warmup_min, minutes / 2)]
        result["ticks_after_warmup"] = tick_summary(warm)
        per_min = []
        for m in range(int(np.ceil(minutes))):
            sel = a[(a[:, 0] >= t_start + 60 * m) & (a[:, 0] < t_start + 60 * (m + 1))]
            if len(sel):
                per_min.append({"minute": m, "ticks": int(len(sel)), "p50": round(float(np.median(sel[:, 2])), 2),
                                "p99": round(float(np.percentile(sel[:, 2], 99)), 2),
                                "over_budget": int((sel[:, 2] > BUDGET_MS).sum()),
                                "over_2x": int((sel[:, 2] > 2 * BUDGET_MS).sum()),
                                "wait_ms_p99": round(float(np.percentile(sel[:, 4], 99)), 2)})
        result["per_minute"] = per_min
        result["memory"] = mem
        after = [m for m in mem if m["t_min"] >= min(warmup_min, minutes / 2)]
        if len(after) >= 2:
            rss = np.asarray([m["studio_rss_mb"] for m in after])
            result["studio_rss_growth_after_warmup_mb"] = round(float(rss[-1] - rss[0]), 1)
            result["studio_rss_max_minus_first_after_warmup_mb"] = round(float(rss.max() - rss[0]), 1)
        result["studio_frames_skipped"] = int(studio.ticks.skipped)
        result["user_steps"] = {"done": len(user.log), "failed": sum(not s["ok"] for s in user.log),
                                "by_kind": {k: sum(1 for s in user.log if s["step"] == k) for k in {s["step"] for s in user.log}}}
        result["errors"] = {"studio": _all_errors(studio), "page": console, "user_steps": user.errors}
    finally:
        stop.set()
        studio.close()
    result["ended_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1))
        np.save(out.with_suffix(".ticks.npy"), log.array())
    return result


def first_look(path: str | Path) -> Path:
    """The page as a first-time user sees it, 1400x1000, with the dancer in view."""
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    studio = Studio(StudioConfig(port=_free_port(), sound=False, folder=Path(tempfile.mkdtemp(prefix="studio-shot-"))))
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = open_page(browser, studio.url)
            time.sleep(15.0)  # the scene fades in; software WebGL on a busy machine takes a while
            out = screenshot(studio, page, path, settle_s=8.0)
            browser.close()
    finally:
        studio.close()
    return out


def bench_browsers(clients=(0, 1, 4), seconds: float = 20.0, realtime: bool = True) -> dict:
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    studio = Studio(StudioConfig(port=_free_port(), sound=False, realtime=realtime))
    log = TickLog()
    studio.source.subscribe(log)
    out: dict = {}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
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
    a = ap.parse_args(argv)
    if a.screenshot is not None:
        print(first_look(a.screenshot))
        return 0
    if a.soak is not None:
        if a.soak <= 0:
            ap.error(f"--soak {a.soak}: the number of minutes must be positive")
        res = soak(a.soak, out=a.out, screenshot_after=a.screenshot_after)
        brief = {k: res.get(k) for k in ("minutes", "engine_thread", "studio_rss_growth_after_warmup_mb",
                                         "studio_frames_skipped", "user_steps")}
        brief["ticks_all"] = {k: v for k, v in res["ticks_all"].items() if k != "over_2x_ticks"}
        brief["errors"] = res["errors"]
        print(json.dumps(brief, indent=1))
        return 0
    print(json.dumps(bench_browsers(seconds=a.seconds, realtime=not a.normal), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
