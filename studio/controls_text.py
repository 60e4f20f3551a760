"""Each control's words, in one place: the page's hint and the README's row say the same.

For every control a person meets: its label, its range and default as the README gives them,
what it does and what it trades. Figures in the words are ``{key}`` fields of the one record
(``docs/figures.json``, rendered by ``studio.figures.render``), so a hint never promises what the
measured figures do not show. ``studio.gui`` takes its hints from ``hint(name)``;
``tests/test_figures.py`` checks the README's controls table against ``readme_rows()``.
The unit of the stream is the 30 Hz frame everywhere (a token of the model is one frame).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from studio.figures import RECORD, render


@dataclass(frozen=True)
class ControlText:
    label: str  # as the page and the README name it
    range: str  # "lo–hi (default)", as the README gives it
    does: str
    trades: str


CONTROLS: dict[str, ControlText] = {
    "guidance": ControlText(
        "Guidance ω", "0–6 (1)",
        "How hard each step leans from the history-only prediction towards the one that hears the music "
        "(temporal guidance): v = v_hist + ω (v_cond − v_hist)",
        "0 ignores the music; higher ω (1.5–2) lands more moves on the beat (BAS {bas_paper_stream} → "
        "{bas_guidance_2} at ω 2) but re-aligns after a tempo switch less often ({guidance_relock_1} → "
        "{guidance_relock_2} of 6 trials)"),
    "l_ctx": ControlText(
        "Context l_ctx", "0–24 (8)",
        "Frames of recent history the music-hearing prediction keeps clean, just before the window",
        "More: the dance continues what it just did, steadier but slower to follow a new track; fewer: it answers "
        "a change in the music sooner and ties less to what it just did"),
    "l_hist": ControlText(
        "History l_hist", "1–24 (8)",
        "Frames over which the history older than the clean context fades into noise in the guided branch "
        "(the trapezoid schedule)",
        "More: the past fades slowly, so the distant history weighs more and the dance keeps its course; fewer: "
        "the past beyond the context is soon noise, so the dance does not lock into a stale move, at some cost "
        "in continuity"),
    "window": ControlText(
        "Window l", "2–20 (10)",
        "Frames denoised together; each frame gets l denoising steps before it is shown",
        "**Sets the latency: l frames, l/30 s** (10 → 333 ms; beat lock adds {beat_lock_delay_frames} frames: "
        "{latency_ms} ms). Shorter reacts sooner and looks rougher (l 5: FID_k {fid_k_window_5}); longer is "
        "smoother and later (l 20: 667 ms). Compute hardly changes"),
    "steps": ControlText(
        "Denoising steps", "1–4 (1)",
        "Solver sub-steps per frame in each tick",
        "Each is one more network pass per tick (about {steps_nfe_ms} ms here); more did not make the dance "
        "measurably better: 2 and 3 score BAS {bas_steps_2} / {bas_steps_3} against {bas_paper_stream} at 1, "
        "within the spread of two trainings"),
    "sampler": ControlText(
        "Sampler", "TG / CFG (TG)",
        "TG (temporal guidance, the paper's) guides against a history re-noised by the trapezoid schedule; CFG "
        "guides only against dropping the music",
        "CFG is a baseline: FID_k {fid_k_cfg} against {fid_k_tg}, slightly cheaper"),
    "encoder": ControlText(
        "Music encoder", "VQ-PAE / librosa (VQ-PAE)",
        "Which music features the model hears; each has its own trained denoiser",
        "librosa is the classic baseline: lower BAS ({bas_librosa} against {bas_paper_stream})"),
    "seed": ControlText(
        "Seed", "0–2³¹−1 (0)",
        "The noise the sampler draws",
        "Same seed, music and controls give the same dance. *Reset (re-seed)* draws new noise; the body goes on "
        "from where it is"),
    "robot_mode": ControlText(
        "G1 mode", "off / kinematic / physics (kinematic)",
        "kinematic: the G1 takes the retargeted pose (mink IK); physics: MuJoCo, the G1 driven by the learned "
        "TWIST2 controller on its own feet (no harness; it can fall, and stands up again), or by the harnessed "
        "tracker chosen under *G1 physics tracker*",
        "physics shows what a real robot could do (falls, tracking error, torque saturation) for about {g1_ik_ms} ms "
        "of IK a frame and a simulation at {g1_twist2_rtf}× real time on one core (the learned controller; the "
        "harnessed tracker {g1_sim_rtf}×; the page shows the live figure); off saves both"),
    "beat_lock": ControlText(
        "Beat lock", "0–0.95 (0.9)",
        "A causal beat tracker times the generated dance: it slows into each beat and speeds up between (every "
        "other beat above 150 bpm)",
        "Hits the beat (BAS {bas_paper_stream} → {bas_lock} on synthesized music, {bas_recorded_paper} → "
        "{bas_recorded} on recorded songs) for {beat_lock_delay_frames} frames ({beat_lock_delay_ms} ms) more "
        "latency; 0 is the paper's stream"),
    "hold": ControlText(
        "Stand still in silence", "on / off (on)",
        "When the music goes quiet the body eases over {rest_ease_s} s into standing at ease (arms down, weight "
        "on both feet, breathing) where it is, and dances again when the music returns",
        "Off, stopping is left to the model (within 1 s of a mute in {hold_off_stop_1s} of 12 trials, against "
        "{rest_stop_1s} of 12 on)"),
    "mute": ControlText(
        "Mute", "on / off",
        "The model and you both hear silence; the track runs on underneath",
        "The body is at rest within 1 s in {rest_stop_1s} of 12 trials (median {rest_stop_median_s} s)"),
    "track": ControlText(
        "Track", "demo tracks and uploads",
        "Switches the music at once, as a DJ would",
        "The beat tracker is told that a new song began and reads its tempo from 1 s of it; the dance re-aligns "
        "within 2 beats in {switch_relock_per_run} of 12 scripted switches"),
    "upload": ControlText(
        "Upload your music", "WAV, FLAC, OGG, MP3, ≤ 200 MB",
        "Adds your file to the track list and plays it",
        "A file that is not audio is refused with a message; a clipped one plays, with a note"),
    "mic": ControlText(
        "Live microphone", "on / off",
        "Dances to the default input device",
        "Disabled, with the reason, where there is no input device"),
}

# The controls whose page hint is these words (the rest keep hints of their own in studio.gui).
HINTED = ("guidance", "l_ctx", "l_hist", "window", "steps", "sampler", "encoder", "seed", "beat_lock", "hold", "mute")


def _plain(md: str) -> str:
    return md.replace("**", "").replace("*", "")


def hint(name: str, path: Path = RECORD) -> str:
    """The page's hint for control ``name``: the README's words, as plain text."""
    c = CONTROLS[name]
    return _plain(f"{c.label}: {render(c.does, path)}. {render(c.trades, path)}.")


def hints(path: Path = RECORD) -> dict[str, str]:
    """Every hint ``studio.gui`` takes from here."""
    return {name: hint(name, path) for name in HINTED}


def readme_rows(path: Path = RECORD) -> list[str]:
    """The README's controls table rows (markdown), in the README's order."""
    return [f"| {c.label} | {c.range} | {render(c.does, path)} | {render(c.trades, path)} |" for c in CONTROLS.values()]
