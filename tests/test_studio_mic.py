"""The live microphone, end to end, through a real audio stack: a private PulseAudio server
(started and stopped here, in the test's own folder) whose null sink ``mic_in`` is the
default source. A song played into that sink is what the studio's microphone hears: the
page's "Live microphone" box is enabled, the engine hears the song, the avatar dances, and
when the song stops it comes to rest.

Skipped where PulseAudio is not installed (Debian: ``make system-deps``, or
``apt-get install pulseaudio pulseaudio-utils alsa-utils libasound2-plugins``)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _util import BROWSER_NICE, free_port, wait_for

from studio.browser import CHROMIUM, launch
from studio.pulse import PulseNullSinks, missing_tools

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[1]
SONG = ROOT / "assets" / "demo" / "house_drop.ogg"

if missing_tools():
    pytest.skip(f"needs PulseAudio for a null-sink microphone ({', '.join(missing_tools())} missing; "
                "apt-get install pulseaudio pulseaudio-utils alsa-utils libasound2-plugins)", allow_module_level=True)
if not Path(CHROMIUM).exists():
    pytest.skip("needs Debian chromium at /usr/bin/chromium", allow_module_level=True)
playwright_sync = pytest.importorskip("playwright.sync_api")


def _fresh_portaudio() -> None:
    """PortAudio lists devices once, when it starts: restart it so it sees the new server."""
    sd = sys.modules.get("sounddevice")
    if sd is not None:
        sd._terminate()
        sd._initialize()


@pytest.fixture(scope="module")
def pulse(tmp_path_factory):
    pa = PulseNullSinks(tmp_path_factory.mktemp("pulse")).start()
    _fresh_portaudio()
    yield pa
    pa.stop()
    _fresh_portaudio()


@pytest.fixture(scope="module")
def studio(pulse, tmp_path_factory):
    from studio.app import Studio, StudioConfig

    s = Studio(StudioConfig(port=free_port(), sound=True, folder=tmp_path_factory.mktemp("studio")))
    yield s
    s.close()


def movement(studio, seconds: float) -> float:
    """Mean joint speed (m/s) of the emitted body, root travel removed."""
    got = []
    unsubscribe = studio.source.subscribe(lambda f: got.append(np.asarray(f.joints) - np.asarray(f.joints)[0]))
    time.sleep(seconds)
    unsubscribe()
    if len(got) < 3:
        return 0.0
    return float(np.linalg.norm(np.diff(np.stack(got), axis=0), axis=-1).mean() * 30)


def heard_level(studio, seconds: float = 0.5) -> float:
    """RMS of what the model heard over the last ``seconds`` (the engine's own input)."""
    src = studio.source
    end = max(0, getattr(src, "tau", 0)) * 735
    x = src.program.window(end, int(seconds * 22050))
    return float(np.sqrt(np.mean(np.square(x, dtype=np.float64))))


def test_the_microphone_hears_a_song_and_the_avatar_dances_then_stands_in_silence(pulse, studio):
    assert studio.mic_reason == "", f"the studio sees the microphone ({studio.mic_reason})"
    assert studio.output.available, f"and plays into PulseAudio ({getattr(studio.output, 'reason', '')})"
    with playwright_sync.sync_playwright() as p:
        browser = launch(p, nice=BROWSER_NICE)
        page = browser.new_page(viewport={"width": 1200, "height": 720})
        page.goto(studio.url)
        page.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=60_000)
        page.add_style_tag(content="canvas { display: none !important; }")  # software WebGL: see the browser tests
        box = page.get_by_label("Live microphone")
        box.wait_for(state="attached", timeout=300_000)  # a busy machine builds the panel slowly
        assert box.is_enabled(), "the Live microphone box is enabled"
        box.click()
        assert wait_for(lambda: studio.mic is not None, timeout=10), "the studio listens to the microphone"
        page.wait_for_function("document.body.innerText.includes('microphone')", timeout=10_000)

        # Silence first: nothing plays into the microphone. (Waited for, not slept: heard_level
        # reads at the engine's own music time, which on a loaded machine trails the switch.)
        assert wait_for(lambda: heard_level(studio) < 1e-3, timeout=15), (
            f"the engine hears silence while nothing plays (level {heard_level(studio):.4f})")
        time.sleep(1.0)
        still_before = movement(studio, 1.5)

        player = pulse.play(SONG)
        try:
            assert wait_for(lambda: heard_level(studio) > 0.01, timeout=10), "the engine hears the song"
            time.sleep(1.5)  # the window's latency, and the dance gets going
            dancing = movement(studio, 3.0)
        finally:
            player.terminate()
            player.wait(timeout=5)
        assert wait_for(lambda: heard_level(studio) < 1e-3, timeout=10), "silence again once the song stops"
        time.sleep(2.5)  # settling (the shipped model comes to rest within ~1.2 s of silence)
        still_after = movement(studio, 1.5)
        browser.close()
    print(f"joint speed: silence {still_before:.3f} m/s, song {dancing:.3f} m/s, silence again {still_after:.3f} m/s")
    assert dancing > 0.05, f"the avatar dances to the song ({dancing:.3f} m/s)"
    assert dancing > 2.0 * max(still_before, still_after), (
        f"it dances clearly more with the song than in silence ({dancing:.3f} vs {still_before:.3f}, {still_after:.3f} m/s)")
    assert still_after < 0.5 * dancing, f"silence makes it stand ({still_after:.3f} vs {dancing:.3f} m/s)"
