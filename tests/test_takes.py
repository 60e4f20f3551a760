"""A recorded take as a user downloads it: it starts at the origin facing +z however far the
studio's dancer wandered (the world offset kept in ``meta``), its BVH says the same as its
.npz, and its ``meta`` records the checkpoint, seed, controls, G1 mode and music events."""
import json

import numpy as np
import pytest
from _util import free_port, wait_for

from core.motion.at_ease import at_ease
from core.motion.bvh import read_bvh
from core.motion.fk import forward_kinematics
from core.motion.io import load_motion
from core.motion.skeleton import REST_OFFSETS
from core.timebase import FPS
from studio.playback import Frame
from studio.recorder import Recorder, at_origin, bvh_bytes, motion_npz_bytes


def _yaw(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])


def drifting_frames(n: int, start: int = 0):
    """A dancer that has wandered for an hour: it walks a wide spiral out to ~29 m from where it
    began, turning as it goes, breathing and swinging an arm (frame ``start`` onward)."""
    for i in range(start, start + n):
        t = i / FPS
        p = at_ease(REST_OFFSETS, t, heading=_yaw(0.05 * i), xz=np.array([-2.6 + 0.0002 * i * np.sin(0.001 * i),
                                                                          0.00019 * i]))
        rot = p["rotations"].copy()
        rot[16] = rot[16] @ _yaw(20.0 * np.sin(2 * np.pi * t))  # a swinging arm
        joints = forward_kinematics(rot, p["root"], REST_OFFSETS)
        yield Frame(index=i, music_time_s=t, joints=joints.astype(np.float32), rotations=rot.astype(np.float32),
                    root=p["root"].astype(np.float32), offsets=REST_OFFSETS, features=np.zeros(272, np.float32),
                    energy=0.1, beat_phase=0.0, tempo_bpm=120.0, tick_ms=1.0, timings={}, events=())


def npz(tmp_path, motion):
    p = tmp_path / "take.npz"
    p.write_bytes(motion_npz_bytes(motion))
    return load_motion(p)


def test_a_take_after_a_long_drift_starts_at_the_origin_facing_z_and_its_bvh_agrees(tmp_path):
    hour = 60 * 60 * FPS
    rec = Recorder()
    first = next(drifting_frames(1, hour))
    assert np.linalg.norm(first.root[[0, 2]]) > 20.0, "the studio's dancer is far from where it began"
    rec.start({"seed": 0})
    for f in drifting_frames(3 * FPS, hour):
        rec.add(f)
    rec.stop()
    m = npz(tmp_path, rec.motion())
    assert np.linalg.norm(m.root[0, [0, 2]]) < 0.01, f"the take starts at {m.root[0]}"
    facing = m.rotations[0, 0] @ np.array([0.0, 0.0, 1.0])
    assert np.degrees(np.arctan2(facing[0], facing[2])) == pytest.approx(0.0, abs=0.5), "facing +z"
    assert abs(m.root[0, 1] - first.root[1]) < 1e-5, "its height kept"
    np.testing.assert_allclose(forward_kinematics(m.rotations, m.root, m.offsets), m.joints, atol=2e-5)
    # the world offset is kept, and undoes the move exactly
    w = m.meta["world_start"]
    assert np.allclose(w["root_xz_m"], first.root[[0, 2]], atol=1e-4)
    back = m.joints @ _yaw(w["heading_deg"]).T + np.array([w["root_xz_m"][0], 0.0, w["root_xz_m"][1]])
    orig = np.stack([f.joints for f in drifting_frames(3 * FPS, hour)])
    np.testing.assert_allclose(back, orig, atol=1e-3)
    # the BVH is the same take: same start, same joints
    p = tmp_path / "take.bvh"
    p.write_bytes(bvh_bytes(m))
    b = read_bvh(p)
    assert np.linalg.norm(b.root[0, [0, 2]]) < 0.01
    np.testing.assert_allclose(b.joints, m.joints, atol=1e-3)


def test_at_origin_refuses_an_empty_take():
    with pytest.raises(ValueError, match="empty take"):
        at_origin(np.zeros((0, 22, 3, 3)), np.zeros((0, 3)), np.zeros((0, 22, 3)))


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    from studio.app import Studio, StudioConfig

    s = Studio(StudioConfig(port=free_port(), sound=False, folder=tmp_path_factory.mktemp("studio")))
    yield s
    s.close()


def test_a_studio_take_records_checkpoint_seed_controls_g1_mode_and_music_events(studio, tmp_path):
    assert wait_for(lambda: studio.source.tau > 30, timeout=60)
    studio.set_control("seed", 5)
    studio.recorder.start(studio._take_meta())
    assert wait_for(lambda: len(studio.recorder) > 15, timeout=30)
    studio.set_muted(True)
    # the shown frames trail the sound by the latency: record until both events are danced
    assert wait_for(lambda: len(studio.recorder) > 15 + 45 + studio.source.latency_frames, timeout=30)
    studio.set_muted(False)
    assert wait_for(lambda: len(studio.recorder) > 15 + 75 + 2 * studio.source.latency_frames, timeout=30)
    studio.recorder.stop()
    m = npz(tmp_path, studio.recorder.motion())
    meta = json.loads(json.dumps(m.meta))
    ck = meta["checkpoint"]
    assert ck["dir"].endswith("checkpoints/default") and len(ck["sha256_16"]) == 16 and ck["weights"] == "df_vqpae.safetensors"
    assert meta["seed"] == 5 and meta["controls"]["seed"] == 5 and meta["controls"]["guidance"] == studio.source.controls.guidance
    assert meta["g1_mode"] in ("kinematic", "physics", "off")
    kinds = [(e["kind"], e["t_s"] > 0) for e in meta["music_events"]]
    assert kinds[0] == ("switch", False), "the track playing when the take began"
    assert ("mute", True) in kinds and ("unmute", True) in kinds, meta["music_events"]
    mute = next(e for e in meta["music_events"] if e["kind"] == "mute")
    assert 0.3 < mute["t_s"] < len(m) / FPS, "timed from the take's first frame"
    assert np.linalg.norm(m.root[0, [0, 2]]) < 0.01
