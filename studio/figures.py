"""One set of figures: the README's figures, each rendered from the one record that holds it.

``docs/figures.json`` holds every figure the README quotes: its value and format, the record
it was measured in, the command that reproduces it and the commit. This module renders text
templates with ``{key}`` fields from it (``render``), so the README's *Results* table
(``RESULTS``) and the controls' words (``studio.controls_text``) say what the record says, and
``tests/test_figures.py`` fails when the README or ``docs/performance.md`` is edited alone.

    python -m studio.figures            # the README's controls and results tables, rendered
    python -m studio.figures --check    # exit 1 and say where the README disagrees with the record
"""
from __future__ import annotations

import json
import string
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "figures.json"


@lru_cache(maxsize=4)
def _load(path: str) -> dict[str, dict[str, Any]]:
    data = json.loads(Path(path).read_text())
    figs = data.get("figures")
    if not isinstance(figs, dict):
        raise ValueError(f"{path}: no 'figures' object")
    for key, f in figs.items():
        for need in ("value", "fmt", "record", "command", "commit"):
            if need not in f:
                raise ValueError(f"{path}: figure {key!r} lacks {need!r}")
    return figs


def figures(path: Path = RECORD) -> dict[str, dict[str, Any]]:
    """The record: key -> {value, fmt, record, command, commit}."""
    return _load(str(path))


def value_text(key: str, path: Path = RECORD) -> str:
    """One figure as the README writes it (its value in its format)."""
    figs = figures(path)
    if key not in figs:
        raise KeyError(f"figure {key!r} is not in {path.name}; add it there with the record it comes from")
    f = figs[key]
    return format(f["value"], f["fmt"])


def render(template: str, path: Path = RECORD) -> str:
    """``template`` with each ``{key}`` replaced by that figure of the record (``value_text``)."""
    keys = [name for _, name, _, _ in string.Formatter().parse(template) if name]
    return template.format(**{k: value_text(k, path) for k in keys})


# The README's Results table: what, the figure (a template on the record), the command.
RESULTS: tuple[tuple[str, str, str], ...] = (
    ("engine tick", "p50 {tick_p50_ms} ms, p99 {tick_p99_ms} ms (frame 33.3 ms)", "`discoforcing bench --seconds 60 --json`"),
    ("with one browser page open", "tick p50 {page_tick_p50_ms} ms, p99 {page_tick_p99_ms} ms, 30 frames/s (previous checkpoint, same network)",
     "`python -m studio.bench 10`"),
    ("latency", "{latency_frames} frames, {latency_ms} ms (window 10 + beat lock {beat_lock_delay_frames})",
     "`discoforcing bench --seconds 60 --json`"),
    ("motion quality, 6 test clips × 20 s", "FID_k {fid_k}, FID_g {fid_g}; the test split's own motion {fid_k_gt} / {fid_g_gt}",
     "`discoforcing eval protocol --data data/corpus --out OUT --max-clips 6 --seconds-cap 20 --json`"),
    ("beat alignment (BAS)", "{bas_lock} against the clip's own beats, {bas_lock_other} against another clip's; the corpus "
     "dancers {bas_corpus} / {bas_corpus_other}", "the same ([beat lock against the paper's stream](docs/experiments/beat-lock.md))"),
    ("mute and the music's return", "eases into standing at ease and is still within 1 s in {rest_stop_1s} of 12 trials "
     "(median {rest_stop_median_s} s), dances again within 1 s in {rest_restart_1s} of 12 ([record](docs/experiments/rest-pose.md))",
     "`python docs/experiments/rest_pose_stop.py`"),
    ("re-align after a tempo switch", "within 2 beats in {switch_relock_all} of 48 trials over two trainings and two seeds "
     "({switch_relock_per_run} of 12 per run; chance 0 of 12); the transition demo: within 2 beats for {demo_relock_seeds} of 6 "
     "seeds ([record](docs/experiments/switch-relock.md))", "the same; `studio.demo.measure_relock`"),
    ("30-minute session, {session_switches} switches", "100 % of frames within body and joint limits", "the report's command (`--minutes 30`)"),
    ("G1", "retargeting {g1_ik_ms} ms a frame, physics {g1_sim_rtf}× real time (the harnessed PD tracker; the page shows "
     "the live figure of the mode you run)", "`discoforcing bench --seconds 60 --json`"),
    ("recorded songs (21 held out, 30 s mid-song, librosa's beats)", "BAS {bas_recorded} against their own beats, "
     "{bas_recorded_other} against another song's; above 135 bpm {bas_recorded_fast} / {bas_recorded_fast_other}",
     "`discoforcing eval recorded --data data/recorded --split test`"),
    ("distance to human dance (G1 Moves)", "FID_k / FID_g: real dance's own split-half floor {human_floor_fid_k} / "
     "{human_floor_fid_g}, synthesized corpus {human_corpus_fid_k} / {human_corpus_fid_g}, shipped model {human_model_fid_k} / "
     "{human_model_fid_g}", "`discoforcing eval human --ref data/g1moves --set ...` ([page](docs/report/human_dance.md))"),
    ("G1 on 28 real dance takes (physics)", "tracking {g1_human_tracking_rad} rad, torque saturation {g1_human_saturation_pct} %, "
     "harness {g1_human_harness_pct} % of body weight (synthesized dance {g1_synth_tracking_rad} rad, {g1_synth_saturation_pct} %, "
     "{g1_synth_harness_pct} %)", "`discoforcing robot human --data data/g1moves --synth data/corpus --out docs/robot`"),
    ("G1 on 28 real dance takes, learned controller (TWIST2), no harness", "{g1_twist2_clean_takes} of 28 takes with no fall "
     "({g1_twist2_falls} falls, each stood up again), joints {g1_twist2_rad} rad, {g1_twist2_path_m} m off the reference path, "
     "{g1_twist2_rtf}× real time on one core ([robot report](docs/robot/README.md))",
     "`discoforcing robot human --data data/g1moves --out docs/robot/twist2 --policy twist2 --policy id`"),
    ("the studio for an hour, one browser, a scripted user", "memory +{soak_rss_mb} MB after the first 10 min; tick p50 "
     "{soak_tick_p50_ms} ms, p99 {soak_tick_p99_ms} ms; no tick over two frames, no music frame skipped, no error "
     "([record](docs/experiments/studio_soak.md))", "`python -m studio.bench --soak 60 --out soak.json`"),
    ("the studio for an hour, {wander_switches} switches, mutes, uploads", "the dancer strays up to {wander_max_m} m from where it "
     "began; each of the {wander_takes} exported takes starts {take_start_cm} cm from the origin, facing +z, its BVH and .npz "
     "agreeing ([record](docs/experiments/takes-and-wander.md))", "`python -m studio.wander --minutes 60 --out wander.json`"),
    ("what you hear against what you see", "the pose arrives {avsync_ms} ms after its sound (medians of two runs; a frame is 33 ms)",
     "`python -m studio.avsync` ([record](docs/experiments/av-sync.md))"),
)


def results_rows(path: Path = RECORD) -> list[str]:
    """The README's Results table rows (markdown), rendered from the record."""
    return [f"| {render(what, path)} | {render(fig, path)} | {cmd} |" for what, fig, cmd in RESULTS]


def readme_disagreements(readme: str, path: Path = RECORD) -> list[str]:
    """Every rendered row (results and controls) the README does not contain, word for word."""
    from studio.controls_text import readme_rows

    lines = set(readme.splitlines())
    return [row for row in results_rows(path) + readme_rows(path) if row not in lines]


def main(argv: list[str] | None = None) -> int:
    from studio.controls_text import readme_rows

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv == ["--check"]:
        bad = readme_disagreements((ROOT / "README.md").read_text())
        for row in bad:
            print(f"README.md lacks: {row}", file=sys.stderr)
        return 1 if bad else 0
    if argv:
        print("usage: python -m studio.figures [--check]", file=sys.stderr)
        return 2
    print("| control | range (default) | what it does | what it trades |\n|---|---|---|---|")
    print("\n".join(readme_rows()))
    print("\n| what | figure | command |\n|---|---|---|")
    print("\n".join(results_rows()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
