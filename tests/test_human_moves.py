"""The motion-graph choreographer (core/data/human_moves.py): units cut on motion beats, the walk,
the joins, rest on silence, and a corpus whose moves come only from the train takes.

Real dance is never in the repository: the "takes" here are the procedural choreographer's dance
to synthesized music, written as a real-dance folder (index.json with train / test halves and the
per-frame contact the G1 Moves importer writes)."""
import json

import numpy as np
import pytest

from core.data.choreo import Annotations, Dancer, choreograph, random_dancer
from core.data.corpus import synth_corpus, write_clip
from core.data.human_moves import MIRROR, MoveLibrary, choreograph_human, make_take, motion_beats
from core.data.quality import bas, foot_metrics, joint_speed
from core.data.synth import random_spec, spec_from_plan, synthesize_track
from core.motion.fk import forward_kinematics
from core.motion.io import Motion, load_motion
from core.motion.skeleton import REST_OFFSETS, standing_height

TAKES = {"T_Train_A": ("train", 104), "T_Train_B": ("train", 118), "T_Test_A": ("test", 96), "T_Test_B": ("test", 126)}


@pytest.fixture(scope="module")
def moves(tmp_path_factory):
    d = tmp_path_factory.mktemp("real")
    clips = []
    for i, (name, (split, bpm)) in enumerate(TAKES.items()):
        style = "house" if i % 2 == 0 else "hiphop"
        tr = synthesize_track(spec_from_plan(400 + i, 10.0, [(style, bpm, 5, "drop")]))
        body = Dancer(height=standing_height(REST_OFFSETS), seed=50 + i)  # one body for all takes, as an import has
        ch = choreograph(Annotations.from_track(tr), body, seed=i)
        m = Motion(rotations=ch.motion.rotations, root=ch.motion.root, offsets=REST_OFFSETS,
                   meta={"sequence": name, "split": split})
        write_clip(d / "motion" / f"{name}.npz", m, {"contact": ch.contact.astype(np.int8)})
        clips.append({"id": name, "motion": f"motion/{name}.npz", "audio": None, "split": split,
                      "seconds": len(m) / 30})
    (d / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "clips": clips}))
    return d


@pytest.fixture(scope="module")
def lib(moves):
    return MoveLibrary.load(moves, "train")


@pytest.fixture(scope="module")
def song():
    spec = spec_from_plan(77, 24.0, [("house", 112, 6, "verse"), ("silence", 3.0), ("house", 112, 5, "drop")])
    return synthesize_track(spec)


def test_library_reads_only_the_train_takes_and_their_mirrors(lib):
    assert lib.take_names == ["T_Train_A", "T_Train_B"]
    assert sorted(t.mirrored for t in lib.takes) == [False, False, True, True]
    assert all(u.beats in (1, 2) and u.frames > 0 for u in lib.units)
    q = np.array([u.energy_q for u in lib.units])
    assert 0 < q.min() < 0.1 and 0.9 < q.max() < 1


def test_units_start_and_end_on_motion_beats(lib):
    tk = lib.takes[0]
    beats = set(tk.beats.tolist())
    for u in lib.units:
        if u.take == 0:
            assert u.start in beats and u.end in beats
    assert np.all(np.diff(tk.beats) >= 8)


def test_a_still_take_has_no_motion_beats():
    T = 90
    R = np.tile(np.eye(3), (T, 22, 1, 1))
    root = np.tile([0.0, 0.9, 0.0], (T, 1))
    still = make_take("still", R, root, REST_OFFSETS.astype(np.float64), None)
    assert len(still.beats) == 0 and len(motion_beats(np.ones(T))) == 0
    with pytest.raises(ValueError, match="no motion beats"):
        MoveLibrary.from_takes([still], "still")


def test_mirror_reflects_the_body():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation
    R = Rotation.from_rotvec(rng.normal(0, 0.3, (40 * 22, 3))).as_matrix().reshape(40, 22, 3, 3)
    root = np.c_[np.linspace(0, 0.5, 40), np.full(40, 0.9), np.linspace(0, 0.2, 40)]
    a = make_take("x", R, root, REST_OFFSETS.astype(np.float64), None)
    b = make_take("x", R, root, REST_OFFSETS.astype(np.float64), None, mirrored=True)
    # the mirrored take's root-relative joints are the original's reflected in x, sides swapped
    assert np.allclose(b.pose, a.pose[:, MIRROR] * np.array([-1, 1, 1]), atol=1e-6)
    assert np.allclose(b.yaw - b.yaw[0], -(a.yaw - a.yaw[0]), atol=1e-6)


def test_dance_hits_the_music_beats_and_rests_in_silence(lib, song):
    ann = Annotations.from_track(song)
    ch = choreograph_human(ann, lib, random_dancer(3), seed=1)
    j = ch.motion.joints
    assert len(j) == song.frames and np.isfinite(j).all()
    # the units' motion beats land on the music's beats: BAS well above the same dance against shifted beats
    own = bas(j, song.beats)
    off = np.mean([bas(j, song.beats + s) for s in (5, 7, 9)])
    assert own > off + 0.1, (own, off)
    # the body comes to rest within a third of a second of the silence and stays standing
    s0, s1 = song.silence[0]
    v = joint_speed(j)
    dancing = v[int(song.beats[2]):s0 - 5].mean()
    assert v[s0 + 12:s1 - 2].mean() < 0.15 * dancing
    rest = j[s0 + 15]
    assert rest[20, 1] < rest[16, 1] and rest[21, 1] < rest[17, 1]  # wrists below shoulders
    assert abs(rest[7, 1] - rest[8, 1]) < 0.05  # both feet down
    assert ch.dance_weight[s0 + 15] < 0.05 and ch.dance_weight[int(song.beats[4])] > 0.95


def test_feet_on_the_floor_and_planted_feet_held(lib, song):
    ch = choreograph_human(Annotations.from_track(song), lib, 5, seed=2)
    fm = foot_metrics(ch.motion.joints, ch.contact)
    assert abs(fm["min_height"]) < 1e-4  # the lowest foot joint of the clip on y = 0
    assert fm["penetration_share"] == 0.0
    assert fm["planted_slide_max_m"] < 0.05
    unlocked = choreograph_human(Annotations.from_track(song), lib, 5, seed=2, foot_lock=False)
    fu = foot_metrics(unlocked.motion.joints, unlocked.contact)
    assert fm["planted_slide_max_m"] <= fu["planted_slide_max_m"] + 1e-9


def test_same_inputs_same_frames_and_seeds_differ(lib, song):
    ann = Annotations.from_track(song)
    a = choreograph_human(ann, lib, 4, seed=3).motion
    b = choreograph_human(ann, lib, 4, seed=3).motion
    c = choreograph_human(ann, lib, 4, seed=4).motion
    assert np.array_equal(a.rotations, b.rotations) and np.array_equal(a.root, b.root)
    assert not np.array_equal(a.rotations, c.rotations)
    assert a.meta["generator"] == "core.data.human_moves" and a.meta["units"]


def test_bad_moves_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such corpus directory"):
        MoveLibrary.load(tmp_path / "nowhere")
    (tmp_path / "index.json").write_text(json.dumps({"version": 1, "clips": []}))
    with pytest.raises(ValueError, match="no clips in split"):
        MoveLibrary.load(tmp_path)


def test_corpus_from_human_moves_never_holds_a_test_take(moves, tmp_path):
    rep = synth_corpus(tmp_path / "c", minutes=0.5, seed=3, moves=moves)
    index = json.loads((tmp_path / "c" / "index.json").read_text())
    gen = index["generator"]
    assert gen["choreographer"] == "human_moves" and gen["move_takes"] == ["T_Train_A", "T_Train_B"]
    used = set()
    for c in index["clips"]:
        m = load_motion(tmp_path / "c" / c["motion"])
        assert m.meta["generator"] == "core.data.human_moves"
        used |= {u["take"] for u in m.meta["units"]}
    assert used and used <= {"T_Train_A", "T_Train_B"}
    assert rep["clips"] == len(index["clips"])
