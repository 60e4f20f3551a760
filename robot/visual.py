"""What a viewer needs to draw the G1: decimated visual meshes per body, and body poses in
our y-up world.

Draw each mesh (vertices given in its BODY frame) at its body's pose::

    meshes = g1_visual_meshes()                      # once
    pos, wxyz = body_poses_yup(data)                  # per frame, from a MuJoCo MjData
    # or: pos, wxyz = G1Poser().poses_yup(qpos)       # per frame, from a qpos (36,)
    for body_id, name, V, F, rgba in meshes:
        handle[name].position, handle[name].wxyz = pos[body_id], wxyz[body_id]

Positions are metres in our world (y up, floor y = 0); quaternions are (w, x, y, z) and rotate
body-frame vertices into that world. ``all_vertices_yup`` poses everything at once (for a
single-mesh or screenshot path).
"""
from __future__ import annotations

import functools

import mujoco
import numpy as np

from robot.frames import zup_to_yup, zup_to_yup_frame_quat
from robot.model import load_model

VISUAL_GROUP = 2


@functools.lru_cache(maxsize=1)
def _meshes() -> tuple[tuple[int, str, np.ndarray, np.ndarray, np.ndarray], ...]:
    m = load_model()
    out = []
    for g in range(m.ngeom):
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or m.geom_group[g] != VISUAL_GROUP:
            continue
        mid = m.geom_dataid[g]
        va, vn = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, m.geom_quat[g])
        V = m.mesh_vert[va:va + vn].astype(np.float64) @ R.reshape(3, 3).T + m.geom_pos[g]
        F = m.mesh_face[fa:fa + fn].astype(np.int32)
        rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
        V.setflags(write=False)
        F.setflags(write=False)
        out.append((int(m.geom_bodyid[g]), m.mesh(mid).name, V.astype(np.float32), F, np.asarray(rgba, dtype=np.float32)))
    return tuple(out)


def g1_visual_meshes() -> list[tuple[int, str, np.ndarray, np.ndarray, np.ndarray]]:
    """``[(body_id, name, vertices (V,3) float32 in the body frame, faces (F,3) int32,
    rgba (4,) float32)]``, one entry per visual geom (35; ~21k vertices in all)."""
    return list(_meshes())


def body_names() -> list[str]:
    m = load_model()
    return [m.body(i).name for i in range(m.nbody)]


def body_poses_yup(data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Every body's world pose in our y-up world: positions (B,3), wxyz (B,4)
    (after ``mj_forward``/``mj_kinematics`` on ``data``; body 0 is the world)."""
    return zup_to_yup(np.asarray(data.xpos)).copy(), zup_to_yup_frame_quat(np.asarray(data.xquat))


class G1Poser:
    """Body poses from a qpos alone (runs ``mj_kinematics`` on a private model)."""

    def __init__(self) -> None:
        self.model = load_model()
        self.data = mujoco.MjData(self.model)

    def poses_yup(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        return body_poses_yup(self.data)


def all_vertices_yup(positions: np.ndarray, wxyz: np.ndarray) -> list[np.ndarray]:
    """Each visual mesh's vertices posed in the y-up world (list aligned with the meshes)."""
    out = []
    R = np.empty(9)
    for body, _, V, _, _ in _meshes():
        mujoco.mju_quat2Mat(R, np.asarray(wxyz[body], dtype=np.float64))
        out.append(V @ R.reshape(3, 3).T.astype(np.float32) + positions[body].astype(np.float32))
    return out
