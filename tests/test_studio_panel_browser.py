"""The panel in headless Chromium, as a first-time user meets it: the panel does not move while
the readouts change, a control change reaches the engine (timed: p50 and p95 of the time from
the key press to the engine's tick taking the new value), and after Mute both bodies stand at
ease, the avatar and the G1 alike."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from _util import BROWSER_NICE, free_port, wait_for

from core.motion.skeleton import JOINT_INDEX as J
from studio.browser import CHROMIUM

pytestmark = pytest.mark.browser

if not Path(CHROMIUM).exists():  # `make test` installs it (apt-get install chromium)
    pytest.skip("needs Debian chromium at /usr/bin/chromium", allow_module_level=True)
playwright_sync = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    from studio.app import Studio, StudioConfig

    s = Studio(StudioConfig(port=free_port(), sound=False, folder=tmp_path_factory.mktemp("studio")))
    yield s
    s.close()


@pytest.fixture(scope="module")
def page(studio):
    from studio.browser import launch

    with playwright_sync.sync_playwright() as p:
        b = launch(p, nice=BROWSER_NICE)
        pg = b.new_page(viewport={"width": 1200, "height": 900})
        pg.goto(studio.url)
        pg.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=300_000)
        pg.wait_for_function("document.body.innerText.includes('Engine latency')", timeout=300_000)
        yield pg
        b.close()


def _slider_y(page) -> float:
    """The page y of the Guidance slider (Volume is the first slider): what a user aims at."""
    box = page.get_by_role("slider").nth(1).bounding_box()
    return float("nan") if box is None else float(box["y"])


def test_the_panel_does_not_move_while_the_readouts_change(studio, page):
    style = page.add_style_tag(content="canvas { display: none !important; }")
    try:
        before = studio.gui.numbers.content
        ys = []
        t_end = time.monotonic() + 8.0
        while time.monotonic() < t_end:
            ys.append(_slider_y(page))
            time.sleep(0.4)
        assert studio.gui.numbers.content != before, "the readouts changed meanwhile"
    finally:
        style.evaluate("e => e.remove()")
    ys = np.asarray(ys)
    assert np.isfinite(ys).all(), "the Guidance slider is on the page"
    assert ys.max() - ys.min() < 1.0, f"the dance controls moved by {ys.max() - ys.min():.1f} px"


@pytest.mark.slow  # ten presses took 4 minutes of Playwright's waiting on a loaded 2-core machine: `make test-all`
def test_control_change_to_engine_time(studio, page, tmp_path):
    """From the key press on the Guidance slider to the engine's tick applying the new value:
    the path a user's change takes (browser -> websocket -> viser callback -> controls snapshot ->
    the next tick). Ten presses; p50 and p95 printed and written beside the test's files."""
    eng = studio.source
    style = page.add_style_tag(content="canvas { display: none !important; }")
    times = []
    try:
        slider = page.get_by_role("slider").nth(1)  # Volume is first; then Guidance ω
        for k in range(10):
            want_up = k % 2 == 0
            before = eng.controls.guidance
            slider.focus()
            t0 = time.monotonic()
            page.keyboard.press("ArrowRight" if want_up else "ArrowLeft")
            assert wait_for(lambda: eng._applied is not None and abs(eng._applied.guidance - before) > 1e-9,
                            timeout=60, step=0.002), f"press {k}: the engine never took the change"
            times.append(time.monotonic() - t0)
            time.sleep(0.3)
    finally:
        style.evaluate("e => e.remove()")
    ms = np.asarray(times) * 1e3
    res = {"presses": len(ms), "p50_ms": round(float(np.median(ms)), 1), "p95_ms": round(float(np.percentile(ms, 95)), 1),
           "max_ms": round(float(ms.max()), 1)}
    (tmp_path / "control_to_engine.json").write_text(json.dumps(res))
    print(f"control change to engine: {json.dumps(res)}")
    assert res["p50_ms"] < 5000, res  # a busy 2-core machine with software WebGL; a user's browser is far quicker


def test_muted_both_bodies_stand_at_ease(studio, page):
    # what the page is sent (a software-rendered screenshot on a busy machine can take minutes:
    # the README's picture is `python -m studio.bench --screenshot docs/studio_muted.png --muted`)
    studio.set_muted(True)
    try:
        assert wait_for(lambda: studio.source.controls.muted, timeout=5)
        time.sleep(float(studio.source.latency_s) + 2.0)  # the ease to rest, and the G1 after it
        j = np.asarray(studio.source.latest().joints)
        for side in ("left", "right"):
            assert j[J[f"{side}_shoulder"], 1] - j[J[f"{side}_wrist"], 1] > 0.35, f"the {side} arm hangs down"
        assert abs(j[J["left_ankle"], 1] - j[J["right_ankle"], 1]) < 0.01, "both feet on the floor"
        poses = studio.robot.poses()
        if poses is not None:  # the G1 follows the avatar: its hands below its shoulders too
            from robot.visual import body_names

            names = body_names()
            P = np.asarray(poses[0])
            for side in ("left", "right"):
                hand = P[names.index(f"{side}_wrist_yaw_link")] if f"{side}_wrist_yaw_link" in names else None
                sh = P[names.index(f"{side}_shoulder_pitch_link")] if f"{side}_shoulder_pitch_link" in names else None
                if hand is not None and sh is not None:
                    assert sh[1] - hand[1] > 0.2, f"the G1's {side} hand hangs below its shoulder"
    finally:
        studio.set_muted(False)
