"""AIST++ and FineDance importers on tiny fixtures written in the datasets' own formats."""
from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from core.data.importers import (FINEDANCE_DIM, aist_music_id, finedance_val_ids, import_aist,
                                 import_finedance)
from core.motion.io import load_motion
from core.motion.rep272 import decode_272
from core.motion.rotations import axis_angle_to_matrix, matrix_to_6d


def smooth_pose(rng, T, scale=0.3):
    t = np.arange(T)[:, None] / 60.0
    return scale * np.sin(2 * np.pi * rng.uniform(0.2, 1.5, (1, 72)) * t + rng.uniform(0, 6, (1, 72)))


def write_aist(src: Path, rng) -> dict[str, str]:
    (src / "motions").mkdir(parents=True)
    (src / "splits").mkdir()
    (src / "music").mkdir()
    names = {
        "train_a": "gBR_sBM_cAll_d04_mBR0_ch01", "train_b": "gPO_sFM_cAll_d10_mPO1_ch02",
        "val": "gLO_sBM_cAll_d13_mLO2_ch03", "test": "gHO_sFM_cAll_d19_mHO3_ch04",
        "ignored": "gKR_sBM_cAll_d28_mKR0_ch05", "unlisted": "gJS_sBM_cAll_d01_mJS0_ch06",
        "truncated": "gWA_sBM_cAll_d25_mWA0_ch07", "nan": "gMH_sBM_cAll_d22_mMH0_ch08",
        "shape": "gLH_sBM_cAll_d16_mLH0_ch09",
    }
    for i, (kind, n) in enumerate(names.items()):
        N = 61 + i
        poses = smooth_pose(rng, N)
        poses[:, 1] += np.linspace(0, 3, N)  # the root turns
        scaling = np.array([93.0 + i])
        trans = np.stack([np.linspace(0, 1, N), np.full(N, 0.95), np.linspace(0, 0.5, N)], 1) * scaling
        d = {"smpl_poses": poses, "smpl_trans": trans, "smpl_scaling": scaling, "smpl_loss": np.float64(0.1)}
        if kind == "nan":
            d["smpl_poses"][10, 5] = np.nan
        if kind == "shape":
            d["smpl_poses"] = poses[:, :69]
        data = pickle.dumps(d, protocol=2 if i % 2 else pickle.HIGHEST_PROTOCOL)
        if kind == "truncated":
            data = data[: len(data) // 2]
        (src / "motions" / f"{n}.pkl").write_bytes(data)
    (src / "splits" / "crossmodal_train.txt").write_text("\n".join(
        [names[k] for k in ("train_a", "train_b", "truncated", "nan", "shape", "ignored")]) + "\n")
    (src / "splits" / "crossmodal_val.txt").write_text(names["val"] + "\n")
    (src / "splits" / "crossmodal_test.txt").write_text(names["test"] + "\n")
    (src / "splits" / "ignore_list.txt").write_text(names["ignored"] + "\n")
    sf.write(src / "music" / "mBR0.wav", np.zeros(2205, np.float32), 22050)
    sf.write(src / "music" / "mLO2.wav", np.zeros(2205, np.float32), 22050)
    return names


def test_music_id():
    assert aist_music_id("gBR_sBM_cAll_d04_mBR0_ch02") == "mBR0"


def test_import_aist(tmp_path, rng):
    src, out = tmp_path / "aist", tmp_path / "corpus"
    names = write_aist(src, rng)
    rep = import_aist(src, out)
    assert rep["clips"] == 4 and rep["splits"] == {"train": 2, "val": 1, "test": 1}
    failed = {f["name"]: f["error"] for f in rep["failed"]}
    assert set(failed) == {names["truncated"], names["nan"], names["shape"]}
    assert "truncated" in failed[names["truncated"]] and names["truncated"] + ".pkl" in failed[names["truncated"]]
    assert "NaN" in failed[names["nan"]] and "smpl_poses" in failed[names["nan"]]
    assert "(61" in failed[names["shape"]] or "expected (N, 72)" in failed[names["shape"]]
    assert rep["skipped"]["ignored"] == [names["ignored"]] and rep["skipped"]["unlisted"] == [names["unlisted"]]

    index = json.loads((out / "index.json").read_text())
    assert index["version"] == 1 and index["fps"] == 30 and index["source"] == "aist"
    clips = {c["id"]: c for c in index["clips"]}
    a = clips[names["train_a"]]
    assert a["split"] == "train" and a["style"] == "break" and a["music_id"] == "mBR0"
    assert (out / a["audio"]).resolve() == (src / "music" / "mBR0.wav").resolve()
    assert clips[names["train_b"]]["audio"] is None and names["train_b"] in rep["missing_audio"]

    m = load_motion(out / a["motion"])
    assert m.fps == 30 and len(m) == 31  # 61 frames at 60 fps, every other one
    assert ((out / a["motion"]).parent / m.audio).resolve() == (src / "music" / "mBR0.wav").resolve()
    # Canonical: pelvis starts over the origin, lowest foot joint on the floor.
    np.testing.assert_allclose(m.joints[0, 0, [0, 2]], 0.0, atol=1e-5)
    assert abs(m.joints[:, [7, 8, 10, 11], 1].min()) < 1e-5
    # Metres = smpl_trans / smpl_scaling: the pelvis travels the fixture's path, sqrt(1 + 0.25) m.
    travel = np.linalg.norm(m.root[-1, [0, 2]] - m.root[0, [0, 2]])
    assert travel == pytest.approx(np.sqrt(1.25), abs=1e-4)
    # The features decode back to the stored joints.
    dec = decode_272(m.features, m.offsets)
    assert np.abs(dec["joints"] - m.joints).max() < 1e-4


def test_aist_missing_split_file(tmp_path, rng):
    src = tmp_path / "aist"
    write_aist(src, rng)
    (src / "splits" / "crossmodal_val.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"crossmodal_val\.txt not found \(looked in .*splits and "):
        import_aist(src, tmp_path / "out")
    with pytest.raises(FileNotFoundError, match="motions"):
        import_aist(tmp_path / "nowhere", tmp_path / "out")


def write_finedance(src: Path, rng) -> None:
    (src / "motion").mkdir(parents=True)
    (src / "music_wav").mkdir()
    ids = [f"{i:03d}" for i in range(1, 13)] + ["063", "116", "130"]
    for cid in ids:
        T = 20
        aa = rng.normal(0, 0.4, (T, 52, 3))
        six = matrix_to_6d(axis_angle_to_matrix(aa)).reshape(T, -1)
        trans = np.stack([np.linspace(0, 1, T), np.full(T, 0.9), np.zeros(T)], 1)
        np.save(src / "motion" / f"{cid}.npy", np.concatenate([trans, six], 1).astype(np.float32))
        sf.write(src / "music_wav" / f"{cid}.wav", np.zeros(1000, np.float32), 22050)
    bad = np.load(src / "motion" / "005.npy")
    np.save(src / "motion" / "005.npy", bad[:, :200])
    bad = np.load(src / "motion" / "006.npy")
    bad[3, 40] = np.nan
    np.save(src / "motion" / "006.npy", bad)
    (src / "motion" / "007.npy").write_bytes((src / "motion" / "008.npy").read_bytes()[:300])


def test_import_finedance(tmp_path, rng):
    src, out = tmp_path / "fd", tmp_path / "corpus"
    write_finedance(src, rng)
    rep = import_finedance(src, out)
    failed = {f["name"]: f["error"] for f in rep["failed"]}
    assert set(failed) == {"005", "006", "007"}
    assert "005.npy: has shape (20, 200), expected (T, 315)" in failed["005"]
    assert "NaN" in failed["006"] and "007.npy: not a readable" in failed["007"]
    assert rep["skipped"]["ignored"] == ["116", "130"]
    assert rep["val_ids"] == ["010"] and rep["splits"] == {"train": 7, "val": 1, "test": 2}  # 012 is a test song too

    index = json.loads((out / "index.json").read_text())
    clips = {c["id"]: c for c in index["clips"]}
    assert clips["063"]["split"] == "test" and clips["010"]["split"] == "val"
    assert (out / clips["001"]["audio"]).resolve() == (src / "music_wav" / "001.wav").resolve()
    m = load_motion(out / clips["001"]["motion"])
    assert len(m) == 20 and m.fps == 30
    # Body joint rotations are the file's 6D decoded as rows (canonicalizing changes the root only).
    raw = np.load(src / "motion" / "001.npy").astype(np.float64)
    six = raw[:, 3:].reshape(20, 52, 6)[:, 1:22]
    np.testing.assert_allclose(matrix_to_6d(m.rotations[:, 1:].astype(np.float64)), six, atol=1e-5)
    assert np.abs(decode_272(m.features)["joints"] - m.joints).max() < 1e-4


def test_finedance_val_rule():
    ids = [f"{i:03d}" for i in range(200)]
    v = finedance_val_ids(ids)
    assert v == ids[9::20] and len(v) == 10
    assert finedance_val_ids(["001"]) == []
