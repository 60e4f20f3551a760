"""The panel: ``build_gui`` adds every control and readout to ``server.gui`` (shared by all
browsers, so a new browser sees the current state) and returns them in one dataclass.

Every control carries a hint (the paper's symbol and plain words: what it does, what it
trades). The order follows what a person does first: music, mute, record and export, then
the dance controls, the view, the numbers and errors; the plots are folded away."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from studio.controls_text import hints as control_hints

SAMPLER_LABELS = {"tg": "TG (temporal guidance)", "cfg": "CFG (classifier-free guidance)"}
ENCODER_LABELS = {"vqpae": "VQ-PAE (learned, beat-aware)", "librosa": "librosa (hand-made features)"}
VIEW_LABELS = {"recentre": "Keep both on their marks", "follow": "Camera follows the dancers"}
PLOT_SECONDS = 10.0
PLOT_POINTS = 150

HINTS = {
    "track": "The music the dancer hears. A switch takes effect at once; the dance follows within the engine latency.",
    "upload": "Dance to your own song: WAV, FLAC, OGG or MP3, up to 200 MB. It joins the track list and plays at once.",
    "mic": "Dance to what the microphone hears instead of a track (nothing is played back, so there is no echo).",
    "play": "Stops the music clock: the music and the dance hold where they are until you press Play.",
    "volume": "How loud the music plays here. The model always hears the track at its own level.",
    "demo": "A 23 s script: a track, an abrupt switch to another tempo and style mid-phrase, 3 s of silence, the music back.",
    "reset": "Draws fresh noise from the seed now: the dance takes a new course, the body goes on from where it is.",
    "view": "Keep both on their marks: each body is drawn around a slowly following copy of its own position, so "
            "travel shows as a drift that returns. Camera follows: the bodies travel the floor and the camera "
            "glides after them.",
    "recentre": "Puts the camera back where it started, looking at both bodies.",
    "robot_mode": "The simulated Unitree G1: off; kinematic (the retargeted joint angles, no physics); physics "
                  "(a MuJoCo simulation driven by the tracker chosen below, costs more CPU).",
    "robot_tracker": "Who moves the G1 in physics: the learned whole-body controller (TWIST2, 1 kHz physics, no "
                     "harness: it falls if it cannot keep its balance, and gets up again), or the inverse-dynamics + PD "
                     "tracker held up by a pelvis harness (the comparison; the plot shows the harness force).",
    "record": "Records what is shown from now until you press Stop; then the three downloads below are enabled.",
    "download_npz": "The recorded take as a motion .npz (joints, rotations, root, the settings that made it).",
    "download_bvh": "The recorded take as BVH, for animation tools (Blender and others).",
    "download_robot": "The G1's joint trajectory for the take at 50 Hz (.npz with qpos, joint names).",
}
# The dance controls and Mute: the README's words, figures from docs/figures.json (one place)
HINTS.update(control_hints())


@dataclass(frozen=True)
class GuiHandles:
    status: Any
    notes: Any
    music_folder: Any
    track: Any
    upload: Any
    mic: Any
    play: Any
    mute: Any
    volume: Any
    music_note: Any
    demo: Any
    record: Any
    record_note: Any
    download_npz: Any
    download_bvh: Any
    download_robot: Any
    numbers: Any
    errors: Any
    guidance: Any
    beat_lock: Any
    hold: Any
    l_ctx: Any
    l_hist: Any
    window: Any
    steps: Any
    sampler: Any
    encoder: Any
    seed: Any
    reset: Any
    warnings: Any
    view: Any
    recentre: Any
    robot_mode: Any
    robot_note: Any
    music_plot: Any
    latency_plot: Any
    robot_plot: Any
    robot_tracker: Any = None  # physics tracker dropdown (studio.robot_link.TRACKERS labels)


def md_text(s: Any) -> str:
    """``s`` as literal text inside markdown: every markup character is escaped (so a message
    such as ``<uploaded bytes>`` or ``**x**`` shows as written, never as markup)."""
    return re.sub(r"([\\`*_{}\[\]()<>#+\-.!|~&])", r"\\\1", str(s))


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


def add_upload(gui: Any, order: float | None = None) -> Any:
    """The upload button (also used to replace it: see ``replace_upload``)."""
    return gui.add_upload_button("Upload your music", icon="upload", mime_type="audio/*", color="indigo",
                                 hint=HINTS["upload"], order=order)


def replace_upload(server: Any, handles: "GuiHandles", on_upload: Any) -> bool:
    """A fresh upload button in the old one's place; False (nothing done) while someone uploads.

    For after a browser left: if it was uploading, every page (and every page that connects
    later: viser replays its progress messages) would keep the button disabled, waiting for the
    rest of that file; a new button has no upload pending."""
    if getattr(server.gui, "_current_file_upload_states", None):
        return False  # someone is uploading now: replace it once they are done
    old = handles.upload
    with handles.music_folder:
        new = add_upload(server.gui, order=old.order)
    new.on_upload(on_upload)
    old.remove()
    object.__setattr__(handles, "upload", new)
    return True


def build_gui(server: Any, controls: Any, ranges: dict, track_labels: tuple[str, ...], *, mic_reason: str,
              output_note: str, notes: list[str], robot_available: bool, robot_note: str, robot_mode: str) -> GuiHandles:
    gui = server.gui
    gui.configure_theme(control_width="large", dark_mode=False, show_logo=False, brand_color=(242, 120, 48))
    status = gui.add_markdown("**DiscoForcing Studio** · starting…")
    note_md = gui.add_markdown("\n".join(f"> {n}" for n in notes) if notes else "", visible=bool(notes))

    with gui.add_folder("Music") as music_folder:
        track = gui.add_dropdown("Track", track_labels, initial_value=track_labels[0], hint=HINTS["track"])
        upload = add_upload(gui)
        mic = gui.add_checkbox("Live microphone", False, disabled=bool(mic_reason),
                               hint=f"Not available here: {mic_reason}." if mic_reason else HINTS["mic"])
        play = gui.add_button("Pause", icon="player-pause", color="gray", hint=HINTS["play"])
        mute = gui.add_checkbox("Mute", controls.muted, hint=HINTS["mute"])
        volume = gui.add_slider("Volume", min=0.0, max=1.0, step=0.05, initial_value=0.8, hint=HINTS["volume"])
        lines = [f"Microphone: {md_text(mic_reason)}." if mic_reason else "",
                 f"Sound: {md_text(output_note)}" if output_note else ""]
        music_note = gui.add_markdown("  \n".join(x for x in lines if x))
        demo = gui.add_button("Play music transition demo", color="gray", hint=HINTS["demo"])

    with gui.add_folder("Record and export"):
        record = gui.add_button("Record", color="red", icon="player-record", hint=HINTS["record"])
        record_note = gui.add_markdown("Record a take, then download it.")
        download_npz = gui.add_button("Download motion .npz", disabled=True, icon="download", hint=HINTS["download_npz"])
        download_bvh = gui.add_button("Download .bvh", disabled=True, icon="download", hint=HINTS["download_bvh"])
        download_robot = gui.add_button("Download robot 50 Hz .npz", disabled=True, icon="download",
                                        hint=HINTS["download_robot"])

    with gui.add_folder("Readouts"):
        numbers = gui.add_markdown("")
    with gui.add_folder("Errors"):
        errors = gui.add_markdown("No errors.")

    with gui.add_folder("Dance controls"):
        lo, hi = _range(ranges, "guidance", (0.0, 5.0))
        guidance = gui.add_slider("Guidance ω", min=float(lo), max=float(hi), step=0.1,
                                  initial_value=float(controls.guidance), hint=HINTS["guidance"])

        lo, hi = _range(ranges, "beat_lock", (0.0, 0.95))
        beat_lock = gui.add_slider("Beat lock", min=float(lo), max=float(hi), step=0.05,
                                   initial_value=float(getattr(controls, "beat_lock", 0.0)), hint=HINTS["beat_lock"])
        hold = gui.add_checkbox("Stand still in silence", bool(getattr(controls, "hold", False)), hint=HINTS["hold"])

        def islider(label: str, name: str, default: tuple) -> Any:
            a, b = _range(ranges, name, default)
            return gui.add_slider(label, min=int(a), max=int(b), step=1, initial_value=int(getattr(controls, name)),
                                  hint=HINTS[name])

        l_ctx = islider("Context l_ctx", "l_ctx", (0, 64))
        l_hist = islider("History l_hist", "l_hist", (0, 32))
        window = islider("Window l", "window", (2, 32))
        steps = islider("Denoising steps", "steps", (1, 16))
        samplers = _choices(ranges, "sampler", ("tg", "cfg"))
        sampler = gui.add_dropdown("Sampler", tuple(SAMPLER_LABELS.get(s, s) for s in samplers),
                                   initial_value=SAMPLER_LABELS.get(controls.sampler, controls.sampler),
                                   hint=HINTS["sampler"])
        encoders = _choices(ranges, "encoder", ("vqpae", "librosa"))
        encoder = gui.add_dropdown("Music encoder", tuple(ENCODER_LABELS.get(s, s) for s in encoders),
                                   initial_value=ENCODER_LABELS.get(controls.encoder, controls.encoder),
                                   hint=HINTS["encoder"])
        seed = gui.add_number("Seed", initial_value=int(controls.seed), min=0, step=1, hint=HINTS["seed"])
        reset = gui.add_button("Reset (re-seed)", color="gray", hint=HINTS["reset"])
        warnings = gui.add_markdown("", visible=False)

    with gui.add_folder("View"):
        view = gui.add_dropdown("Dancers", tuple(VIEW_LABELS.values()), initial_value=VIEW_LABELS["recentre"],
                                hint=HINTS["view"])
        recentre = gui.add_button("Re-centre the camera", icon="focus-centered", color="gray", hint=HINTS["recentre"])

    with gui.add_folder("Robot"):
        robot_mode_h = gui.add_dropdown("G1 mode", ("off", "kinematic", "physics"), initial_value=robot_mode,
                                        disabled=not robot_available, hint=HINTS["robot_mode"])
        from studio.robot_link import DEFAULT_TRACKER, TRACKERS

        robot_tracker_h = gui.add_dropdown("G1 physics tracker", tuple(TRACKERS.values()),
                                           initial_value=TRACKERS[DEFAULT_TRACKER], disabled=not robot_available,
                                           hint=HINTS["robot_tracker"])
        robot_note_h = gui.add_markdown(md_text(robot_note), visible=bool(robot_note))

    with gui.add_folder("Plots", expand_by_default=False):
        x_scale = {"time": False, "auto": True}
        legend = {"show": True, "live": False}  # names only: no per-point values ("--" off the cursor)
        music_plot = gui.add_uplot(
            empty_series(3), series=(
                {"label": "music time (s)"},
                {"label": "loudness (dB below full scale)", "stroke": "#f2782f", "width": 1.5, "scale": "e"},
                {"label": "beat phase (0–1)", "stroke": "#5b8def", "width": 1, "scale": "p"},
                {"label": "track switch / mute", "stroke": "#d6336c", "width": 2, "scale": "p"},
            ),
            scales={"x": x_scale, "e": {"range": [-60.0, 0.0]}, "p": {"range": [0.0, 1.05]}},
            axes=({}, {"scale": "e", "size": 40}, {"scale": "p", "side": 1, "grid": {"show": False}, "size": 30}),
            legend=legend, title="Music the model hears: loudness, beat phase, events", aspect=2.2)
        latency_plot = gui.add_uplot(
            empty_series(3), series=(
                {"label": "music time (s)"},
                {"label": "engine tick (ms)", "stroke": "#2f9e44", "width": 1.5, "scale": "ms"},
                {"label": "frame budget 33.3 ms", "stroke": "#e03131", "width": 1, "dash": [6, 4], "scale": "ms"},
                {"label": "frames shown per second", "stroke": "#868e96", "width": 1, "scale": "fps"},
            ),
            scales={"x": x_scale, "ms": {"range": [0.0, 50.0]}, "fps": {"range": [0.0, 40.0]}},
            axes=({}, {"scale": "ms", "size": 40}, {"scale": "fps", "side": 1, "grid": {"show": False}, "size": 30}),
            legend=legend, title="Time per engine tick vs the 33.3 ms frame", aspect=2.2)
        robot_plot = gui.add_uplot(
            empty_series(2), series=(
                {"label": "music time (s)"},
                {"label": "joints at their torque limit (share)", "stroke": "#ae3ec9", "width": 1.5, "scale": "sat"},
                {"label": "harness force (N)", "stroke": "#1c7ed6", "width": 1.5, "scale": "N"},
            ),
            scales={"x": x_scale, "sat": {"range": [0.0, 1.0]}, "N": {"auto": True}},
            axes=({}, {"scale": "sat", "size": 40}, {"scale": "N", "side": 1, "grid": {"show": False}, "size": 40}),
            legend=legend, title="G1 physics: torque limits, harness force", aspect=2.2)

    return GuiHandles(status, note_md, music_folder, track, upload, mic, play, mute, volume, music_note, demo,
                      record, record_note, download_npz, download_bvh, download_robot, numbers, errors,
                      guidance, beat_lock, hold, l_ctx, l_hist, window, steps, sampler, encoder, seed, reset, warnings, view,
                      recentre, robot_mode_h, robot_note_h, music_plot, latency_plot, robot_plot,
                      robot_tracker=robot_tracker_h)


def label_to_sampler(label: str) -> str:
    return {v: k for k, v in SAMPLER_LABELS.items()}.get(label, label)


def label_to_encoder(label: str) -> str:
    return {v: k for k, v in ENCODER_LABELS.items()}.get(label, label)


def label_to_view(label: str) -> str:
    return {v: k for k, v in VIEW_LABELS.items()}.get(label, label)
