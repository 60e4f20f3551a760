"""The studio driven in headless Chromium (Debian's /usr/bin/chromium through Playwright).

One studio and one page for the module: the page connects, the avatar dances, Mute stills it
and un-mute brings it back, a slider reaches the engine, an uploaded WAV plays, a non-audio
upload is refused on the page (its message shown as text, not markup), a held-out recorded
song uploaded is danced to on its beats, a browser that leaves
in the middle of an upload leaves the button usable for the next one, and a screenshot is
taken (into the test's own folder: the README's pictures come from
``python -m studio.bench --screenshot docs/studio.png``).
"""
from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from _util import BROWSER_NICE, free_port, wait_for

from studio.browser import CHROMIUM, launch

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[1]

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
def browser():
    with playwright_sync.sync_playwright() as p:
        b = launch(p, nice=BROWSER_NICE)
        yield b
        b.close()


def open_page(browser, url):
    pg = browser.new_page(viewport={"width": 1200, "height": 720})
    pg.goto(url)
    pg.wait_for_function("!document.body.innerText.includes('Connecting')", timeout=300_000)  # a busy machine
    pg.wait_for_function("document.body.innerText.includes('DiscoForcing Studio')", timeout=300_000)  # the panel is in
    return pg


@pytest.fixture(scope="module")
def page(studio, browser):
    pg = open_page(browser, studio.url)
    yield pg
    pg.close()


@contextlib.contextmanager
def panel_only(page):
    """Hide the 3D canvas while the test drives the panel: software WebGL on a busy 2-core
    machine otherwise takes many seconds to deliver each input event. (The scene keeps being
    sent; the tests of motion read the server side.)"""
    style = page.add_style_tag(content="canvas { display: none !important; }")
    try:
        yield
    finally:
        style.evaluate("e => e.remove()")


def movement(studio, seconds: float = 1.0) -> float:
    """Mean joint speed (m/s) of the emitted body over ``seconds`` of frames, root travel
    removed (a path length, so a pose that comes back on the next beat still counts)."""
    got = []
    unsubscribe = studio.source.subscribe(lambda f: got.append(np.asarray(f.joints) - np.asarray(f.joints)[0]))
    time.sleep(seconds)
    if callable(unsubscribe):
        unsubscribe()
    if len(got) < 3:
        return 0.0
    j = np.stack(got)
    return float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * 30)


def test_page_connects_and_shows_the_studio(page):
    with panel_only(page):
        text = page.inner_text("body")
    assert "Connecting" not in text
    assert "DiscoForcing Studio" in text
    assert page.get_by_role("button", name="Upload your music").is_visible()


def test_avatar_pose_changes_over_time(studio, page):
    assert wait_for(lambda: studio.stage.frames_shown > 10, timeout=10)
    a = studio.stage.last_wxyzs.copy()
    time.sleep(0.7)
    assert np.abs(studio.stage.last_wxyzs - a).max() > 1e-3  # bone rotations sent to the page changed


def test_mute_silences_what_the_model_hears_and_unmute_brings_the_music_back(studio, page):
    # What the click must do: the engine hears silence from the next tick and the music again
    # after un-mute, while the stream goes on; the body stands still within 1 s of the silence
    # reaching the shown frames (the hold, core.motion.beat_lock) and dances again.
    src = studio.source
    heard = lambda: src.program.read(max(0, getattr(src, "tau", 0) - 3) * 735, 2 * 735)  # noqa: E731
    dancing = movement(studio, 2.0)  # two seconds: a calm bar of the intro does not decide it
    assert dancing > 0.02, "the avatar dances to the demo track"
    with panel_only(page):
        page.get_by_label("Mute").click()
        assert wait_for(lambda: src.controls.muted, timeout=2)
        assert wait_for(lambda: np.abs(heard()).max() < 1e-5, timeout=4), "the model hears silence"
        # the shown frames trail what the model hears by the engine latency; then 1 s to stop
        time.sleep(float(src.latency_s) + 1.0)
        quiet = movement(studio, 1.0)
        assert quiet < 0.1 * dancing, f"the avatar stops within 1 s of the silence ({quiet:.3f} vs {dancing:.3f} m/s)"
        page.get_by_label("Mute").click()
        assert wait_for(lambda: not src.controls.muted, timeout=2)
        assert wait_for(lambda: np.abs(heard()).max() > 1e-3, timeout=6), "the music is back"
        assert wait_for(lambda: movement(studio, 0.5) > 0.02, timeout=6), "and the avatar dances"
    print(f"mean joint speed dancing {dancing:.3f} m/s, muted {quiet:.3f} m/s")


def test_slider_change_reaches_the_engine(studio, page):
    before = studio.source.controls.guidance
    with panel_only(page):
        slider = page.get_by_role("slider").nth(1)  # Volume is first; then Guidance ω
        slider.focus()
        page.keyboard.press("ArrowRight")
    assert wait_for(lambda: studio.source.controls.guidance != before, timeout=3)
    assert studio.source.controls.guidance == pytest.approx(before + 0.1, abs=1e-6)


def test_uploaded_wav_starts_playing(studio, page, tmp_path):
    t = np.arange(int(1.5 * SR())) / SR()
    path = tmp_path / "my_song.wav"
    sf.write(path, (0.4 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), SR())
    with panel_only(page):
        with page.expect_file_chooser() as fc:
            page.get_by_role("button", name="Upload your music").click()
        fc.value.set_files(str(path))
        assert wait_for(lambda: studio.current is not None and studio.current.name == "my_song", timeout=15)
        page.wait_for_function("document.body.innerText.includes('my_song')", timeout=15_000)
    time.sleep(0.3)
    now = studio.clock.now_samples()
    heard = studio.program.read(now - SR() // 5, SR() // 10)
    assert np.abs(heard).max() > 0.1  # the 220 Hz tone is what plays now


def test_non_audio_upload_is_refused_on_the_page(studio, page, tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("not music")
    playing = studio.current
    with panel_only(page):
        with page.expect_file_chooser() as fc:
            page.get_by_role("button", name="Upload your music").click()
        fc.value.set_files(str(path))
        page.wait_for_function("document.body.innerText.includes('not a music file')", timeout=15_000)
    assert studio.current is playing


def test_refused_upload_message_is_text_not_markup(studio, page, tmp_path):
    path = tmp_path / "song.wav"
    path.write_text("this is a text file, not audio")
    with panel_only(page):
        with page.expect_file_chooser() as fc:
            page.get_by_role("button", name="Upload your music").click()
        fc.value.set_files(str(path))
        page.wait_for_function("document.body.innerText.includes('could not be read as audio')", timeout=15_000)
        text = page.inner_text("body")
    assert "<uploaded bytes>" in text, "the message's angle brackets are shown as written"
    assert "**" not in text


def test_a_browser_that_leaves_mid_upload_does_not_block_the_next_upload(studio, browser, tmp_path):
    # A big file makes a slow upload (~300 parts of 512 KB); the first browser closes while it
    # is under way. viser replays upload progress to browsers that connect later, so without
    # care "Upload your music" stays disabled for everyone, waiting for the rest of the file.
    big = tmp_path / "big.wav"
    rng = np.random.default_rng(0)
    sf.write(big, (0.1 * rng.standard_normal(int(SR() * 1700))).astype(np.float32), SR(), subtype="FLOAT")
    assert 140e6 < big.stat().st_size < 200 * 2**20
    states = studio.server.gui._current_file_upload_states  # viser's in-flight uploads
    first = open_page(browser, studio.url)
    playing = studio.current
    with panel_only(first):
        # the button's own file input (what its click opens; a click waits for a paint that a
        # software-rendered page on a busy machine may not do for a long time)
        first.locator("input[type=file]").first.set_input_files(str(big), timeout=300_000)
        assert wait_for(lambda: any(0 < len(st["parts"]) < st["part_count"] for st in list(states.values())),
                        timeout=60, step=0.01), "the upload is under way"
    first.close()
    assert wait_for(lambda: not states, timeout=10), "the server dropped the half-sent file"
    second = open_page(browser, studio.url)
    try:
        with panel_only(second):
            button = second.get_by_role("button", name="Upload your music")
            assert wait_for(button.is_enabled, timeout=10), "the upload button is usable after the other browser left"
            assert studio.current is playing, "the half-sent file never played"
            song = tmp_path / "after.wav"
            t = np.arange(int(1.5 * SR())) / SR()
            sf.write(song, (0.4 * np.sin(2 * np.pi * 330 * t)).astype(np.float32), SR())
            second.locator("input[type=file]").first.set_input_files(str(song), timeout=300_000)
            # a starved page sends the file's chunks slowly: as long as the panel waits
            assert wait_for(lambda: studio.current is not None and studio.current.name == "after", timeout=300)
    finally:
        second.close()


def test_screenshot(studio, page, tmp_path):
    from studio.browser import screenshot

    out = screenshot(studio, page, tmp_path / "studio.png", settle_s=5.0)
    assert out.stat().st_size > 20_000


HELD_OUT = "fretsonfire-songs-muldjord"  # a package of the recorded test split (28 MB): never trained on


def held_out_song(tmp_path) -> tuple[Path, float]:
    """The middle 45 s of the held-out package's first song at 90-135 bpm (librosa's tempo on its
    middle 30 s), as
    a WAV, fetched by name if the cache lacks it; the test is skipped, saying why, if it cannot
    be had. (Above 135 bpm beat lock hits every other beat, and below 90 a song is often a fast
    one that librosa reads at half time: armygeddon is 86 bpm on this excerpt and 172 on the
    recorded-music evaluation's. At half time either parity of the fast beats is on the beat,
    so "half a beat off" is no chance level there; the recorded-music record scores those apart.)"""
    import librosa

    from core.data.songs import DEFAULT_CACHE, fetch_packages, find_songs, load_song

    root = DEFAULT_CACHE / "pkg" / HELD_OUT
    if not root.is_dir():
        try:
            fetch_packages([HELD_OUT], DEFAULT_CACHE)
        except Exception as e:  # no apt-get, no network: nothing to upload
            pytest.skip(f"the held-out song package {HELD_OUT} could not be fetched ({e}); "
                        f"`discoforcing data fetch-music --packages {HELD_OUT}` fetches it")
    for song in find_songs([root]):
        y = load_song(song, 45.0)[0]  # 45 s: the test listens for 33 s after the upload
        mid = y[max(0, (len(y) - 30 * SR()) // 2):][:30 * SR()]  # tempo on the middle 30 s
        bpm = float(np.atleast_1d(librosa.beat.beat_track(y=mid, sr=SR(), hop_length=HOP())[0])[0])
        if 90.0 <= bpm < 135.0:
            path = tmp_path / f"{song.id.split('__')[-1]}.wav"
            sf.write(path, y, SR())
            return path, bpm
    pytest.skip(f"{HELD_OUT} has no song at 90-135 bpm")


def test_an_uploaded_recorded_song_is_danced_to_on_its_beats(studio, browser, tmp_path):
    # A user's song that no one here made: the body's speed dips (motion beats) must fall on
    # the song's own beats (librosa's offline tracker on what was played), well above the same
    # motion against those beats moved half a beat.
    import librosa

    from core.eval.metrics import clip_bas, get_protocol

    path, bpm = held_out_song(tmp_path)
    eng, got = studio.source, []
    page = open_page(browser, studio.url)  # its own page, closed after: the shared one stays as it was
    try:
        with panel_only(page):
            page.locator("input[type=file]").first.set_input_files(str(path), timeout=300_000)
            # a 45-s WAV through a starved page's upload chunks: as long as the panel waits
            assert wait_for(lambda: studio.current is not None and studio.current.name == path.stem, timeout=300)
            # Scored from 3 s of the song on, in music time (the engine may trail the clock on a
            # busy machine): the tracker has its tempo from the new song by then.
            switches = [e for e in studio.program.events() if e.kind == "switch"]
            k0 = ([e for e in switches if e.name == path.stem] or switches)[-1].sample // HOP() + 90
            assert wait_for(lambda: int(eng.tau) - 1 - int(eng.latency_frames) >= k0, timeout=120)
            # each frame with the music frame it dances to (as Studio._on_frame counts it: the
            # frame's own index counts from the stream's start, not the timeline's)
            unsubscribe = eng.subscribe(lambda f: got.append((int(eng.tau) - 1 - int(eng.latency_frames),
                                                              np.asarray(f.joints))))
            sound: dict[int, np.ndarray] = {}  # what was played, read as it goes: the program's history is bounded
            t_end = time.time() + 30.0
            while time.time() < t_end:
                time.sleep(2.0)
                ks = [a for a, _ in list(got)]
                lo, hi = (max(sound) + 1 if sound else (ks[0] if ks else 0)), (ks[-1] if ks else -1)
                if hi >= lo:
                    clip = studio.program.read(lo * HOP(), (hi - lo + 1) * HOP())
                    sound.update({kk: clip[i * HOP():(i + 1) * HOP()] for i, kk in enumerate(range(lo, hi + 1))})
            if callable(unsubscribe):
                unsubscribe()
    finally:
        page.close()
    got = [g for g in got if g[0] in sound and g[0] >= k0]
    k = np.array([a for a, _ in got])
    # Beats are read on each run of consecutive music frames (at least 5 s): on an overloaded
    # machine the engine may skip ahead ("frames behind"), and a gap would break the motion's
    # beats. The runs' scores are pooled, weighted by their beats.
    runs = [r for r in np.split(np.arange(len(k)), np.flatnonzero(np.diff(k) != 1) + 1) if len(r) >= 150]
    n_run = sum(len(r) for r in runs)
    assert n_run >= 450, (f"at least 15 s in runs of consecutive frames ({len(k)} frames, runs "
                          f"{[len(r) for r in runs]}; engine errors: {studio.source.errors[-3:]})")
    P = get_protocol("bailando")
    scores = []  # (BAS on the song's beats, BAS half a beat off, beats)
    for r in runs:
        joints = np.stack([got[i][1] for i in r])
        played = np.concatenate([sound[got[i][0]] for i in r])
        _, beats = librosa.beat.beat_track(y=np.asarray(played, np.float32), sr=SR(), hop_length=HOP())
        beats = np.asarray(beats, np.int64)
        if len(beats) < 4:
            continue
        half = int(round(np.median(np.diff(beats)) / 2))
        scores.append((clip_bas(joints, beats, P), clip_bas(joints, beats + half, P), len(beats)))
    n_beats = sum(b for *_, b in scores)
    rms = float(np.sqrt(np.mean(np.square(np.concatenate([sound[a] for a in k])))))
    assert n_beats >= 8, (f"librosa found {n_beats} beats in the {n_run / 30:.1f} s played "
                          f"(RMS {rms:.4f}, music frames {k[0]}..{k[-1]}, track {studio.current.name})")
    own = sum(a * b for a, _, b in scores) / n_beats
    off = sum(o * b for _, o, b in scores) / n_beats
    print(f"{path.stem} ({bpm:.0f} bpm): BAS {own:.3f} on its beats, {off:.3f} half a beat off "
          f"({len(scores)} runs, {n_beats} beats)")
    assert own > 0.4 and own - off > 0.1, f"BAS {own:.3f} on the song's beats, {off:.3f} half a beat off"


def SR() -> int:
    from studio.audio import SR as sr

    return sr


def HOP() -> int:
    from studio.audio import HOP as hop

    return hop
