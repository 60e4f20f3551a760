"""Rotation conversions, batched, for torch tensors and numpy arrays alike.

Every function takes either and returns the same kind (numpy in, numpy out; the dtype is
kept, so float64 round trips stay exact). Conventions:
- matrices act on column vectors: ``v_world = R @ v_local``;
- quaternions are (w, x, y, z);
- 6D is the first two ROWS of the matrix, as pytorch3d's ``matrix_to_rotation_6d``
  and MotionStreamer's 272-D format write it.
"""
from __future__ import annotations

from typing import Callable, TypeVar

import numpy as np
import torch

Array = TypeVar("Array", np.ndarray, torch.Tensor)


def _both(fn: Callable[..., torch.Tensor]) -> Callable[..., Array]:
    """Let a torch implementation accept and return numpy arrays too."""

    def wrapper(x, *args, **kwargs):
        if isinstance(x, np.ndarray):
            # ascontiguousarray alone would turn a 0-d array into shape (1,)
            out = fn(torch.from_numpy(np.ascontiguousarray(x).reshape(np.shape(x))), *args, **kwargs)
            return out.numpy()
        return fn(x, *args, **kwargs)

    wrapper.__name__ = fn.__name__
    wrapper.__doc__ = fn.__doc__
    return wrapper


def _normalize(v: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(eps)


@_both
def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle (Rodrigues vector) to (..., 3, 3) rotation matrices."""
    theta = aa.norm(dim=-1, keepdim=True)
    small = theta < 1e-8
    axis = aa / torch.where(small, torch.ones_like(theta), theta)
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(aa.shape[:-1] + (3, 3))
    s = torch.sin(theta)[..., None]
    c = torch.cos(theta)[..., None]
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device).expand(K.shape)
    R = eye + s * K + (1 - c) * (K @ K)
    # Near zero, first order: I + [aa]x (keeps gradients and tiny angles exact).
    x, y, z = aa.unbind(-1)
    K0 = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(aa.shape[:-1] + (3, 3))
    return torch.where(small[..., None], eye + K0, R)


@_both
def matrix_to_quaternion(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices to (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    m = R
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Shepperd's method: pick the largest of the four candidates for stability.
    t = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    idx = t.argmax(-1)
    q_all = torch.stack(
        [
            torch.stack([t[..., 0], m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack([m[..., 2, 1] - m[..., 1, 2], t[..., 1], m[..., 1, 0] + m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1], t[..., 2], m[..., 2, 1] + m[..., 1, 2]], -1),
            torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] + m[..., 1, 2], t[..., 3]], -1),
        ],
        -2,
    )
    q = torch.gather(q_all, -2, idx[..., None, None].expand(idx.shape + (1, 4))).squeeze(-2)
    q = _normalize(q)
    return torch.where(q[..., :1] < 0, -q, q)


@_both
def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (w, x, y, z) to (..., 3, 3) rotation matrices (normalized first)."""
    w, x, y, z = _normalize(q).unbind(-1)
    R = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        -1,
    )
    return R.reshape(q.shape[:-1] + (3, 3))


@_both
def quaternion_to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (w, x, y, z) to (..., 3) axis-angle with angle in [0, pi]."""
    q = _normalize(q)
    q = torch.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = v.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(s, q[..., :1])
    scale = torch.where(s < 1e-8, 2.0 / q[..., :1].clamp_min(1e-8), angle / s.clamp_min(1e-12))
    return v * scale


@_both
def axis_angle_to_quaternion(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis-angle to (..., 4) quaternions (w, x, y, z)."""
    theta = aa.norm(dim=-1, keepdim=True)
    half = theta / 2
    k = torch.where(theta < 1e-8, 0.5 - theta**2 / 48, torch.sin(half) / theta.clamp_min(1e-12))
    return torch.cat([torch.cos(half), aa * k], -1)


def matrix_to_axis_angle(R: Array) -> Array:
    """(..., 3, 3) rotation matrices to (..., 3) axis-angle."""
    return quaternion_to_axis_angle(matrix_to_quaternion(R))


@_both
def matrix_to_6d(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) to (..., 6): the first two rows, flattened (pytorch3d's convention)."""
    return R[..., :2, :].reshape(R.shape[:-2] + (6,))


def sixd_to_matrix(d6: Array) -> Array:
    """(..., 6) to (..., 3, 3) by Gram-Schmidt on the two rows (pytorch3d's convention).
    numpy in, numpy out without a round trip through torch: the engine decodes every frame
    with this, and torch's per-call overhead there is larger than the arithmetic."""
    if isinstance(d6, np.ndarray):
        return _sixd_to_matrix_np(d6)
    return _sixd_to_matrix_torch(d6)


def _sixd_to_matrix_np(d6: np.ndarray) -> np.ndarray:
    a1, a2 = d6[..., :3], d6[..., 3:]
    out = np.empty(d6.shape[:-1] + (3, 3), dtype=np.result_type(d6.dtype, np.float32))
    b1 = out[..., 0, :]
    b2 = out[..., 1, :]
    np.divide(a1, np.maximum(np.sqrt((a1 * a1).sum(-1, keepdims=True)), 1e-12), out=b1)
    u = a2 - (b1 * a2).sum(-1, keepdims=True) * b1
    np.divide(u, np.maximum(np.sqrt((u * u).sum(-1, keepdims=True)), 1e-12), out=b2)
    x1, y1, z1 = b1[..., 0], b1[..., 1], b1[..., 2]
    x2, y2, z2 = b2[..., 0], b2[..., 1], b2[..., 2]
    out[..., 2, 0] = y1 * z2 - z1 * y2
    out[..., 2, 1] = z1 * x2 - x1 * z2
    out[..., 2, 2] = x1 * y2 - y1 * x2
    return out


def _sixd_to_matrix_torch(d6: torch.Tensor) -> torch.Tensor:
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = _normalize(a1)
    b2 = _normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], -2)


@_both
def rotation_y(angle: torch.Tensor) -> torch.Tensor:
    """(...,) angles to (..., 3, 3) rotations about +y (the world's up axis)."""
    c, s = torch.cos(angle), torch.sin(angle)
    o, z = torch.ones_like(angle), torch.zeros_like(angle)
    return torch.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(angle.shape + (3, 3))


@_both
def slerp_quaternion(q0: torch.Tensor, q1: torch.Tensor, t) -> torch.Tensor:  # type: ignore[override]
    """Spherical interpolation between unit quaternions q0 and q1 at fraction t."""
    q1 = torch.as_tensor(q1, dtype=q0.dtype)
    t = torch.as_tensor(t, dtype=q0.dtype)
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    omega = torch.acos(dot)
    so = torch.sin(omega)
    lin = so < 1e-6
    a = torch.where(lin, 1 - t, torch.sin((1 - t) * omega) / so.clamp_min(1e-12))
    b = torch.where(lin, t, torch.sin(t * omega) / so.clamp_min(1e-12))
    return _normalize(a * q0 + b * q1)
