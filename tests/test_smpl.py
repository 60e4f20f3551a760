"""Loading a user's SMPL model (synthetic stand-ins built here) and posing it through smplx."""
from __future__ import annotations

import os
import pickle
import sys
import types

import numpy as np
import pytest
import scipy.sparse as sp

from core.motion.fk import forward_kinematics
from core.motion.rotations import axis_angle_to_matrix
from core.motion.skeleton import REST_OFFSETS, SMPL24_PARENTS, rest_joints
from core.motion.smpl import SMPLBody, SMPLModelError, restricted_load

PER_JOINT = 6  # vertices per joint cluster


def synthetic_smpl(seed: int = 0) -> dict[str, np.ndarray]:
    """A tiny SMPL-format model: 6 vertices around each of 24 joints (the regressor averages
    each cluster, so the rest joints are known exactly), one-hot skin weights."""
    rng = np.random.default_rng(seed)
    j22 = rest_joints(REST_OFFSETS.astype(np.float64)) + np.array([0.002, -0.23, 0.03])  # SMPL's pelvis is not at 0
    joints = np.concatenate([j22, j22[[20, 21]] + np.array([[0.08, 0, 0], [-0.08, 0, 0]])])
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float) * 0.02
    v = (joints[:, None, :] + dirs[None]).reshape(-1, 3)
    V = v.shape[0]
    jr = np.zeros((24, V))
    w = np.zeros((V, 24))
    for j in range(24):
        jr[j, j * PER_JOINT : (j + 1) * PER_JOINT] = 1.0 / PER_JOINT
        w[j * PER_JOINT : (j + 1) * PER_JOINT, j] = 1.0
    f = np.stack([np.arange(V), (np.arange(V) + 1) % V, (np.arange(V) + 2) % V], 1)
    # Shape directions keep each cluster rigid (only translate it), so joints move with betas.
    sd = np.repeat(rng.normal(0, 0.01, (24, 1, 3, 10)), PER_JOINT, axis=1).reshape(V, 3, 10)
    pd = rng.normal(0, 1e-3, (V, 3, 207))
    kt = np.stack([np.array((2**32 - 1,) + SMPL24_PARENTS[1:], dtype=np.int64), np.arange(24)])
    return {"v_template": v, "f": f.astype(np.uint32), "J_regressor": jr, "weights": w, "shapedirs": sd,
            "posedirs": pd, "kintree_table": kt}


def write_npz(path, model):
    np.savez(path, **model)
    return path


def write_chumpy_pkl(path, model, protocol=2):
    """Write the model as the official release does: chumpy arrays (faked here without chumpy),
    a scipy sparse J_regressor, plain numpy for the rest."""
    chumpy = types.ModuleType("chumpy")
    ch_mod = types.ModuleType("chumpy.ch")

    class Ch:
        def __init__(self, x):
            self.x = np.asarray(x)
            self._cache = {"r": None}

        def __getstate__(self):
            return {"x": self.x, "_dirty_vars": set(), "_itr": None}

    Ch.__module__, Ch.__qualname__, Ch.__name__ = "chumpy.ch", "Ch", "Ch"
    ch_mod.Ch = Ch
    chumpy.ch = ch_mod
    saved = {k: sys.modules.get(k) for k in ("chumpy", "chumpy.ch")}
    sys.modules["chumpy"], sys.modules["chumpy.ch"] = chumpy, ch_mod
    try:
        d = dict(model)
        d["v_template"] = Ch(model["v_template"])
        d["shapedirs"] = Ch(model["shapedirs"])
        d["weights"] = Ch(model["weights"])
        d["J_regressor"] = sp.csc_matrix(model["J_regressor"])
        d["bs_style"] = "lbs"
        with open(path, "wb") as fh:
            pickle.dump(d, fh, protocol=protocol)
    finally:
        for k, m in saved.items():
            if m is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = m
    return path


def random_pose(rng, T=4):
    R = axis_angle_to_matrix(rng.normal(0, 0.4, (T, 22, 3)))
    root = rng.normal(0, 0.5, (T, 3)) + np.array([0, 0.9, 0])
    return R, root


def test_npz_loads_and_offsets_match_template(tmp_path):
    model = synthetic_smpl()
    body = SMPLBody.load(write_npz(tmp_path / "SMPL_NEUTRAL.npz", model))
    np.testing.assert_allclose(body.offsets(), REST_OFFSETS, atol=1e-6)
    assert body.faces.shape == (len(model["v_template"]), 3)
    # A directory of models is searched by gender.
    assert SMPLBody.load(tmp_path, gender="neutral").path.name == "SMPL_NEUTRAL.npz"
    with pytest.raises(SMPLModelError, match="no female SMPL model"):
        SMPLBody.load(tmp_path, gender="female")


def test_smplx_vertices_follow_our_fk(tmp_path, rng):
    """smplx posing (pose blend shapes off) puts each vertex cluster around the joint our FK gives."""
    model = synthetic_smpl()
    model["posedirs"] = np.zeros_like(model["posedirs"])
    body = SMPLBody.load(write_npz(tmp_path / "m.npz", model))
    R, root = random_pose(rng)
    verts = body.vertices(R, root)
    assert verts.shape == (4, len(model["v_template"]), 3)
    centres = verts.reshape(4, 24, PER_JOINT, 3).mean(2)[:, :22]
    joints = forward_kinematics(R, root, body.offsets().astype(np.float64))
    np.testing.assert_allclose(centres, joints, atol=1e-5)
    # Single frame without a time axis.
    assert body.vertices(R[0], root[0]).shape == (len(model["v_template"]), 3)


def test_betas_change_offsets(tmp_path):
    model = synthetic_smpl()
    body = SMPLBody.load(write_npz(tmp_path / "m.npz", model), betas=np.ones(3))
    assert np.abs(body.offsets() - REST_OFFSETS).max() > 1e-3


def test_skinning_export(tmp_path):
    model = synthetic_smpl()
    body = SMPLBody.load(write_npz(tmp_path / "m.npz", model))
    v, f, w, j = body.skinning()
    assert v.shape == (144, 3) and f.shape == (144, 3) and w.shape == (144, 24) and j.shape == (24, 3)
    np.testing.assert_allclose(j[:22], rest_joints(body.offsets()), atol=1e-5)
    v22, _, w22, j22 = body.skinning(num_joints=22)
    assert w22.shape == (144, 22) and j22.shape == (22, 3)
    np.testing.assert_allclose(w22.sum(1), 1.0, atol=1e-6)


def test_chumpy_pickle_loads_without_chumpy(tmp_path, rng):
    model = synthetic_smpl()
    p = write_chumpy_pkl(tmp_path / "basicModel_neutral_lbs_10_207_0_v1.0.0.pkl", model)
    assert "chumpy" not in sys.modules
    body = SMPLBody.load(p)
    assert "chumpy" not in sys.modules and "chumpy.ch" not in sys.modules
    np.testing.assert_allclose(body.data.v_template, model["v_template"])
    np.testing.assert_allclose(body.data.J_regressor, model["J_regressor"])
    np.testing.assert_allclose(body.offsets(), REST_OFFSETS, atol=1e-6)
    assert SMPLBody.load(tmp_path).path == p  # official file name found in a directory
    # And it poses like the npz of the same model.
    R, root = random_pose(rng, 2)
    body_npz = SMPLBody.load(write_npz(tmp_path / "m.npz", model))
    np.testing.assert_allclose(body.vertices(R, root), body_npz.vertices(R, root), atol=1e-5)


def test_protocol0_pickle_too(tmp_path):
    p = write_chumpy_pkl(tmp_path / "m.pkl", synthetic_smpl(), protocol=0)
    np.testing.assert_allclose(SMPLBody.load(p).offsets(), REST_OFFSETS, atol=1e-6)


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_restricted_unpickler_refuses_other_globals(tmp_path):
    p = tmp_path / "evil.pkl"
    p.write_bytes(pickle.dumps({"v_template": _Evil()}))
    with pytest.raises(SMPLModelError, match=r"evil\.pkl: unsafe.*refused to load global '(posix|nt|os)\.system'"):
        restricted_load(p)


def test_truncated_pickle(tmp_path):
    p = write_chumpy_pkl(tmp_path / "m.pkl", synthetic_smpl())
    p.write_bytes(p.read_bytes()[:5000])
    with pytest.raises(SMPLModelError, match=r"m\.pkl: truncated"):
        SMPLBody.load(p)


def test_missing_keys_and_wrong_shapes(tmp_path):
    model = synthetic_smpl()
    bad = dict(model)
    del bad["weights"]
    with pytest.raises(SMPLModelError, match=r"a\.npz: missing key\(s\) \['weights'\]"):
        SMPLBody.load(write_npz(tmp_path / "a.npz", bad))
    bad = dict(model, J_regressor=model["J_regressor"][:23])
    with pytest.raises(SMPLModelError, match=r"b\.npz: 'J_regressor' has shape \(23, 144\), expected \(24, 144\)"):
        SMPLBody.load(write_npz(tmp_path / "b.npz", bad))
    bad = dict(model, posedirs=model["posedirs"][..., :100])
    with pytest.raises(SMPLModelError, match=r"c\.npz: 'posedirs'"):
        SMPLBody.load(write_npz(tmp_path / "c.npz", bad))
    with pytest.raises(SMPLModelError, match="no such"):
        SMPLBody.load(tmp_path / "nope.pkl")
    (tmp_path / "d.npz").write_bytes(b"not a zip")
    with pytest.raises(SMPLModelError, match=r"d\.npz: not a readable"):
        SMPLBody.load(tmp_path / "d.npz")
