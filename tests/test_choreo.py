"""The choreographer and move library: beats in the motion, stillness, feet, floor, bad input."""
import numpy as np
import pytest

from core.data import moves as mv
from core.data.choreo import Annotations, choreograph, random_dancer
from core.data.music_import import choreograph_file
from core.data.quality import bas, foot_metrics, stillness
from core.data.synth import FPS, SR, spec_from_plan, synthesize_track


@pytest.fixture(scope="module")
def clip():
    spec = spec_from_plan(21, 20.0, [("house", 124, 5, "drop"), ("silence", 3.0), ("house", 124, 4, "verse")])
    tr = synthesize_track(spec)
    ch = choreograph(Annotations.from_track(tr), random_dancer(3), seed=1)
    return tr, ch


def test_move_library_rests_on_beats():
    assert len(mv.MOVES) >= 20
    for name, m in mv.MOVES.items():
        for k in (1.0, 2.0, 3.0):
            ph = np.array([k - 1e-3, k, k + 1e-3])
            c = m(ph, (2.0, 1.3), 4 if 4 in m.meters else 3)
            for arr in (c.eul, c.pelvis, c.feet, c.yaw):
                d = np.abs(np.diff(arr, axis=0)).max()
                assert d < 1e-4, (name, k, d)  # no motion across a beat instant


def test_mirror_swaps_sides():
    c = mv.MOVES["pump"](np.linspace(0, 2, 20), 2.0, 4)
    m = c.mirrored()
    assert np.allclose(m.eul[:, mv.R_SHOULDER, 0], c.eul[:, mv.L_SHOULDER, 0])
    assert np.allclose(m.eul[:, mv.R_SHOULDER, 2], -c.eul[:, mv.L_SHOULDER, 2])


def test_bas_of_generated_clip(clip):
    tr, ch = clip
    assert bas(ch.motion.joints, tr.beats) >= 0.4


def test_still_during_silence(clip):
    tr, ch = clip
    r = stillness(ch.motion.joints, tr.silence)
    assert len(r) == 1 and r[0] < 0.1


def test_planted_feet_do_not_slide_and_body_above_floor(clip):
    _, ch = clip
    fm = foot_metrics(ch.motion.joints, ch.contact)
    assert fm["planted_slide_max_m"] < 1e-4
    assert fm["min_height"] > -1e-3
    J = ch.motion.joints
    for fi, toe in enumerate((10, 11)):
        planted = ch.contact[:, fi] > 0
        assert np.abs(J[planted, toe, 1]).max() < 2e-3  # planted feet are on the floor
    assert fm["speed_max"] < 12.0


def test_choreography_is_deterministic(clip):
    tr, ch = clip
    again = choreograph(Annotations.from_track(tr), random_dancer(3), seed=1)
    assert np.array_equal(again.motion.rotations, ch.motion.rotations)
    other = choreograph(Annotations.from_track(tr), random_dancer(4), seed=1)
    assert not np.allclose(other.motion.joints, ch.motion.joints)


def test_real_track_path_and_bad_input(tmp_path):
    import soundfile as sf

    good = tmp_path / "good.wav"
    tr = synthesize_track(spec_from_plan(8, 12.0, [("hiphop", 94, 5, "drop")]))
    sf.write(good, tr.audio, SR)
    rep = choreograph_file(good, tmp_path / "good.npz")
    assert rep["status"] == "ok" and (tmp_path / "good.npz").exists()
    assert abs(rep["bpm"] - 94) < 8

    (tmp_path / "broken.wav").write_bytes(b"RIFF\x00\x00not really a wave file")
    sf.write(tmp_path / "silent.wav", np.zeros(SR * 5, np.float32), SR)
    sf.write(tmp_path / "short.wav", tr.audio[: SR // 2], SR)
    for name in ("broken", "silent", "short"):
        rep = choreograph_file(tmp_path / f"{name}.wav", tmp_path / f"{name}.npz")
        assert rep["status"] == "skipped" and rep["reason"], name
        assert not (tmp_path / f"{name}.npz").exists()
    rep = choreograph_file(tmp_path / "missing.wav", tmp_path / "missing.npz")
    assert rep["status"] == "skipped"
