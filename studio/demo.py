"""The music transition demo: a track, an abrupt switch to another tempo and style mid-phrase,
a mute, the music back. Runs on its own thread against two callbacks of the app."""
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
