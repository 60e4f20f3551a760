"""The music transition demo: a track, an abrupt switch to another tempo and style mid-phrase,
a mute, the music back. Runs on its own thread against two callbacks of the app;
``measure_relock`` plays the same script through the engine offline and says how many beats
of the new track pass before the dance is on them."""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable

from studio.tracks import Track


@dataclass(frozen=True)
class Step:
    at_s: float  # seconds after the demo starts
    action: str  # "track" | "mute" | "unmute" | "end"
    track: Track | None = None


def script(first: Track, second: Track) -> tuple[Step, ...]:
    """8.4 s of the first track (the switch lands mid-phrase, off the bar line), 6 s of the
    second, 3 s of silence, the second track back for 6 s."""
    return (Step(0.0, "track", first), Step(8.4, "track", second), Step(14.4, "mute"),
            Step(17.4, "unmute"), Step(23.4, "end"))


def pick_tracks(tracks: list[Track]) -> tuple[Track, Track]:
    """The user's uploads when there are any (paired with the demo track most unlike them),
    else the two demo tracks with the most different tempo."""
    uploads = [t for t in tracks if t.uploaded]
    demos = [t for t in tracks if not t.uploaded] or tracks
    if len(uploads) >= 2:
        return uploads[-2], uploads[-1]
    if len(uploads) == 1:
        other = max(demos, key=lambda t: abs((t.bpm or 120.0) - 120.0)) if demos else uploads[0]
        return uploads[0], other
    if len(demos) == 1:
        return demos[0], demos[0]
    pairs = [(a, b) for a in demos for b in demos if a is not b]
    return max(pairs, key=lambda ab: (abs((ab[0].bpm or 0) - (ab[1].bpm or 0)), ab[0].style != ab[1].style))


class DemoRunner:
    """Plays a script once; ``stop`` cancels it. ``play(track)``, ``mute(bool)`` do the work."""

    def __init__(self, play: Callable[[Track], None], mute: Callable[[bool], None],
                 on_done: Callable[[], None] | None = None) -> None:
        self._play, self._mute, self._on_done = play, mute, on_done
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, steps: tuple[Step, ...]) -> None:
        self.stop()
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(steps, self._cancel), name="studio-demo", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._cancel.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2)

    def _run(self, steps: tuple[Step, ...], cancel: threading.Event) -> None:
        t = 0.0
        try:
            for s in steps:
                if cancel.wait(max(0.0, s.at_s - t)):
                    return
                t = s.at_s
                if s.action == "track" and s.track is not None:
                    self._mute(False)
                    self._play(s.track)
                elif s.action in ("mute", "unmute"):
                    self._mute(s.action == "mute")
        finally:
            if self._on_done is not None:
                self._on_done()


def measure_relock(checkpoint=None, seeds=range(6), tracks: list[Track] | None = None) -> dict:
    """The demo's script (``script(*pick_tracks(tracks))``, the shipped demo tracks by default)
    through the engine on a virtual clock, once per sampling seed: after the switch, how many
    of the second track's beats (librosa's offline beats of it) pass before three consecutive
    motion beats each lie within 3 frames of one (``core.eval.streaming.beat_realign``), and
    the same against those beats moved half a beat (what chance gives). The engine, controls
    and program are the studio's; only the clock is virtual."""
    import librosa
    import numpy as np

    from core.audio.clock import VirtualClock
    from core.audio.sources import ArraySource
    from core.engine import Engine, default_controls
    from core.eval.streaming import beat_realign
    from core.generate import generate, schedule_events
    from core.model.bundle import load_bundle
    from core.timebase import FPS
    from studio.audio import HOP, SR
    from studio.tracks import demo_tracks

    first, second = pick_tracks(tracks if tracks is not None else demo_tracks())
    steps = script(first, second)
    switch_s = next(s.at_s for s in steps if s.action == "track" and s.at_s > 0)
    mute_s = next(s.at_s for s in steps if s.action == "mute")
    unmute_s = next(s.at_s for s in steps if s.action == "unmute")
    end_s = steps[-1].at_s
    b = second.samples()
    _, bt = librosa.beat.beat_track(y=np.asarray(b, np.float32), sr=SR, hop_length=HOP)
    sw, mu = int(round(switch_s * FPS)), int(round(mute_s * FPS))
    beats = np.asarray(bt, np.int64) + sw
    beats = beats[beats < mu]
    half = int(round(np.median(np.diff(beats)) / 2)) if len(beats) > 1 else 0
    bundle = load_bundle(checkpoint)
    rows = []
    for seed in seeds:
        eng = Engine(bundle, clock=VirtualClock(), controls=default_controls(bundle, seed=int(seed)))
        events = schedule_events(2, [switch_s], [(mute_s, unmute_s)])
        frames, _ = generate(eng, [ArraySource(first.samples()), ArraySource(b)], end_s, events)
        joints = np.stack([f.joints for f in frames])[:mu].astype(np.float64)
        rows.append({"seed": int(seed), "realign_beats": beat_realign(joints, beats, sw),
                     "antiphase": beat_realign(joints, beats + half, sw) if half else None})
    within = lambda k: sum(r[k] is not None and r[k] <= 2 for r in rows)  # noqa: E731
    return {"first": first.label, "second": second.label, "switch_s": switch_s, "beats_until_mute": int(len(beats)),
            "runs": len(rows), "within_2_beats": within("realign_beats"), "within_2_beats_antiphase": within("antiphase"),
            "per_seed": rows}
