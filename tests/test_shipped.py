"""The shipped checkpoint, as a user meets it: it loads, dances to a demo track with its
feet on the floor, and turning the knobs mid-stream never makes the body jump."""
import json
from pathlib import Path

import numpy as np
import pytest

from core.audio.clock import VirtualClock
from core.audio.sources import FileSource
from core.engine import PAPER_STREAM, Engine
from core.eval.streaming import mean_joint_speed

ROOT = Path(__file__).resolve().parents[1]
CKPT = ROOT / "assets" / "checkpoints" / "default"
DEMO = ROOT / "assets" / "demo"


@pytest.fixture(scope="module")
def engine_factory():
    from core.model.bundle import load_bundle

    assert (CKPT / "df_vqpae.safetensors").exists(), "the shipped checkpoint is missing: run `make checkpoint`"
    bundle = load_bundle(CKPT)

    def make(track="house_drop.ogg", **controls):
        e = Engine(bundle, clock=VirtualClock())
        if controls:
            e.set_controls(**controls)
        e.program.set_source(FileSource(DEMO / track))
        return e

    return make


def test_the_bundle_has_both_encoders_and_the_baseline():
    from core.model.bundle import load_bundle

    b = load_bundle(CKPT)
    assert set(b.denoisers) == {"vqpae", "librosa"} and b.ar is not None
    size = sum(p.stat().st_size for p in CKPT.iterdir())
    assert size < 30e6, "the shipped weights stay small"
    for cfg in CKPT.glob("*.json"):
        json.loads(cfg.read_text())


def test_it_dances_on_the_floor(engine_factory):
    e = engine_factory()
    frames = e.run_offline(30 * 8)
    j = np.stack([f.joints for f in frames])[30:]
    speed = mean_joint_speed(j, 30)
    # Clearly dancing, not standing: the corpus's idle standing moves at 0.008 m/s. The shipped
    # model moves at ~0.19 m/s over the drop's first 8 s (the ground truth's house at ~0.27 m/s;
    # the x0 model that shipped before, ~0.05 m/s).
    assert speed.mean() > 0.05, "the body moves to the music"
    assert j[..., 1].min() > -0.05, "nothing sinks into the floor"
    assert np.percentile(j[:, [7, 8, 10, 11], 1].min(1), 90) < 0.12, "a foot is on the floor most of the time"
    assert np.abs(j).max() < 20, "no explosion"


@pytest.mark.parametrize("change", [{"window": 6}, {"window": 14, "steps": 2}, {"guidance": 4.0, "l_ctx": 4},
                                    {"sampler": "cfg"}, {"encoder": "librosa"}, {"seed": 7}])
def test_turning_a_knob_does_not_make_the_body_jump(engine_factory, change):
    # The sampler's knobs, on the paper's stream (beat lock re-times the frames after the
    # sampler; its own knobs are the next test).
    e = engine_factory(**PAPER_STREAM)
    frames = e.run_offline(90)
    calm = np.stack([f.joints for f in frames])
    base = np.linalg.norm(np.diff(calm, axis=0), axis=-1).max()
    e.set_controls(**change)
    frames += e.run_offline(20)
    j = np.stack([f.joints for f in frames[89:]])
    step = np.linalg.norm(np.diff(j, axis=0), axis=-1).max()
    idx = [f.index for f in frames]
    assert idx == list(range(idx[0], idx[0] + len(idx))), "every music frame once, in order"
    assert step < max(1.5 * base, 0.1), f"largest joint step {step:.3f} m after {change} vs {base:.3f} m before"


@pytest.mark.parametrize("change", [{"beat_lock": 0.0}, {"beat_lock": 0.0, "hold": False}, {"beat_lock": 0.5}])
def test_turning_beat_lock_keeps_every_frame_and_no_jump(engine_factory, change):
    # Beat lock makes the dance lumpy on purpose (slow into the beat, fast between), so the
    # yardstick is the same stream's largest step without the change, over the same frames.
    steps = {}
    for name, ch in (("changed", change), ("unchanged", {})):
        e = engine_factory()
        frames = e.run_offline(90)
        e.set_controls(**ch)
        frames += e.run_offline(20)
        idx = [f.index for f in frames]
        assert idx == list(range(idx[0], idx[0] + len(idx))), "every music frame once, in order"
        j = np.stack([f.joints for f in frames])
        steps[name] = (np.linalg.norm(np.diff(j[89:], axis=0), axis=-1).max(),
                       np.linalg.norm(np.diff(j, axis=0), axis=-1).max())
    step, base = steps["changed"][0], steps["unchanged"][1]
    assert step < max(1.5 * base, 0.1), f"largest joint step {step:.3f} m after {change} vs {base:.3f} m without it"


def test_mute_makes_the_body_settle_and_unmute_brings_the_dance_back(engine_factory):
    e = engine_factory("hiphop_swing.ogg")
    frames = e.run_offline(150)
    e.set_controls(muted=True)
    frames += e.run_offline(150)
    e.set_controls(muted=False)
    frames += e.run_offline(90)
    s = mean_joint_speed(np.stack([f.joints for f in frames]), 30)
    dancing, muted, back = s[60:150].mean(), s[240:300].mean(), s[320:].mean()
    # Measured: 0.189 m/s dancing, 0.009 m/s in the last 2 s of the 5 s mute (idle GT 0.008), 0.110 back.
    assert muted < 0.02 and muted < 0.15 * dancing, f"muted {muted:.3f} m/s vs dancing {dancing:.3f}"
    assert back > 2 * muted, "the music is back and so is the dance"
