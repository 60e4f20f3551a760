"""The studio for an hour: one page, a scripted user, memory and ticks (``python -m studio.bench --soak MINUTES``).

``soak(minutes)`` opens one headless Chromium page on a studio running the shipped checkpoint
(no sound device) and lets ``ScriptedUser`` use it: switch tracks, mute and un-mute, record a
take and download it, upload a song, flip the camera mode. It reports the studio's memory over
time, tick p50/p99, ticks over the frame and over two frames (split by who held the core, see
``studio.ticklog``), music frames the engine skipped, and every error (studio, engine, robot,
page console, the user's own steps). The record is docs/experiments/studio_soak.md.
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from studio.browser import free_port, launch, open_page, screenshot
from studio.gui import VIEW_LABELS
from studio.readouts import BUDGET_MS
from studio.ticklog import TickLog, descendants, loadavg, rss_mb, tick_summary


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
        self.takes: list[dict] = []  # each downloaded take: where it starts, where the dancer was
        self.t0 = time.monotonic()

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
        with np.load(p) as z:  # where the take starts (the origin) and where the dancer was in the studio
            w = json.loads(str(z["meta"])).get("world_start", {})
            self.takes.append({"t_min": round((time.monotonic() - self.t0) / 60.0, 2),
                               "start_from_origin_m": round(float(np.linalg.norm(z["root"][0, [0, 2]])), 5),
                               "world_from_origin_m": round(float(np.linalg.norm(w.get("root_xz_m", [np.nan] * 2))), 3)})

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
        boxes = self.page.get_by_role("combobox")
        # the View box is the one showing a view mode (robust to the panel's layout)
        box = next((boxes.nth(i) for i in range(boxes.count()) if boxes.nth(i).input_value() in VIEW_LABELS.values()),
                   None)
        if box is None:
            raise RuntimeError("no dropdown shows a view mode")
        for want in ("follow", "recentre"):
            # a dispatched click does not open this box's list (it lies below the fold); a real one does
            box.scroll_into_view_if_needed()
            box.click()
            self.page.get_by_role("option", name=VIEW_LABELS[want], exact=True).dispatch_event("click")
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


class Wander:
    """How far the dancer's pelvis strays over the floor from where the stream began (XZ,
    metres), called with each frame from the engine thread; sampled once a second of frames."""

    def __init__(self) -> None:
        self.start: np.ndarray | None = None
        self.rows: list[tuple[float, float]] = []  # (monotonic s, distance m)
        self._n = 0

    def __call__(self, frame) -> None:
        xz = np.asarray(frame.root, np.float64)[[0, 2]]
        if self.start is None:
            self.start = xz
        self._n += 1
        if self._n % 30 == 0:
            self.rows.append((time.monotonic(), float(np.linalg.norm(xz - self.start))))

    def summary(self) -> dict:
        if not self.rows:
            return {}
        a = np.asarray(self.rows)
        t = (a[:, 0] - a[0, 0]) / 60.0
        per10 = [round(float(a[(t >= m) & (t < m + 10), 1].max()), 2) for m in range(0, int(np.ceil(t[-1] + 1e-9)), 10)
                 if ((t >= m) & (t < m + 10)).any()]
        return {"max_m": round(float(a[:, 1].max()), 2), "end_m": round(float(a[-1, 1]), 2),
                "max_per_10_min_m": per10}


def _all_errors(studio) -> list[str]:
    errs = [str(e) for e in getattr(studio.source, "errors", [])]
    errs += [str(e) for e in (studio.robot.last_error(), getattr(studio.output, "last_error", None)) if e]
    return errs + list(studio.errors)


def _shot_after(studio, playwright, browser, page, hidden, path: Path) -> str:
    """The studio after the soak: the soak's own page (its scene was hidden for the hour), or,
    where its first software-rendered frame does not come within the timeout, a page in a new
    browser on the same studio (the scene a user who looks in after the hour sees; a new page
    in the soak's browser waits on the same stuck software renderer). Says which."""
    try:
        hidden.evaluate("e => e.remove()")
        time.sleep(5.0)
        screenshot(studio, page, path, settle_s=6.0, timeout_s=120.0)
        return f"{path} (the soak's page)"
    except Exception as e:
        first = f"{type(e).__name__}: {str(e)[:200]}"
    fresh = None
    try:
        with contextlib.suppress(Exception):
            browser.close()
        fresh = launch(playwright)
        page = open_page(fresh, studio.url)
        time.sleep(15.0)  # the scene fades in
        screenshot(studio, page, path, settle_s=8.0, timeout_s=180.0)
        return f"{path} (a new browser's page, opened after the soak; the soak's page failed: {first})"
    except Exception as e:
        return f"failed: the soak's page: {first}; a new browser: {type(e).__name__}: {str(e)[:200]}"
    finally:
        if fresh is not None:
            with contextlib.suppress(Exception):
                fresh.close()


def soak(minutes: float, out: Path | None = None, screenshot_after: Path | None = None,
         sample_s: float = 10.0, warmup_min: float = 10.0) -> dict:
    """One browser and a scripted user for ``minutes``; see the module docstring."""
    from playwright.sync_api import sync_playwright

    from studio.app import Studio, StudioConfig

    folder = Path(tempfile.mkdtemp(prefix="studio-soak-"))
    studio = Studio(StudioConfig(port=free_port(), sound=False, folder=folder / "studio"))
    log = TickLog()
    studio.source.subscribe(log)
    wander = Wander()
    studio.source.subscribe(wander)
    console: list[str] = []
    mem: list[dict] = []
    stop = threading.Event()
    t_start = time.monotonic()
    result: dict = {"minutes": minutes, "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "engine_thread": None, "cores": os.cpu_count()}
    try:
        with sync_playwright() as p:
            browser = launch(p)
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
                result["screenshot_after"] = _shot_after(studio, p, browser, page, hidden, screenshot_after)
            result["panel_errors_text"] = studio.gui.errors.content
            result["panel_readouts_text"] = studio.gui.numbers.content
            with contextlib.suppress(Exception):
                browser.close()
        result["engine_thread"] = getattr(studio.source, "priority", None)
        result["engine_tid"] = log.tid
        a_all = log.array()
        # the soak is its minutes; what the engine did while the harness took the after-shot (a
        # new browser launched from this process) is kept apart
        a = a_all[a_all[:, 0] < deadline]
        result["ticks_all"] = tick_summary(a)
        warm = a[a[:, 0] >= t_start + 60.0 * min(warmup_min, minutes / 2)]
        result["ticks_after_warmup"] = tick_summary(warm)
        after_soak = a_all[a_all[:, 0] >= deadline]
        if len(after_soak):
            result["ticks_after_the_soak"] = tick_summary(after_soak)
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
        result["wander"] = wander.summary()
        result["takes"] = user.takes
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
