"""Forward kinematics of the 22-joint body."""
from __future__ import annotations

import numpy as np
import torch

from core.motion.skeleton import PARENTS


def global_rotations(rotations, parents=PARENTS):
    """Compose parent-relative rotations (..., J, 3, 3) into world rotations (..., J, 3, 3)."""
    if isinstance(rotations, np.ndarray) and rotations.ndim == 3:
        return _fk_pose(rotations, np.zeros(3), None, parents)[1]
    is_np = isinstance(rotations, np.ndarray)
    R = torch.from_numpy(rotations) if is_np else rotations
    out = [R[..., 0, :, :]]
    for j in range(1, R.shape[-3]):
        out.append(out[parents[j]] @ R[..., j, :, :])
    G = torch.stack(out, -3)
    return G.numpy() if is_np else G


def forward_kinematics(rotations, root, offsets, parents=PARENTS):
    """World joint positions (..., J, 3) from parent-relative rotations (..., J, 3, 3), the
    pelvis translation (..., 3) and rest offsets (J, 3). The root's rotation is global."""
    if isinstance(rotations, np.ndarray) and rotations.ndim == 3:
        return _fk_pose(rotations, np.asarray(root), np.asarray(offsets), parents)[0]
    is_np = isinstance(rotations, np.ndarray)
    R = torch.from_numpy(rotations) if is_np else rotations
    t = torch.as_tensor(root, dtype=R.dtype)
    off = torch.as_tensor(np.asarray(offsets) if not torch.is_tensor(offsets) else offsets, dtype=R.dtype, device=R.device)
    G = [R[..., 0, :, :]]
    P = [t]
    for j in range(1, R.shape[-3]):
        p = parents[j]
        P.append(P[p] + (G[p] @ off[j].unsqueeze(-1)).squeeze(-1))
        G.append(G[p] @ R[..., j, :, :])
    J = torch.stack(P, -2)
    return J.numpy() if is_np else J


def _depth_levels(parents) -> list[tuple[np.ndarray, np.ndarray]]:
    """Joints grouped by depth in the tree, as (joints, their parents) index arrays."""
    parents = tuple(int(p) for p in parents)
    depth = [0] * len(parents)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    out = []
    for d in range(1, max(depth) + 1):
        js = [j for j in range(len(parents)) if depth[j] == d]
        out.append((np.array(js), np.array([parents[j] for j in js])))
    return out


_LEVELS: dict[tuple, list] = {}


def _fk_pose(R: np.ndarray, root: np.ndarray, offsets: np.ndarray | None, parents) -> tuple[np.ndarray, np.ndarray]:
    """One pose in plain numpy: the engine's per-frame path, where torch's per-op overhead
    (about 10 us a call) would cost more than the arithmetic. Joints of one tree depth are
    composed in one batched matmul (7 levels instead of 21 joints)."""
    key = tuple(parents)
    levels = _LEVELS.get(key)
    if levels is None:
        levels = _LEVELS[key] = _depth_levels(parents)
    G = np.empty_like(R)
    P = np.empty((R.shape[0], 3), dtype=R.dtype)
    G[0] = R[0]
    P[0] = root
    for js, ps in levels:
        Gp = G[ps]
        G[js] = Gp @ R[js]
        if offsets is not None:
            P[js] = P[ps] + (Gp @ offsets[js][:, :, None])[:, :, 0]
    return P, G
