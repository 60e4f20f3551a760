"""Forward kinematics of the 22-joint body."""
from __future__ import annotations

import numpy as np
import torch

from core.motion.skeleton import PARENTS


def global_rotations(rotations, parents=PARENTS):
    """Compose parent-relative rotations (..., J, 3, 3) into world rotations (..., J, 3, 3)."""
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
