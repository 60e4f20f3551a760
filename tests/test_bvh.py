"""BVH export for animation tools, and re-import of our own files."""
from __future__ import annotations

import numpy as np
import pytest

from core.motion.bvh import BVHError, read_bvh, write_bvh
from core.motion.io import Motion
from core.motion.rotations import axis_angle_to_matrix
from core.motion.skeleton import JOINT_NAMES, REST_OFFSETS


def dance(T=90, seed=0) -> Motion:
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None, None] / 30.0
    amp = rng.uniform(0.2, 1.4, (1, 22, 3))
    aa = amp * np.sin(2 * np.pi * rng.uniform(0.3, 2.0, (1, 22, 3)) * t + rng.uniform(0, 6.3, (1, 22, 3)))
    aa[:, 0] = 0
    aa[:, 0, 1] = np.linspace(0, 4 * np.pi, T)  # spinning root, past +-180 degrees
    aa[:45, 18] = [0, 0, np.pi / 2]  # an exact gimbal-lock angle for part of the clip
    root = np.stack([np.linspace(0, 2, T), 0.9 + 0.1 * np.sin(np.arange(T) / 5), np.linspace(0, -1, T)], 1)
    return Motion(axis_angle_to_matrix(aa), root, REST_OFFSETS, meta={"seed": seed})


def test_round_trip_metres(tmp_path):
    m = dance()
    p = write_bvh(tmp_path / "d.bvh", m)
    back = read_bvh(p)
    assert len(back) == len(m) and back.fps == 30
    np.testing.assert_allclose(back.offsets, m.offsets, atol=1e-6)
    err = np.abs(back.joints - m.joints).max()
    assert err < 1e-3, err
    np.testing.assert_allclose(back.rotations, m.rotations, atol=1e-4)


def test_round_trip_centimetres(tmp_path):
    m = dance(30, seed=1)
    p = write_bvh(tmp_path / "cm.bvh", m, scale=100.0)
    assert np.abs(read_bvh(p).joints - m.joints).max() < 1e-3  # units guessed
    assert np.abs(read_bvh(p, scale=100.0).joints - m.joints).max() < 1e-3


def test_file_layout(tmp_path):
    text = write_bvh(tmp_path / "d.bvh", dance(5)).read_text()
    lines = [ln.strip() for ln in text.splitlines()]
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT pelvis"
    assert lines.count("CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation") == 1
    assert lines.count("CHANNELS 3 Zrotation Yrotation Xrotation") == 21
    assert all(f"JOINT {n}" in lines for n in JOINT_NAMES[1:])
    assert lines.count("End Site") == 5
    assert "Frames: 5" in lines and "Frame Time: 0.03333333" in lines
    i = lines.index("MOTION")
    assert all(len(ln.split()) == 6 + 21 * 3 for ln in lines[i + 3 :] if ln)
    # Braces balance.
    assert text.count("{") == text.count("}")


def test_bad_files(tmp_path):
    with pytest.raises(BVHError, match="no such file"):
        read_bvh(tmp_path / "none.bvh")
    p = write_bvh(tmp_path / "d.bvh", dance(5))
    text = p.read_text()
    (tmp_path / "short.bvh").write_text(text[: len(text) - 200])
    with pytest.raises(BVHError, match=r"short\.bvh: .*expected 5 frames"):
        read_bvh(tmp_path / "short.bvh")
    (tmp_path / "names.bvh").write_text(text.replace("left_elbow", "LeftForeArm"))
    with pytest.raises(BVHError, match=r"names\.bvh: joints \['left_elbow'\] not found"):
        read_bvh(tmp_path / "names.bvh")
    (tmp_path / "junk.bvh").write_text("hello")
    with pytest.raises(BVHError, match="HIERARCHY"):
        read_bvh(tmp_path / "junk.bvh")
