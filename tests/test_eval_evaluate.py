"""evaluate_dirs and ``discoforcing eval`` on small synthetic folders, including bad input."""
import json

import numpy as np
import pytest

from core.eval.evaluate import evaluate_dirs
from core.motion.io import Motion, save_motion
from core.motion.skeleton import REST_OFFSETS, rest_joints

KEYS = {"fid_k", "fid_g", "div_k", "div_g", "div_k_gt", "div_g_gt", "bas", "fsr", "pfc",
        "n_pred_clips", "n_gt_clips", "n_pred_frames", "n_gt_frames", "dropped_columns", "warnings",
        "fid_k_in_place", "hit_depth", "hit_depth_gt", "beat_speed_profile", "beat_speed_profile_gt",
        "stop_depth", "stop_on_beat", "stop_offset_sd", "stop_depth_gt", "stop_on_beat_gt", "stop_offset_sd_gt",
        "bas_chance", "bas_gain"}


def dance_joints(T, seed, J=22):
    """A standing body that bobs and sways with a beat every ~15 frames (toes near the floor)."""
    rng = np.random.default_rng(seed)
    base = rest_joints(REST_OFFSETS)
    base[:, 1] -= base[:, 1].min()
    t = np.arange(T)[:, None]
    j = np.repeat(base[None], T, axis=0)
    period = 15 + rng.integers(-2, 3)
    j[:, :, 1] += 0.03 * (1 - np.cos(2 * np.pi * t / period))
    arms = [16, 18, 20, 17, 19, 21]
    j[:, arms, 0] += 0.1 * np.sin(2 * np.pi * t / period + rng.uniform(0, 6, size=len(arms)))
    j[:, :, 2] += 0.05 * np.sin(2 * np.pi * t / (4 * period) + rng.uniform(0, 6))
    if J == 24:
        j = np.concatenate([j, j[:, 20:22] + [0.08, 0, 0]], axis=1)
    return j


def write_npy(folder, name, joints):
    folder.mkdir(parents=True, exist_ok=True)
    np.save(folder / f"{name}.npy", joints.astype(np.float32))


def write_npz(folder, name, T, seed, beats=None):
    T = int(T)
    rng = np.random.default_rng(seed)
    rot = np.repeat(np.eye(3)[None, None], T, axis=0).repeat(22, axis=1)
    t = np.arange(T)
    root = np.stack([0.05 * np.sin(t / 9 + rng.uniform(0, 6)), 0.93 + 0.03 * np.cos(2 * np.pi * t / 15), 0.01 * t], axis=1)
    m = Motion(rotations=rot, root=root, offsets=REST_OFFSETS, beats=beats)
    save_motion(folder / f"{name}.npz", m)


@pytest.fixture
def dirs(tmp_path):
    pred, gt, music = tmp_path / "pred", tmp_path / "gt", tmp_path / "music"
    for i, T in enumerate((90, 100, 90)):
        write_npy(pred, f"p{i}", dance_joints(T, i))
    gt.mkdir()
    for i in range(4):
        write_npz(gt, f"g{i}", 96, 10 + i, beats=np.arange(0, 96, 15))
    music.mkdir()
    for i in range(3):
        np.save(music / f"p{i}.npy", np.arange(3, 90, 15))
    return pred, gt, music


def test_evaluate_dirs_reports_every_key_without_nan(dirs):
    pred, gt, music = dirs
    r = evaluate_dirs(pred, gt, music_dir=music)
    assert set(r) == KEYS
    for k in ("fid_k", "fid_g", "div_k", "div_g", "div_k_gt", "div_g_gt", "bas", "fsr", "pfc"):
        assert isinstance(r[k], float) and np.isfinite(r[k]), k
    assert 0.0 <= r["bas"] <= 1.0 and 0.0 <= r["fsr"] <= 1.0
    assert (r["n_pred_clips"], r["n_gt_clips"], r["n_pred_frames"], r["n_gt_frames"]) == (3, 4, 280, 384)
    assert any("different lengths" in w and "pred" in w for w in r["warnings"])
    json.dumps(r)  # JSON-ready
    lodge = evaluate_dirs(pred, gt, music_dir=music, protocol="lodge")
    assert set(lodge) == KEYS and lodge["fid_k"] != r["fid_k"]


def test_beats_come_from_the_npz_without_music_dir(tmp_path):
    pred, gt = tmp_path / "pred", tmp_path / "gt"
    for d in (pred, gt):
        d.mkdir()
        for i in range(2):
            write_npz(d, f"c{i}", 90, i, beats=np.arange(0, 90, 15))
    r = evaluate_dirs(pred, gt)
    assert r["bas"] is not None and 0 < r["bas"] <= 1
    assert r["fid_k"] == pytest.approx(0.0, abs=1e-3)  # identical sets


def test_bas_gain_is_over_another_clips_beats(tmp_path):
    """Two bodies that slow to a stop on their own beats, half a beat apart: each hits its own music and
    misses the other's, so the chance level is low and the gain large."""
    pred, gt = tmp_path / "pred", tmp_path / "gt"
    pred.mkdir()
    gt.mkdir()
    T, t = 240, np.arange(240)
    for i, s in enumerate((0, 15)):
        ph = (t - s) / 30  # walks forward, its speed 1 - cos(2 pi ph): zero on each of its beats only
        root = np.stack([0.1 * (ph - np.sin(2 * np.pi * ph) / (2 * np.pi)), 0.93 + 0.0 * t, 0.0 * t], axis=1)
        m = Motion(rotations=np.repeat(np.eye(3)[None, None], T, axis=0).repeat(22, axis=1), root=root,
                   offsets=REST_OFFSETS, beats=np.arange(s, T, 30))
        save_motion(pred / f"c{i}.npz", m)
        save_motion(gt / f"c{i}.npz", m)
    r = evaluate_dirs(pred, gt)
    assert r["bas"] > 0.8 and r["bas_chance"] < 0.3
    assert r["bas_gain"] == pytest.approx(r["bas"] - r["bas_chance"])


def test_wrong_npy_shape_is_a_clear_error(dirs, tmp_path):
    pred, gt, music = dirs
    np.save(pred / "bad.npy", np.zeros((50, 23, 3)))
    with pytest.raises(ValueError, match=r"bad\.npy.*\(T, 22\|24, 3\).*\(50, 23, 3\)"):
        evaluate_dirs(pred, gt, music_dir=music)


def test_missing_and_empty_folders(tmp_path, dirs):
    pred, gt, _ = dirs
    with pytest.raises(FileNotFoundError, match="does not exist"):
        evaluate_dirs(tmp_path / "nope", gt)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no .npz or .npy"):
        evaluate_dirs(tmp_path / "empty", gt)


def test_one_pred_clip_gives_null_fid_and_diversity_with_a_warning(tmp_path, dirs):
    _, gt, music = dirs
    one = tmp_path / "one"
    write_npy(one, "p0", dance_joints(90, 0))
    r = evaluate_dirs(one, gt, music_dir=music)
    assert r["fid_k"] is None and r["div_k"] is None and r["div_g"] is None
    assert r["div_k_gt"] is not None
    assert any("at least two pred clips" in w for w in r["warnings"])
    assert any("FID needs at least two" in w for w in r["warnings"])


def test_clip_without_motion_beats_is_left_out_of_bas(dirs):
    pred, gt, music = dirs
    frozen = np.repeat(dance_joints(90, 0)[:1], 90, axis=0)
    write_npy(pred, "p3", frozen)
    np.save(music / "p3.npy", np.arange(3, 90, 15))
    r = evaluate_dirs(pred, gt, music_dir=music)
    assert r["bas"] is not None
    assert any("p3.npy" in w and "no motion beats" in w for w in r["warnings"])
    assert any("p3.npy" in w and "never accelerates" in w for w in r["warnings"])


def test_no_beats_at_all_gives_null_bas(dirs):
    pred, gt, _ = dirs
    r = evaluate_dirs(pred, gt)  # .npy clips carry no beats and no music folder
    assert r["bas"] is None and any("bas is null" in w for w in r["warnings"])


def test_mixed_joint_counts_use_the_first_22(tmp_path, dirs):
    pred, gt, music = dirs
    write_npy(pred, "p3", dance_joints(90, 3, J=24))
    r = evaluate_dirs(pred, gt, music_dir=music)
    assert any("first 22" in w for w in r["warnings"])


def test_audio_in_music_dir_is_beat_tracked(tmp_path, dirs):
    import soundfile as sf

    pred, gt, _ = dirs
    music = tmp_path / "audio"
    music.mkdir()
    sr = 22050
    y = np.zeros(sr * 4, np.float32)
    for k in range(8):  # a click every 0.5 s = every 15 frames
        i = int(k * 0.5 * sr)
        y[i:i + 200] = 0.9 * np.hanning(200)
    for i in range(3):
        sf.write(music / f"p{i}.wav", y, sr)
    from core.eval.evaluate import music_beats_from_audio

    beats = music_beats_from_audio(music / "p0.wav")
    assert len(beats) >= 5 and set(np.diff(beats)) <= {14, 15, 16}
    r = evaluate_dirs(pred, gt, music_dir=music)
    assert r["bas"] is not None


def test_cli_eval_json(dirs, capsys):
    from discoforcing.cli import main

    pred, gt, music = dirs
    assert main(["eval", "--pred", str(pred), "--gt", str(gt), "--music", str(music), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert set(r) == KEYS
    assert main(["eval", "run", "--pred", str(pred), "--gt", str(gt), "--music", str(music), "--protocol", "lodge", "--json"]) == 0
    assert set(json.loads(capsys.readouterr().out)) == KEYS


def test_cli_eval_errors(dirs, capsys, tmp_path):
    from discoforcing.cli import main

    pred, gt, _ = dirs
    assert main(["eval", "--pred", str(pred)]) == 2
    assert "--gt" in capsys.readouterr().err
    assert main(["eval", "--pred", str(tmp_path / "nope"), "--gt", str(gt)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["eval", "report"]) == 2
    assert "--data" in capsys.readouterr().err


def test_a_geometric_test_no_gt_clip_triggers_is_left_out_of_fid(tmp_path):
    # GT clips stand still (every manual "fast"/"move" test is 0 in every GT clip); pred clips
    # dance. The reference divides those columns by 1e-10; the default leaves them out.
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    rng = np.random.default_rng(0)
    for i in range(3):
        still = np.repeat(dance_joints(2, i)[:1], 120, axis=0) + 1e-5 * rng.standard_normal((120, 22, 3))
        write_npy(gt, f"g{i}", still)
        write_npy(pred, f"p{i}", dance_joints(120, 10 + i))
    drop = evaluate_dirs(pred, gt)
    keep = evaluate_dirs(pred, gt, flat_columns="keep")
    assert drop["dropped_columns"].get("geometric")
    assert keep["fid_g"] > 1e6 * drop["fid_g"] and np.isfinite(drop["fid_g"])
    with pytest.raises(ValueError, match="flat_columns"):
        evaluate_dirs(pred, gt, flat_columns="ignore")


def test_fid_k_in_place_takes_out_root_travel(tmp_path):
    # the same dances, once on the spot and once sliding 1 m: the reference's kinetic features
    # weigh absolute position (bracket quirk), so FID_k explodes; in place it does not
    pred, slide, gt = tmp_path / "pred", tmp_path / "slide", tmp_path / "gt"
    for i in range(4):
        j = dance_joints(120, i)
        write_npy(gt, f"g{i}", dance_joints(120, 10 + i))
        write_npy(pred, f"p{i}", j)
        moved = j.copy()
        moved[..., 0] += np.linspace(0.0, 1.0, 120)[:, None]
        write_npy(slide, f"p{i}", moved)
    still, sliding = evaluate_dirs(pred, gt), evaluate_dirs(slide, gt)
    assert sliding["fid_k"] > 10 * still["fid_k"]
    assert abs(sliding["fid_k_in_place"] - still["fid_k_in_place"]) < 1e-4 * max(1.0, still["fid_k_in_place"])  # float32 files
    # a clip that does not travel scores the same in place (its root stays at frame 0's x, z)
    from core.eval.evaluate import in_place
    j = dance_joints(50, 0)
    assert np.allclose(in_place(j)[:, 0, [0, 2]], j[:1, 0, [0, 2]])
