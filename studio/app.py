"""DiscoForcing Studio: music in, an SMPL avatar and a simulated Unitree G1 dancing out, live.

A short viser app in three parts, like viser's own examples:

1. the scene (``studio.scene.Stage``): the avatar and the G1 side by side on a floor, a beat ring;
2. the GUI (``studio.gui.build_gui``): music, live controls, robot, readouts, record, errors;
3. the loop (``Studio._loop``): shows the newest frame, refreshes plots and numbers a few
   times a second (their text and series: ``studio.readouts``), and only sends what changed.

The motion comes from ``core.engine.Engine`` (live generation) or, without a trained
checkpoint, from ``studio.playback.MotionPlayback`` (a recorded take); the page says which.

    python -m studio.app --port 8080            # or: discoforcing studio
"""
from __future__ import annotations

import collections
import threading
import warnings
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.audio.io import AudioClipWarning
from core.timebase import FPS
from studio.audio import HOP, SR, file_source, input_device_reason, is_paused, mic_source
from studio.audio_out import open_output
from studio.demo import DemoRunner, pick_tracks, script
from studio.gui import (PLOT_POINTS, GuiHandles, build_gui, label_to_encoder, label_to_sampler, label_to_view,
                        md_text, replace_upload)
from studio.readouts import (SILENCE_DB, TempoReading, TempoReadout, TickStats, audio_notes, error_text, loudness_db,
                             plot_series, readout_lines, song_position,
                             status_line)
from studio.recorder import Recorder, robot_npz_bytes, take_meta, wire_take
from studio.robot_link import RobotLink, reference_for, robot_trajectory
from studio.scene import Stage, load_avatar, load_robot_meshes
from studio.source import open_source
from studio.tracks import Track, TrackList, demo_tracks
from studio.uploads import UploadError, accept_upload, studio_dir

HISTORY = 300  # frames kept for the plots (10 s at 30 Hz)


@dataclass(frozen=True)
class StudioConfig:
    host: str = "127.0.0.1"
    port: int = 8080
    checkpoint: str | None = None
    smpl_model: str | None = None
    motion: str | None = None
    sound: bool = True  # False: never open a sound device (tests)
    folder: Path | None = None  # the studio's own folder (uploads); default studio_dir()
    robot_mode: str = "kinematic"
    # torch CPU threads. One is as fast for the live network (a few small matmuls a tick) and
    # leaves the other core to the web server, the robot simulation and the browser itself.
    threads: int = 1
    # The engine thread asks the OS for real-time scheduling (granted to root or an rtprio
    # limit, as for audio software; otherwise it runs as before and the page says so).
    realtime: bool = True
    view: str = "recentre"  # "recentre": both bodies on their marks; "follow": the camera follows them


class Studio:
    """The running app: ``Studio(config)`` starts everything; ``close()`` stops it."""

    def __init__(self, config: StudioConfig = StudioConfig()) -> None:
        import viser

        self.config = config
        if config.threads:
            import torch

            torch.set_num_threads(max(1, int(config.threads)))
        self.folder = Path(config.folder) if config.folder else studio_dir()
        self._lock = threading.RLock()
        self.errors: collections.deque[str] = collections.deque(maxlen=30)
        self.events: collections.deque[tuple[float, str]] = collections.deque(maxlen=50)
        self._hist: collections.deque[tuple] = collections.deque(maxlen=HISTORY)
        self._shown_times: collections.deque[float] = collections.deque(maxlen=90)
        self._latest: Any = None
        self._robot_hist: collections.deque[tuple] = collections.deque(maxlen=PLOT_POINTS)
        self._shown: Any = None
        self._stop = threading.Event()
        self.ticks = TickStats()
        self.tempo = TempoReadout()  # the beat tracker's tempo, steadied (what beat lock times the dance on)
        self._music_time = 0.0  # music time (s, on the timeline) of the newest frame
        self._level = -120.0  # loudness of the newest frame's audio (dB below full scale)
        self._upload_stale = False
        self.upload_message = ""
        self.mic: Any = None
        self.current: Track | None = None

        # --- the bodies, the motion source, music and sound
        avatar, avatar_notes, offsets = load_avatar(config.smpl_model)
        opened = open_source(config.checkpoint, config.motion, offsets=offsets, realtime=config.realtime)
        self.source, self.kind = opened.source, opened.kind
        self.program, self.clock = self.source.program, self.source.clock
        self.tracks = TrackList(demo_tracks())
        self.output = open_output(self.program, self.clock, delay_s=float(self.source.latency_s), volume=0.8,
                                  enable=config.sound)
        self.recorder = Recorder(music_events=self.program.events if hasattr(self.program, "events") else None)
        # an imported real-dance clip (data import-g1moves) brings its own G1 reference: play that
        self.robot = RobotLink(config.robot_mode, reference=reference_for(config.motion))

        # --- the scene
        self.server = viser.ViserServer(host=config.host, port=config.port)
        meshes, rest, robot_notes = load_robot_meshes()
        self.stage = Stage(self.server, avatar, meshes, rest, mode=config.view)

        # --- the GUI
        out_note = "" if self.output.available else f"{self.output.reason} — the timeline runs on the system clock and nothing is played."
        self.mic_reason = input_device_reason() if config.sound else "sound devices disabled"
        robot_note = " ".join([self.robot.note] + robot_notes).strip()
        self.gui: GuiHandles = build_gui(
            self.server, self.source.controls, dict(self.source.control_ranges), self.tracks.labels(),
            mic_reason=self.mic_reason, output_note=out_note, notes=opened.notes + avatar_notes,
            robot_available=self.robot.available, robot_note=robot_note,
            robot_mode=config.robot_mode if self.robot.available else "off")
        self._wire()
        self.server.on_client_disconnect(self._on_disconnect)
        self.demo = DemoRunner(self.play_track, self.set_muted, on_done=self._demo_done)

        # --- go: dance to the first track with no further step
        self.source.subscribe(self._on_frame)
        self.play_track(self.tracks.all()[0])
        self.source.start()
        self._thread = threading.Thread(target=self._loop, name="studio-loop", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ address, shutdown
    @property
    def port(self) -> int:
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        host = self.config.host if self.config.host not in ("0.0.0.0", "::") else "localhost"
        return f"http://{host}:{self.port}"

    def close(self) -> None:
        self._stop.set()
        self.demo.stop()
        for fn in (self.source.stop, self.output.close, self.robot.close, self._close_mic, self.server.stop):
            try:
                fn()
            except Exception:
                pass

    # ------------------------------------------------------------------ actions (any thread)
    def _error(self, where: str, e: BaseException | str) -> None:
        msg = e if isinstance(e, str) else f"{type(e).__name__}: {e}"
        self.errors.append(f"{time.strftime('%H:%M:%S')} {where}: {msg}")

    def _event(self, label: str) -> None:
        self.events.append((self.clock.now_samples() / SR, label))

    def play_track(self, track: Track) -> None:
        """Switch the music (and so the dance) to ``track`` now; on failure keep what plays."""
        try:
            samples = track.samples()
        except Exception as e:
            self._error(f"track {track.name}", e)
            return
        with self._lock:
            self._close_mic()
            self.program.set_source(file_source(samples, track.name))
            self.current = track
            self._event(f"▶ {track.name}")
        if self.gui.track.value != track.label:
            self.gui.track.value = track.label
        if self.gui.mic.value:
            self.gui.mic.value = False

    def set_muted(self, muted: bool) -> None:
        muted = bool(muted)
        with self._lock:
            _, warns = self.source.set_controls(muted=muted)
            if hasattr(self.program, "set_muted"):
                self.program.set_muted(muted)
            self._event("mute" if muted else "unmute")
        if self.gui.mute.value != muted:
            self.gui.mute.value = muted

    def set_paused(self, paused: bool) -> None:
        (self.clock.pause if paused else self.clock.resume)()
        self.gui.play.label = "Play" if paused else "Pause"

    def set_control(self, name: str, value: Any) -> list[str]:
        controls, warns = self.source.set_controls(**{name: value})
        self.gui.warnings.content = "  \n".join(f"⚠ {w}" for w in warns)
        self.gui.warnings.visible = bool(warns)
        return warns

    def _close_mic(self) -> None:
        if self.mic is not None:
            close = getattr(self.mic, "close", None)
            if callable(close):
                close()
            self.mic = None

    def upload(self, name: str, content: bytes) -> Track | None:
        """Accept an upload and play it, or show why not (the music keeps playing either way)."""
        try:
            with warnings.catch_warnings(record=True) as caught:  # a clipped file plays: say so on the page
                warnings.simplefilter("always", AudioClipWarning)
                track = self.tracks.add(accept_upload(name, content, self.folder / "uploads"))
        except UploadError as e:
            self.upload_message = f"Upload refused: {e}"
            self.gui.music_note.content = f"**Upload refused:** {md_text(e)}"
            self._error("upload", str(e))
            return None
        except Exception as e:  # never let an upload stop the music
            self.upload_message = f"Upload failed: {e}"
            self.gui.music_note.content = f"**Upload failed:** {md_text(e)}"
            self._error("upload", e)
            return None
        self.gui.track.options = self.tracks.labels()
        self.upload_message = f"Uploaded {track.name} ({len(track.samples()) / SR:.1f} s)."
        note = audio_notes([w.message for w in caught])
        self.gui.music_note.content = f"Uploaded **{md_text(track.name)}** ({len(track.samples()) / SR:.1f} s)." + (
            f"  \n{note}" if note else "")
        self.play_track(track)
        return track

    # ------------------------------------------------------------------ callbacks
    def _on_upload(self, e: Any) -> None:
        f = e.target.value
        track = self.upload(f.name, f.content)
        if track is None and e.client is not None:
            e.client.add_notification("Upload refused", md_text(self.upload_message), color="red",
                                      auto_close_seconds=10.0)

    def _on_disconnect(self, _client: Any) -> None:
        """A browser left: if it was uploading, the upload button is stuck (``gui.replace_upload``)."""
        self._upload_stale = True

    def _wire(self) -> None:
        g = self.gui

        g.view.on_update(lambda _e: self.stage.set_mode(label_to_view(g.view.value)))
        g.recentre.on_click(lambda _e: self.stage.reset_cameras())

        @g.track.on_update
        def _(_e) -> None:
            if self.current is None or g.track.value != self.current.label:
                try:
                    self.play_track(self.tracks.get(g.track.value))
                except KeyError as e:
                    self._error("track", e)

        g.upload.on_upload(self._on_upload)

        @g.mic.on_update
        def _(_e) -> None:
            if g.mic.value and self.mic is None:
                src, reason = mic_source()
                if src is None:
                    g.mic.value = False
                    g.music_note.content = f"Microphone: {reason}."
                    return
                with self._lock:
                    self.mic = src
                    self.program.set_source(src)
                    self.current = None
                    self._event("🎤 microphone")
            elif not g.mic.value and self.mic is not None:
                self.play_track(self.tracks.get(g.track.value))

        g.play.on_click(lambda _e: self.set_paused(not is_paused(self.clock)))
        g.mute.on_update(lambda _e: self.set_muted(g.mute.value) if g.mute.value != self.source.controls.muted else None)

        @g.volume.on_update
        def _(_e) -> None:
            self.output.volume = float(g.volume.value)

        @g.demo.on_click
        def _(_e) -> None:
            if self.demo.running:
                self.demo.stop()
                return
            a, b = pick_tracks(self.tracks.all())
            g.demo.label = "Stop demo"
            self._event("demo")
            self.demo.start(script(a, b))

        for name in ("guidance", "beat_lock", "l_ctx", "l_hist", "window", "steps"):
            h = getattr(g, name)
            cast = float if name in ("guidance", "beat_lock") else int
            h.on_update(lambda _e, n=name, h=h, c=cast: self.set_control(n, c(h.value)))
        g.sampler.on_update(lambda _e: self.set_control("sampler", label_to_sampler(g.sampler.value)))
        g.encoder.on_update(lambda _e: self.set_control("encoder", label_to_encoder(g.encoder.value)))
        g.seed.on_update(lambda _e: self.set_control("seed", int(g.seed.value)))
        g.hold.on_update(lambda _e: self.set_control("hold", bool(g.hold.value)))

        @g.reset.on_click
        def _(_e) -> None:
            self.source.reset()
            self._event("reset")

        @g.robot_mode.on_update
        def _(_e) -> None:
            self.robot.set_mode(g.robot_mode.value)

        if g.robot_tracker is not None:
            @g.robot_tracker.on_update
            def _(_e) -> None:
                from studio.robot_link import TRACKERS

                self.robot.set_tracker({v: k for k, v in TRACKERS.items()}[g.robot_tracker.value])
                self._set(g.robot_note, "content", md_text(self.robot.note))
                self._set(g.robot_note, "visible", bool(self.robot.note))

        wire_take(g, self.recorder, self._take_meta, robot_take=lambda m: robot_npz_bytes(robot_trajectory(m, self.robot.mode, self.robot.tracker)),
                  robot_available=self.robot.available, on_error=self._error)

    def _take_meta(self) -> dict[str, Any]:
        return take_meta(self.source, self.kind, self.robot.mode if self.robot.available else "off",
                         self.current.name if self.current else ("microphone" if self.mic is not None else None))

    def _demo_done(self) -> None:
        self.gui.demo.label = "Play music transition demo"

    # ------------------------------------------------------------------ frames and the loop
    def _on_frame(self, frame: Any) -> None:
        """Engine thread: keep it fast."""
        # The music frame this frame dances to. The engine's own ``music_time_s`` counts frames
        # from the stream's start, not from the timeline's (the start-up catch-up, a skip ahead):
        # the tick that emits a frame consumed music frame tau, ``latency_frames`` after its own.
        tau = getattr(self.source, "tau", None)
        if tau is not None:
            music_frame = int(tau) - 1 - int(getattr(self.source, "latency_frames", 0))
        else:
            music_frame = int(round(frame.music_time_s * FPS))
        self._music_time = music_frame / FPS
        end = (music_frame + 1) * HOP
        try:  # the sound of this frame, as the model heard it (muted: silence)
            level = loudness_db(self.program.window(end, SR // FPS)) if hasattr(self.program, "window") else 0.0
        except Exception:
            level = 0.0
        self._level = level
        silent = level < SILENCE_DB or bool(self.source.controls.muted)
        self._latest = frame
        self.recorder.add(frame, self._music_time)
        self.robot.push(frame)
        self.ticks.add(music_frame, float(frame.tick_ms))
        tracker = getattr(self.source, "tracker", None)  # the engine's; a played-back take has none
        if tracker is not None:
            self.tempo.add(float(tracker.state.bpm), tracker.song_start)
        self._hist.append((self._music_time, max(level, -60.0), 0.0 if silent else frame.beat_phase, frame.tick_ms))

    def _share_engine_priority(self) -> None:
        """With a real-time engine thread, the process's other threads (the web server, the
        robot, this loop, threads started later) run real-time too, below it: they hold the
        GIL it needs (``core.engine.share_realtime``). Where the OS refused the engine real-time
        scheduling, they run a little below it instead (``core.engine.share_nice``). The main
        thread is left as it is."""
        from core.engine import share_nice, share_realtime

        priority = str(getattr(self.source, "priority", "") or "")
        engine = getattr(self.source, "_thread", None)
        others = [t for t in threading.enumerate() if t is not threading.main_thread() and t is not engine]
        if priority.startswith("real-time"):
            share_realtime(others)
        elif priority.startswith("normal (") and getattr(self.source, "realtime", False):
            share_nice(others)  # asked and refused ("normal (real-time scheduling refused: ...)")

    def _loop(self) -> None:
        next_panel = 0.0
        next_priority = 0.0
        while not self._stop.is_set():
            try:
                if time.monotonic() >= next_priority:  # threads start later too (the robot, a demo)
                    next_priority = time.monotonic() + 5.0
                    self._share_engine_priority()
                frame = self._latest
                if frame is not None and frame is not self._shown:
                    silent = self._level < SILENCE_DB or bool(self.source.controls.muted)
                    self.stage.show(frame, self.robot.poses(), silent=silent)
                    self._shown = frame
                    self._shown_times.append(time.monotonic())
                # The music timeline runs on the clock, not on the engine: if the model lags
                # (a busy CPU), the listener still hears the track without gaps.
                if hasattr(self.program, "ensure"):
                    self.program.ensure(int(self.clock.now_samples()))
                now = time.monotonic()
                if now >= next_panel:
                    next_panel = now + 0.25
                    self._refresh_panel()
                    if self._upload_stale and replace_upload(self.server, self.gui, self._on_upload):
                        self._upload_stale = False
                self.stage.follow_cameras()
            except Exception as e:
                self._error("studio loop", e)
                time.sleep(0.2)
            time.sleep(0.008)

    def fps(self) -> float:
        t = [x for x in self._shown_times if x > time.monotonic() - 1.5]
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 2 and t[-1] > t[0] else 0.0

    def _set(self, handle: Any, attr: str, value: Any) -> None:
        if getattr(handle, attr) != value:
            setattr(handle, attr, value)

    def _readout_lines(self, f: Any, fps: float, metrics: dict[str, float]) -> list[str]:
        """The numbers under Readouts (``studio.readouts.readout_lines``) for this studio now."""
        lat = float(self.source.latency_s)
        return readout_lines(
            f, fps=fps, metrics=metrics, ticks=self.ticks, latency_s=lat,
            latency_frames=getattr(self.source, "latency_frames", round(lat * FPS)),
            sound_delay_s=float(getattr(self.output, "delay_s", lat)) if self.output.available else None,
            priority=str(getattr(self.source, "priority", "") or ""), muted=bool(self.source.controls.muted),
            level_db=self._level, music_time_s=self._music_time, events=self.events, **self._song_readout(f))

    def _song_readout(self, f: Any) -> dict[str, Any]:
        """Where in the song playing the shown frame is, its length, and the tempo readout."""
        track, events = self.current, getattr(self.program, "events", None)
        length = None
        if track is not None and self.mic is None:
            try:
                length = len(track.samples()) / SR
            except Exception:
                length = None
        pos = song_position(self._music_time, events() if callable(events) else [], length)
        tracker = getattr(self.source, "tracker", None)
        tempo = self.tempo.read() if tracker is not None else None
        if tracker is None and f is not None and getattr(f, "tempo_bpm", 0) > 0:  # a played-back take's own
            tempo = TempoReading(float(f.tempo_bpm), True, float(f.tempo_bpm), float(f.tempo_bpm))
        return {"song_s": pos, "song_len_s": length, "tempo": tempo}

    def _refresh_panel(self) -> None:
        g = self.gui
        fps = self.fps()
        metrics = self.robot.metrics()
        plots = plot_series(list(self._hist), self.events, fps, PLOT_POINTS)
        if plots is not None:
            x, g.music_plot.data, g.latency_plot.data = plots
            sat, force = self.robot.window_metrics()
            self._robot_hist.append((x[-1], sat, force))
            rh = np.asarray(self._robot_hist)
            rh = rh[rh[:, 0] >= x[0]] if len(rh) else rh
            if len(rh) >= 2:
                g.robot_plot.data = (rh[:, 0], rh[:, 1], rh[:, 2])
        f = self._latest
        lat = float(self.source.latency_s)
        if hasattr(self.output, "delay_s") and abs(self.output.delay_s - lat) > 1e-6:
            self.output.delay_s = lat  # the window knob changed the latency: keep sound on the motion
        self._set(g.numbers, "content", "  \n".join(self._readout_lines(f, fps, metrics)))
        music = "🎤 microphone" if self.mic is not None else (md_text(self.current.name) if self.current else "—")
        self._set(g.status, "content", status_line(self.kind, music, is_paused(self.clock), bool(self.source.controls.muted),
                                                   self.recorder.recording))

        errs = [str(e) for e in list(getattr(self.source, "errors", []))[-5:]]
        for e in (self.robot.last_error(), getattr(self.output, "last_error", None)):
            if e:
                errs.append(str(e))
        errs += list(self.errors)[-6:]
        self._set(g.errors, "content", error_text(errs))


def main(host: str = "127.0.0.1", port: int = 8080, checkpoint: str | None = None, smpl_model: str | None = None,
         motion: str | None = None, open_seconds: float | None = None) -> int:
    """Start the studio and serve until Ctrl-C (or for ``open_seconds``).

    Args:
        host: Address to bind (127.0.0.1: this machine only).
        port: Port to try first; viser takes the next free one if it is busy.
        checkpoint: Checkpoint folder for the engine (default: the shipped one).
        smpl_model: An SMPL model file to show instead of the default avatar.
        motion: A recorded motion .npz to play instead of live generation.
        open_seconds: Stop after this many seconds (for scripts and tests).
    """
    studio = Studio(StudioConfig(host=host, port=port, checkpoint=checkpoint, smpl_model=smpl_model, motion=motion))
    print(f"DiscoForcing Studio: {studio.url}  ({studio.kind})", flush=True)
    try:
        t0 = time.monotonic()
        while open_seconds is None or time.monotonic() - t0 < open_seconds:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        studio.close()
    return 0


def cli(argv: list[str] | None = None) -> int:
    """``python -m studio.app [--host H] [--port P] [--checkpoint DIR] [--smpl-model PATH] [--motion NPZ]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m studio.app", description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (127.0.0.1: this machine only)")
    ap.add_argument("--port", type=int, default=8080, help="port to try first; the next free one is taken if busy")
    ap.add_argument("--checkpoint", default=None, help="checkpoint folder (default: the shipped one)")
    ap.add_argument("--smpl-model", default=None, help="an SMPL model file to show instead of the default avatar")
    ap.add_argument("--motion", default=None, help="a recorded motion .npz to play instead of live generation")
    ap.add_argument("--open-seconds", type=float, default=None, help="stop after this many seconds")
    a = ap.parse_args(argv)
    return main(host=a.host, port=a.port, checkpoint=a.checkpoint, smpl_model=a.smpl_model, motion=a.motion,
                open_seconds=a.open_seconds)


if __name__ == "__main__":
    raise SystemExit(cli())
