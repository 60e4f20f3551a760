"""The panel: ``build_gui`` adds every control and readout to ``server.gui`` (shared by all
browsers, so a new browser sees the current state) and returns them in one dataclass."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

SAMPLER_LABELS = {"tg": "TG (temporal guidance)", "cfg": "CFG"}
ENCODER_LABELS = {"vqpae": "VQ-PAE", "librosa": "librosa"}
PLOT_SECONDS = 10.0
PLOT_POINTS = 150


@dataclass(frozen=True)
class GuiHandles:
    status: Any
    notes: Any
    track: Any
    upload: Any
    mic: Any
    play: Any
    mute: Any
    volume: Any
    music_note: Any
    demo: Any
    guidance: Any
    l_ctx: Any
    l_hist: Any
    window: Any
    steps: Any
    sampler: Any
    encoder: Any
    seed: Any
    reset: Any
    warnings: Any
    robot_mode: Any
    robot_note: Any
    numbers: Any
    music_plot: Any
    latency_plot: Any
    robot_plot: Any
    record: Any
    record_note: Any
    download_npz: Any
    download_bvh: Any
    download_robot: Any
    errors: Any


def _range(ranges: dict, name: str, default: tuple) -> tuple:
    r = ranges.get(name, default)
    return tuple(r) if isinstance(r, (tuple, list)) and len(r) == 2 else default


def _choices(ranges: dict, name: str, default: tuple[str, ...]) -> tuple[str, ...]:
    r = ranges.get(name, default)
    if isinstance(r, (tuple, list)) and all(isinstance(x, str) for x in r):
        return tuple(r)
    return default


def empty_series(n: int = 2, points: int = PLOT_POINTS) -> tuple[np.ndarray, ...]:
    x = np.linspace(-PLOT_SECONDS, 0.0, points)
    return (x,) + tuple(np.zeros(points) for _ in range(n))


def build_gui(server: Any, controls: Any, ranges: dict, track_labels: tuple[str, ...], *, mic_reason: str,
              output_note: str, notes: list[str], robot_available: bool, robot_note: str, robot_mode: str) -> GuiHandles:
    gui = server.gui
    gui.configure_theme(control_width="large", dark_mode=False, show_logo=False, brand_color=(242, 120, 48))
    status = gui.add_markdown("**DiscoForcing Studio** · starting…")
    note_md = gui.add_markdown("\n".join(f"> {n}" for n in notes) if notes else "", visible=bool(notes))

    with gui.add_folder("Music"):
        track = gui.add_dropdown("Track", track_labels, initial_value=track_labels[0])
        upload = gui.add_upload_button("Upload your music", icon=None, mime_type="audio/*",
                                       hint="WAV, FLAC, OGG or MP3, up to 200 MB")
        mic = gui.add_checkbox("Live microphone", False, disabled=bool(mic_reason),
                               hint=f"Disabled: {mic_reason}" if mic_reason else "Dance to the microphone input")
        play = gui.add_button("Pause", icon=None)
        mute = gui.add_checkbox("Mute", controls.muted, hint="The model hears silence and the avatar stops dancing")
        volume = gui.add_slider("Volume", min=0.0, max=1.0, step=0.05, initial_value=0.8)
        lines = [f"Microphone: {mic_reason}." if mic_reason else "", f"Sound: {output_note}" if output_note else ""]
        music_note = gui.add_markdown("  \n".join(x for x in lines if x))
        demo = gui.add_button("Play music transition demo", hint="A track, an abrupt switch of tempo and style, a mute, the music back")

    with gui.add_folder("Dance controls"):
        lo, hi = _range(ranges, "guidance", (0.0, 5.0))
        guidance = gui.add_slider("Guidance ω", min=float(lo), max=float(hi), step=0.1, initial_value=float(controls.guidance))

        def islider(label: str, name: str, default: tuple) -> Any:
            a, b = _range(ranges, name, default)
            return gui.add_slider(label, min=int(a), max=int(b), step=1, initial_value=int(getattr(controls, name)))

        l_ctx = islider("Context l_ctx", "l_ctx", (0, 64))
        l_hist = islider("History l_hist", "l_hist", (0, 32))
        window = islider("Window l", "window", (2, 32))
        steps = islider("Denoising steps", "steps", (1, 16))
        samplers = _choices(ranges, "sampler", ("tg", "cfg"))
        sampler = gui.add_dropdown("Sampler", tuple(SAMPLER_LABELS.get(s, s) for s in samplers),
                                   initial_value=SAMPLER_LABELS.get(controls.sampler, controls.sampler))
        encoders = _choices(ranges, "encoder", ("vqpae", "librosa"))
        encoder = gui.add_dropdown("Music encoder", tuple(ENCODER_LABELS.get(s, s) for s in encoders),
                                   initial_value=ENCODER_LABELS.get(controls.encoder, controls.encoder))
        seed = gui.add_number("Seed", initial_value=int(controls.seed), min=0, step=1)
        reset = gui.add_button("Reset (re-seed)")
        warnings = gui.add_markdown("", visible=False)

    with gui.add_folder("Robot"):
        robot_mode_h = gui.add_dropdown("G1 mode", ("off", "kinematic", "physics"), initial_value=robot_mode,
                                        disabled=not robot_available)
        robot_note_h = gui.add_markdown(robot_note, visible=bool(robot_note))

    with gui.add_folder("Readouts"):
        numbers = gui.add_markdown("")
        x_scale = {"time": False, "auto": True}
        music_plot = gui.add_uplot(
            empty_series(3), series=(
                {"label": "music s"},
                {"label": "energy", "stroke": "#f2782f", "width": 1.5, "scale": "e"},
                {"label": "beat phase", "stroke": "#5b8def", "width": 1, "scale": "p"},
                {"label": "events", "stroke": "#d6336c", "width": 2, "scale": "p"},
            ),
            scales={"x": x_scale, "e": {"auto": True}, "p": {"range": [0.0, 1.05]}},
            axes=({}, {"scale": "e", "size": 40}, {"scale": "p", "side": 1, "grid": {"show": False}, "size": 30}),
            title="Music: energy, beat phase, events", aspect=2.2)
        latency_plot = gui.add_uplot(
            empty_series(3), series=(
                {"label": "music s"},
                {"label": "tick ms", "stroke": "#2f9e44", "width": 1.5, "scale": "ms"},
                {"label": "budget 33.3", "stroke": "#e03131", "width": 1, "dash": [6, 4], "scale": "ms"},
                {"label": "fps", "stroke": "#868e96", "width": 1, "scale": "fps"},
            ),
            scales={"x": x_scale, "ms": {"range": [0.0, 50.0]}, "fps": {"range": [0.0, 40.0]}},
            axes=({}, {"scale": "ms", "size": 40}, {"scale": "fps", "side": 1, "grid": {"show": False}, "size": 30}),
            title="Per-tick latency vs the 33.3 ms budget", aspect=2.2)
        robot_plot = gui.add_uplot(
            empty_series(2), series=(
                {"label": "music s"},
                {"label": "torque sat.", "stroke": "#ae3ec9", "width": 1.5, "scale": "sat"},
                {"label": "harness N", "stroke": "#1c7ed6", "width": 1.5, "scale": "N"},
            ),
            scales={"x": x_scale, "sat": {"range": [0.0, 1.0]}, "N": {"auto": True}},
            axes=({}, {"scale": "sat", "size": 40}, {"scale": "N", "side": 1, "grid": {"show": False}, "size": 40}),
            title="G1: torque saturation, harness force", aspect=2.2)

    with gui.add_folder("Record and export"):
        record = gui.add_button("Record", color="red")
        record_note = gui.add_markdown("Record a take, then download it.")
        download_npz = gui.add_button("Download motion .npz", disabled=True)
        download_bvh = gui.add_button("Download .bvh", disabled=True)
        download_robot = gui.add_button("Download robot 50 Hz .npz", disabled=True)

    with gui.add_folder("Errors", expand_by_default=True):
        errors = gui.add_markdown("No errors.")

    return GuiHandles(status, note_md, track, upload, mic, play, mute, volume, music_note, demo, guidance, l_ctx,
                      l_hist, window, steps, sampler, encoder, seed, reset, warnings, robot_mode_h, robot_note_h,
                      numbers, music_plot, latency_plot, robot_plot, record, record_note, download_npz,
                      download_bvh, download_robot, errors)


def label_to_sampler(label: str) -> str:
    return {v: k for k, v in SAMPLER_LABELS.items()}.get(label, label)


def label_to_encoder(label: str) -> str:
    return {v: k for k, v in ENCODER_LABELS.items()}.get(label, label)
