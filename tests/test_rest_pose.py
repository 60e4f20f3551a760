"""Coming to rest looks like a person standing at ease, never SMPL's T-pose: the at-ease pose
itself, beat lock's hold easing into it from wherever the dance was, and the shipped model
after a mute and at the stream's first frames."""
from pathlib import Path

import numpy as np
import pytest

from core.motion.at_ease import at_ease, breath, heading_of
from core.motion.beat_lock import BeatLock, BeatLockParams
from core.motion.fk import forward_kinematics
from core.motion.skeleton import JOINT_INDEX as J, REST_OFFSETS, rest_offsets
from core.timebase import FPS

ROOT = Path(__file__).resolve().parents[1]
CKPT = ROOT / "assets" / "checkpoints" / "default"


def assert_at_ease(joints: np.ndarray, what: str) -> None:
    """Wrists well below the shoulders (arms down, not out), both feet on the floor at one height
    and the pelvis between them (the weight on both feet)."""
    for side in ("left", "right"):
        drop = joints[J[f"{side}_shoulder"], 1] - joints[J[f"{side}_wrist"], 1]
        assert drop > 0.35, f"{what}: the {side} wrist is {drop:.2f} m below its shoulder (a T-pose is 0)"
    ankles = joints[[J["left_ankle"], J["right_ankle"]]]
    assert abs(ankles[0, 1] - ankles[1, 1]) < 0.01, f"{what}: one foot is lifted ({ankles[:, 1]})"
    toes = joints[[J["left_foot"], J["right_foot"]], 1]
    assert toes.max() < 0.03, f"{what}: a foot is off the floor ({toes})"
    # the pelvis over the middle of the line between the ankles: the weight shared
    a, b, p = ankles[0, [0, 2]], ankles[1, [0, 2]], joints[0, [0, 2]]
    u = float(np.dot(p - a, b - a) / np.dot(b - a, b - a))
    assert 0.35 < u < 0.65, f"{what}: the pelvis sits {u:.2f} of the way from the left ankle to the right"


@pytest.mark.parametrize("offsets", [REST_OFFSETS, rest_offsets(1.55), rest_offsets(1.95)])
def test_at_ease_is_arms_down_on_both_feet(offsets):
    p = at_ease(offsets)
    assert np.allclose(forward_kinematics(p["rotations"], p["root"], offsets), p["joints"])
    assert_at_ease(p["joints"], "at ease")
    assert abs(p["joints"][:, 1].min()) < 1e-6  # the lowest foot joint on the floor


def test_at_ease_breathes_slowly_and_keeps_its_place_and_heading():
    off = REST_OFFSETS
    steps = [np.abs(at_ease(off, (i + 1) / FPS)["joints"] - at_ease(off, i / FPS)["joints"]).max() for i in range(4 * FPS)]
    assert 1e-5 < max(steps) < 1e-3, "a breath moves the body by under a millimetre a frame"
    span = max(np.abs(at_ease(off, t)["joints"] - at_ease(off, 0.0)["joints"]).max() for t in np.linspace(0, 4, 41))
    assert 0.003 < span < 0.03, "the breath is seen (millimetres) but small"
    assert breath(0.0) == 0.0 and abs(breath(2.0) - 1.0) < 1e-12
    turn = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # facing +x
    p = at_ease(off, heading=turn, xz=np.array([2.0, -1.0]))
    assert np.allclose(p["root"][[0, 2]], [2.0, -1.0]) and np.allclose(heading_of(p["rotations"][0]), turn)
    assert_at_ease(p["joints"], "turned")


def _arms_out(i: int) -> dict:
    """A pose with the arms straight out (the T-pose's arms), one foot lifted, turning and
    travelling: the worst place for a dance to stop."""
    rot = np.tile(np.eye(3), (22, 1, 1))
    yaw = 0.02 * i
    c, s = np.cos(yaw), np.sin(yaw)
    rot[0] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    a = 0.6  # the left hip and knee lift the left foot
    rot[J["left_hip"]] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    rot[J["left_knee"]] = [[1, 0, 0], [0, np.cos(-2 * a), -np.sin(-2 * a)], [0, np.sin(-2 * a), np.cos(-2 * a)]]
    root = np.array([0.01 * i, 0.88, 0.005 * i])
    j = forward_kinematics(rot, root, REST_OFFSETS)
    return {"rotations": rot.astype(np.float32), "root": root.astype(np.float32), "joints": j.astype(np.float32),
            "offsets": REST_OFFSETS.astype(np.float32), "features": np.zeros(272, np.float32),
            "joints_decoded": j.astype(np.float32), "latent": np.zeros(4, np.float32)}


def test_the_hold_eases_from_the_dance_into_standing_at_ease_where_it_stopped():
    params = BeatLockParams(depth=0.0, hold=True)
    bl = BeatLock(params)
    out = {}
    for i in range(200):
        shown = i - params.delay
        r = bl.push(_arms_out(i), i, 0.0, 60 <= shown < 150, 15.0)
        if r is not None:
            out[r[0]] = r[1]
    last_dance = out[59]["joints"]
    assert last_dance[J["left_wrist"], 1] - last_dance[J["left_shoulder"], 1] > -0.05  # arms out
    # an ease, not a snap: no joint jumps more than 8 cm in a frame on the way down
    steps = [np.linalg.norm(out[f + 1]["joints"] - out[f]["joints"], axis=-1).max() for f in range(59, 80)]
    assert max(steps) < 0.08, steps
    for f in (60 + params.ease_in + 1, 100, 149):
        assert_at_ease(out[f]["joints"], f"frame {f}")
        assert np.allclose(forward_kinematics(out[f]["rotations"], out[f]["root"], REST_OFFSETS), out[f]["joints"], atol=1e-5)
    # on the spot where the dance stopped, facing its way
    assert np.linalg.norm(out[100]["root"][[0, 2]] - out[59]["root"][[0, 2]]) < 0.05
    assert np.allclose(heading_of(out[100]["rotations"][0]), heading_of(out[59]["rotations"][0]), atol=0.05)
    # and dancing again once the music is back
    assert np.abs(out[170]["joints"] - out[169]["joints"]).max() > 1e-3


@pytest.fixture(scope="module")
def bundle():
    from core.model.bundle import load_bundle

    assert (CKPT / "df_vqpae.safetensors").exists(), "the shipped checkpoint is missing: run `make checkpoint`"
    return load_bundle(CKPT)


def test_the_shipped_model_stands_at_ease_after_a_mute_and_at_its_first_frame(bundle):
    from core.audio.clock import VirtualClock
    from core.audio.sources import FileSource
    from core.engine import Engine

    e = Engine(bundle, clock=VirtualClock())
    e.program.set_source(FileSource(ROOT / "assets" / "demo" / "house_drop.ogg"))
    frames = e.run_offline(5 * FPS)
    first = frames[0].joints
    for side in ("left", "right"):  # the stream starts at ease: no T-pose on the first page
        assert first[J[f"{side}_shoulder"], 1] - first[J[f"{side}_wrist"], 1] > 0.3
    e.set_controls(muted=True)
    frames = e.run_offline(2 * FPS)
    assert_at_ease(frames[-1].joints, "2 s after a mute")
    speed = np.linalg.norm(np.diff(np.stack([f.joints for f in frames[-FPS:]]), axis=0), axis=-1).mean() * FPS
    assert speed < 0.01, f"at rest, breathing only: mean joint speed {speed:.4f} m/s"
