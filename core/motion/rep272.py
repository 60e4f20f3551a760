"""The 272-D canonicalized incremental representation (MotionStreamer's published layout).

Per frame t, with H_t the heading rotation (world -> heading-local, about +y):

====== ===== ==========================================================================
slice  size  meaning
====== ===== ==========================================================================
0:2    2     root XZ displacement root_t - root_{t-1}, rotated by H_{t-1} (frame 0: 0)
2:8    6     heading change dR_t = H_t H_{t-1}^T as 6D (frame 0: identity)
8:74   66    joint positions: XZ relative to the frame's root, rotated by H_t; Y absolute
74:140 66    frame differences of 8:74 (frame 0: 0)
140:272 132  parent-relative joint rotations as 6D; the root's is H_t R_root (heading removed)
====== ===== ==========================================================================

Decoding integrates the heading from H_0 = I, so the decoded clip starts facing +z at the
origin; a file made elsewhere in this layout decodes the same way.
"""
from __future__ import annotations

import numpy as np

from core.motion.canonical import heading_matrices
from core.motion.fk import forward_kinematics
from core.motion.rotations import matrix_to_6d, sixd_to_matrix
from core.motion.skeleton import NUM_JOINTS

FEATURE_DIM = 272
J = NUM_JOINTS
SL_ROOT_VEL = slice(0, 2)
SL_ROOT_ROT = slice(2, 8)
SL_POS = slice(8, 8 + 3 * J)
SL_VEL = slice(8 + 3 * J, 8 + 6 * J)
SL_ROT = slice(8 + 6 * J, 8 + 12 * J)


def encode_272(rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T, 22, 3, 3) parent-relative rotations (root global), (T, 3) pelvis translation and
    (22, 3) offsets to (T, 272) features (float32). The clip need not be canonical."""
    rotations = np.asarray(rotations, dtype=np.float64)
    root = np.asarray(root, dtype=np.float64)
    T = rotations.shape[0]
    joints = forward_kinematics(rotations, root, offsets)
    H = heading_matrices(joints)  # (T, 3, 3)
    feats = np.zeros((T, FEATURE_DIM), dtype=np.float64)

    disp = np.zeros((T, 3))
    disp[1:] = root[1:] - root[:-1]
    disp[:, 1] = 0.0
    Hprev = np.concatenate([H[:1], H[:-1]], 0)
    v = (Hprev @ disp[..., None])[..., 0]
    feats[:, 0] = v[:, 0]
    feats[:, 1] = v[:, 2]

    dR = H @ np.swapaxes(Hprev, -1, -2)
    dR[0] = np.eye(3)
    feats[:, SL_ROOT_ROT] = matrix_to_6d(dR)

    rel = joints.copy()
    rel[..., 0] -= root[:, None, 0]
    rel[..., 2] -= root[:, None, 2]
    local = np.einsum("tij,tkj->tki", H, rel)
    local[..., 1] = joints[..., 1]
    feats[:, SL_POS] = local.reshape(T, -1)
    vel = np.zeros_like(local)
    vel[1:] = local[1:] - local[:-1]
    feats[:, SL_VEL] = vel.reshape(T, -1)

    rot_local = rotations.copy()
    rot_local[:, 0] = H @ rotations[:, 0]
    feats[:, SL_ROT] = matrix_to_6d(rot_local).reshape(T, -1)
    return feats.astype(np.float32)


def recover_heading(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integrate heading and root XZ from the first 8 features: (H (T,3,3), root_xz (T,2))."""
    f = np.asarray(features, dtype=np.float64)
    T = f.shape[0]
    dR = sixd_to_matrix(f[:, SL_ROOT_ROT])
    H = np.zeros((T, 3, 3))
    root_xz = np.zeros((T, 2))
    Hc = np.eye(3)
    pos = np.zeros(3)
    for t in range(T):
        if t > 0:
            v = np.array([f[t, 0], 0.0, f[t, 1]])
            pos = pos + Hc.T @ v  # Hc is H_{t-1} here
            Hc = dR[t] @ Hc
        H[t] = Hc
        root_xz[t] = pos[[0, 2]]
    return H, root_xz


def decode_272(features: np.ndarray, offsets: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """(T, 272) features to world ``joints`` (T, 22, 3) from the position channels,
    ``rotations`` (T, 22, 3, 3) parent-relative with the root global, and ``root`` (T, 3).

    With ``offsets``, also ``joints_fk``: FK of the decoded rotations and root (these agree
    with ``joints`` for motion that came from data; for generated motion they can differ).
    """
    f = np.asarray(features, dtype=np.float64)
    T = f.shape[0]
    H, root_xz = recover_heading(f)
    local = f[:, SL_POS].reshape(T, J, 3)
    world = np.einsum("tji,tkj->tki", H, local)  # H^T @ local
    world[..., 1] = local[..., 1]
    world[..., 0] += root_xz[:, None, 0]
    world[..., 2] += root_xz[:, None, 1]
    rot = sixd_to_matrix(f[:, SL_ROT].reshape(T, J, 6))
    rot[:, 0] = np.swapaxes(H, -1, -2) @ rot[:, 0]
    root = world[:, 0].copy()
    out = {"joints": world.astype(np.float32), "rotations": rot.astype(np.float32), "root": root.astype(np.float32)}
    if offsets is not None:
        out["joints_fk"] = forward_kinematics(rot, root, offsets).astype(np.float32)
    return out


class StreamingDecoder272:
    """Decode 272-D frames one at a time (the engine's hot path): keeps the integrated
    heading and root XZ, so frame t needs only frames <= t. Agrees with ``decode_272``."""

    def __init__(self) -> None:
        self.H = np.eye(3)
        self.pos = np.zeros(3)
        self.t = 0

    def reset(self, heading: np.ndarray | None = None, root_xz: np.ndarray | None = None) -> None:
        self.H = np.eye(3) if heading is None else np.asarray(heading, dtype=np.float64)
        self.pos = np.zeros(3) if root_xz is None else np.array([root_xz[0], 0.0, root_xz[1]], dtype=np.float64)
        self.t = 0

    def step(self, feature: np.ndarray) -> dict[str, np.ndarray]:
        f = np.asarray(feature, dtype=np.float64)
        # the heading increment and the J joint rotations in one Gram-Schmidt call
        mats = sixd_to_matrix(np.concatenate([f[SL_ROOT_ROT], f[SL_ROT]]).reshape(J + 1, 6))
        if self.t > 0:
            self.pos = self.pos + self.H.T @ np.array([f[0], 0.0, f[1]])
            self.H = mats[0] @ self.H
        self.t += 1
        local = f[SL_POS].reshape(J, 3)
        world = local @ self.H  # rows: H^T @ local_j
        world[:, 1] = local[:, 1]
        world[:, 0] += self.pos[0]
        world[:, 2] += self.pos[2]
        rot = mats[1:]
        rot[0] = self.H.T @ rot[0]
        return {"joints": world, "rotations": rot, "root": world[0].copy(), "heading": self.H.copy()}
