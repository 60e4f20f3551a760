"""A default skinned human body, built by this project's own code (no SMPL file needed).

The body is one smooth, closed surface around the SMPL 22-joint skeleton: tapered limbs
(thighs, calves, upper arms, forearms), ellipsoids for pelvis, belly, chest, head, deltoids,
calves and buttocks, flattened feet and mitten hands with a thumb. The parts are signed
distance functions blended with a smooth minimum; the surface is extracted on a voxel grid
(surface nets: one vertex per boundary cell, quads across sign changes) and Taubin-smoothed
with trimesh. The two legs are kept on their own side of x = 0 so that they part cleanly.

Skin weights follow each vertex's distance to the bone capsules (inverse fourth power of the
distance past the capsule surface), are diffused a few steps over the mesh so that elbows and
knees bend smoothly, and are pruned to the 4 strongest bones (viser's and most GPU skinners'
limit). ``Avatar.pose`` is linear blend skinning with the same 22 parent-relative rotations and
pelvis translation as ``core.motion.fk``.

Everything scales with the skeleton: ``default_avatar(SMPLBody.offsets())`` dresses a user's
own SMPL skeleton, ``default_avatar(rest_offsets(1.6))`` a shorter person.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from core.motion.fk import global_rotations
from core.motion.skeleton import NUM_JOINTS, PARENTS, REST_OFFSETS, rest_joints, standing_height

MAX_INFLUENCES = 4


@dataclass(frozen=True)
class Avatar:
    """A skinned mesh in its rest pose, pelvis at the origin (y up, facing +z, left = +x)."""

    vertices: np.ndarray  # (V, 3) float32, rest pose
    faces: np.ndarray  # (F, 3) int32, counter-clockwise seen from outside
    skin_weights: np.ndarray  # (V, 22) float32, rows sum to 1, at most 4 non-zeros
    rest_joints: np.ndarray  # (22, 3) float32
    offsets: np.ndarray  # (22, 3) float32, the skeleton it was built on

    def pose(self, rotations: np.ndarray, root: np.ndarray) -> np.ndarray:
        """Linear blend skinning: (..., V, 3) float32 world vertices from ``rotations``
        (..., 22, 3, 3) parent-relative (the root's global) and ``root`` (..., 3) pelvis position."""
        R = np.array(rotations, dtype=np.float64)  # a writable copy (torch-backed FK)
        t = np.asarray(root, dtype=np.float64)
        G = global_rotations(R)  # (..., 22, 3, 3)
        rj = self.rest_joints.astype(np.float64)
        # World joint positions by FK (same recursion as core.motion.fk, reusing G).
        P = np.empty(G.shape[:-2] + (3,))
        P[..., 0, :] = t
        off = self.offsets.astype(np.float64)
        for j in range(1, NUM_JOINTS):
            p = PARENTS[j]
            P[..., j, :] = P[..., p, :] + G[..., p, :, :] @ off[j]
        # Per-joint affine transform x -> G_j (x - rest_j) + P_j, as (..., 22, 3, 4).
        A = np.concatenate([G, (P - np.einsum("...jab,jb->...ja", G, rj))[..., None]], -1)
        W = self.skin_weights.astype(np.float64)
        M = np.einsum("vj,...jk->...vk", W, A.reshape(A.shape[:-3] + (NUM_JOINTS, 12))).reshape(A.shape[:-3] + (-1, 3, 4))
        v = self.vertices.astype(np.float64)
        out = np.einsum("...vab,vb->...va", M[..., :3], v) + M[..., 3]
        return out.astype(np.float32)


def default_avatar(offsets: np.ndarray = REST_OFFSETS, voxel: float = 0.009, max_vertices: int = 7500) -> Avatar:
    """The default body around ``offsets`` (22, 3) metres, cached per skeleton. The surface is
    sampled at ``voxel`` metres (scaled with the body's height) and decimated to at most about
    ``max_vertices`` (quadric decimation, when ``fast_simplification`` is installed)."""
    off = np.ascontiguousarray(np.asarray(offsets, dtype=np.float32))
    if off.shape != (NUM_JOINTS, 3):
        raise ValueError(f"offsets has shape {off.shape}, expected ({NUM_JOINTS}, 3)")
    return _build(off.tobytes(), float(voxel), int(max_vertices))


# --------------------------------------------------------------------------- signed distances


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum (blend radius k)."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _sd_cone(p: np.ndarray, a, b, ra: float, rb: float) -> np.ndarray:
    """Tapered capsule from a (radius ra) to b (radius rb); a close approximation for mild tapers."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ba = b - a
    t = np.clip(((p - a) @ ba) / (ba @ ba), 0.0, 1.0)
    d = np.linalg.norm(p - a - t[..., None] * ba, axis=-1)
    return d - (ra + (rb - ra) * t)


def _sd_ellipsoid(p: np.ndarray, c, radii, axes: np.ndarray | None = None) -> np.ndarray:
    """Ellipsoid at c with semi-axes ``radii`` along the columns of ``axes`` (default x, y, z)."""
    q = p - np.asarray(c, float)
    if axes is not None:
        q = q @ axes
    r = np.asarray(radii, float)
    k0 = np.linalg.norm(q / r, axis=-1)
    k1 = np.linalg.norm(q / (r * r), axis=-1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-9)


def _frame(forward: np.ndarray, up_hint=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Orthonormal axes (3, 3) as columns: along ``forward``, then ~``up_hint``, then their cross."""
    f = forward / np.linalg.norm(forward)
    u = np.asarray(up_hint, float) - (np.asarray(up_hint, float) @ f) * f
    u /= np.linalg.norm(u)
    return np.stack([f, u, np.cross(f, u)], 1)


class _Body:
    """The part layout for one skeleton: joints J (22, 3) and the body scale s."""

    def __init__(self, J: np.ndarray, s: float) -> None:
        self.J, self.s = J, s

    def torso(self, p: np.ndarray) -> np.ndarray:
        J, s = self.J, self.s
        pel, sp1, sp2, sp3, neck, head = J[0], J[3], J[6], J[9], J[12], J[15]
        d = _sd_ellipsoid(p, pel + [0, -0.03 * s, -0.012 * s], [0.162 * s, 0.14 * s, 0.11 * s])  # hips
        for side in (1, -1):  # buttocks
            d = _smin(d, _sd_ellipsoid(p, pel + [side * 0.062 * s, -0.075 * s, -0.065 * s], [0.08 * s, 0.09 * s, 0.075 * s]), 0.03 * s)
        d = _smin(d, _sd_ellipsoid(p, sp1 + [0, 0.03 * s, 0.012 * s], [0.142 * s, 0.16 * s, 0.104 * s]), 0.09 * s)  # belly
        d = _smin(d, _sd_ellipsoid(p, (sp2 + sp3) / 2 + [0, 0.06 * s, 0.0], [0.158 * s, 0.185 * s, 0.11 * s]), 0.09 * s)  # ribs
        d = _smin(d, _sd_ellipsoid(p, sp3 + [0, 0.085 * s, 0.045 * s], [0.13 * s, 0.08 * s, 0.07 * s]), 0.04 * s)  # pectorals
        for c, sh in ((J[13], J[16]), (J[14], J[17])):  # trapezius/shoulder girdle
            d = _smin(d, _sd_cone(p, neck + [0, -0.03 * s, 0], sh + [0, 0.01 * s, 0], 0.05 * s, 0.048 * s), 0.04 * s)
            d = _smin(d, _sd_ellipsoid(p, sh + [0.0, -0.005 * s, 0.005 * s], [0.062 * s, 0.062 * s, 0.06 * s]), 0.03 * s)  # deltoid
        d = _smin(d, _sd_cone(p, neck - 0.3 * (head - neck), head, 0.056 * s, 0.05 * s), 0.03 * s)  # neck
        top = head + [0, 0.17 * s, 0]
        d = _smin(d, _sd_ellipsoid(p, top + [0, -0.108 * s, 0.022 * s], [0.078 * s, 0.11 * s, 0.097 * s]), 0.02 * s)  # skull
        d = _smin(d, _sd_ellipsoid(p, head + [0, 0.01 * s, 0.06 * s], [0.055 * s, 0.05 * s, 0.055 * s]), 0.03 * s)  # jaw
        d = _smin(d, _sd_ellipsoid(p, top + [0, -0.1 * s, 0.12 * s], [0.012 * s, 0.024 * s, 0.022 * s]), 0.01 * s)  # nose
        for side in (1, -1):  # ears
            d = _smin(d, _sd_ellipsoid(p, top + [side * 0.077 * s, -0.1 * s, 0.02 * s], [0.012 * s, 0.03 * s, 0.02 * s]), 0.008 * s)
        return d

    def arm(self, p: np.ndarray, side: int) -> np.ndarray:
        J, s = self.J, self.s
        sh, el, wr = (J[16], J[18], J[20]) if side > 0 else (J[17], J[19], J[21])
        d = _sd_cone(p, sh, el, 0.05 * s, 0.038 * s)  # upper arm
        d = _smin(d, _sd_ellipsoid(p, sh + 0.35 * (el - sh) + [0, -0.005 * s, 0], [0.1 * s, 0.047 * s, 0.046 * s], _frame(el - sh)), 0.02 * s)  # biceps
        d = _smin(d, _sd_cone(p, el, wr, 0.037 * s, 0.026 * s), 0.02 * s)  # forearm
        d = _smin(d, _sd_ellipsoid(p, el + 0.25 * (wr - el), [0.08 * s, 0.04 * s, 0.042 * s], _frame(wr - el)), 0.02 * s)
        ax = _frame(wr - el)  # columns: along the forearm, up, and the thumb side (front in the T-pose)
        fwd, upv, thumb = ax[:, 0], ax[:, 1], ax[:, 2] * np.sign(ax[2, 2] if abs(ax[2, 2]) > 1e-6 else 1.0)
        d = _smin(d, _sd_ellipsoid(p, wr + fwd * 0.055 * s, [0.058 * s, 0.021 * s, 0.045 * s], ax), 0.02 * s)  # palm
        d = _smin(d, _sd_ellipsoid(p, wr + fwd * 0.125 * s - upv * 0.005 * s, [0.058 * s, 0.016 * s, 0.042 * s], ax), 0.02 * s)  # fingers
        d = _smin(d, _sd_cone(p, wr + fwd * 0.03 * s + thumb * 0.025 * s, wr + fwd * 0.095 * s + thumb * 0.06 * s - upv * 0.01 * s,
                              0.016 * s, 0.012 * s), 0.012 * s)  # thumb
        return d

    def leg(self, p: np.ndarray, side: int) -> np.ndarray:
        J, s = self.J, self.s
        hip, kn, an, toe = (J[1], J[4], J[7], J[10]) if side > 0 else (J[2], J[5], J[8], J[11])
        d = _sd_cone(p, hip + [0, 0.02 * s, 0], kn, 0.083 * s, 0.05 * s)  # thigh
        d = _smin(d, _sd_ellipsoid(p, hip + 0.45 * (kn - hip) + [0, 0, 0.01 * s], [0.15 * s, 0.068 * s, 0.07 * s], _frame(kn - hip, (0, 0, 1))), 0.03 * s)  # quads
        d = _smin(d, _sd_cone(p, kn, an, 0.049 * s, 0.032 * s), 0.03 * s)  # shin
        d = _smin(d, _sd_ellipsoid(p, kn + 0.3 * (an - kn) + [0, 0, -0.022 * s], [0.11 * s, 0.046 * s, 0.047 * s], _frame(an - kn, (0, 0, 1))), 0.03 * s)  # calf
        d = _smin(d, _sd_ellipsoid(p, an, [0.037 * s, 0.04 * s, 0.038 * s]), 0.02 * s)  # ankle
        sole = toe[1] - 0.02 * s
        heel = np.array([an[0], sole + 0.034 * s, an[2] - 0.035 * s])
        tip = np.array([toe[0] + side * 0.005 * s, sole + 0.022 * s, toe[2] + 0.06 * s])
        d = _smin(d, _sd_cone(p, heel, tip, 0.034 * s, 0.024 * s), 0.03 * s)
        d = _smin(d, _sd_ellipsoid(p, (heel + tip) / 2 + [0, 0.005 * s, 0], [0.11 * s, 0.035 * s, 0.046 * s], _frame(tip - heel)), 0.02 * s)
        d = np.maximum(d, sole - p[..., 1])  # flat sole
        return d

    def sdf(self, p: np.ndarray) -> np.ndarray:
        s = self.s
        gap = 0.004 * s
        body = self.torso(p)
        for side in (1, -1):
            body = _smin(body, self.arm(p, side), 0.02 * s)
        legs = np.minimum(np.maximum(self.leg(p, 1), gap - p[..., 0]), np.maximum(self.leg(p, -1), gap + p[..., 0]))
        return _smin(body, legs, 0.035 * s)

    def bones(self) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
        """Capsules (joint, a, b, radius) that drive the skin: each joint moves its child segments."""
        J, s = self.J, self.s
        out: list[tuple[int, np.ndarray, np.ndarray, float]] = []
        radius = {0: 0.11, 3: 0.125, 6: 0.13, 9: 0.12, 1: 0.07, 2: 0.07, 4: 0.044, 5: 0.044, 7: 0.035, 8: 0.035,
                  12: 0.05, 13: 0.05, 14: 0.05, 16: 0.043, 17: 0.043, 18: 0.032, 19: 0.032}
        for j in range(1, NUM_JOINTS):
            p = PARENTS[j]
            r = radius[p] * s if p != 9 or j == 12 else 0.07 * s  # spine3 -> collars: thinner
            out.append((p, J[p], J[j], r))
        for w, e in ((20, 18), (21, 19)):  # hands
            fwd = (J[w] - J[e]) / np.linalg.norm(J[w] - J[e])
            out.append((w, J[w] + fwd * 0.01 * s, J[w] + fwd * 0.16 * s, 0.025 * s))
        for t, a in ((10, 7), (11, 8)):  # toes, and the heel for the ankle
            out.append((t, J[t], J[t] + np.array([0, -0.005, 0.06]) * s, 0.022 * s))
            out.append((a, J[a], J[a] + np.array([0, -0.04, -0.04]) * s, 0.03 * s))
        out.append((15, J[15] + [0, 0.02 * s, 0.02 * s], J[15] + [0, 0.12 * s, 0.02 * s], 0.085 * s))  # head
        return out


# --------------------------------------------------------------------------- surface nets


def _surface_nets(f: np.ndarray, origin: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Extract the zero level set of grid values ``f`` (inside < 0) as (vertices, triangles)."""
    inside = f < 0
    nx, ny, nz = f.shape
    cell_sum = np.zeros((nx - 1, ny - 1, nz - 1, 3))
    cell_cnt = np.zeros((nx - 1, ny - 1, nz - 1))
    quads = []
    for axis in range(3):
        a = [slice(None)] * 3
        b = [slice(None)] * 3
        a[axis], b[axis] = slice(0, -1), slice(1, None)
        f0, f1 = f[tuple(a)], f[tuple(b)]
        cross = inside[tuple(a)] != inside[tuple(b)]
        idx = np.argwhere(cross)  # edge start corners
        t = f0[cross] / (f0[cross] - f1[cross])
        pts = idx.astype(float)
        pts[:, axis] += t
        # The 4 cells around this edge: offsets of -1/0 in the two other axes.
        o1, o2 = [ax for ax in range(3) if ax != axis]
        cells = []
        for d1, d2 in ((0, 0), (-1, 0), (-1, -1), (0, -1)):
            c = idx.copy()
            c[:, o1] += d1
            c[:, o2] += d2
            cells.append(c)
        cells = np.stack(cells, 1)  # (E, 4, 3)
        valid = np.all((cells >= 0) & (cells < np.array([nx - 1, ny - 1, nz - 1])), axis=(1, 2))
        for k in range(4):
            c = cells[:, k]
            ok = np.all((c >= 0) & (c < np.array([nx - 1, ny - 1, nz - 1])), axis=1)
            np.add.at(cell_sum, tuple(c[ok].T), pts[ok])
            np.add.at(cell_cnt, tuple(c[ok].T), 1)
        cells = cells[valid]
        # Orientation: the quad's normal must point from inside to outside along +axis when the
        # start corner is inside; (o1, o2, axis) is right-handed for the cyclic order used above.
        flip = ~inside[tuple(a)][cross][valid]
        if axis == 1:  # (x, z, y) is left-handed
            flip = ~flip
        q = cells.copy()
        q[flip] = q[flip][:, ::-1]
        quads.append(q)
    active = cell_cnt > 0
    vid = -np.ones(cell_cnt.shape, dtype=np.int64)
    vid[active] = np.arange(int(active.sum()))
    verts = cell_sum[active] / cell_cnt[active][:, None]
    q = np.concatenate(quads, 0)
    qi = vid[q[..., 0], q[..., 1], q[..., 2]]  # (Q, 4)
    tris = np.concatenate([qi[:, [0, 1, 2]], qi[:, [0, 2, 3]]], 0)
    return origin + verts * h, tris


# --------------------------------------------------------------------------- skin weights


def _one_sided(W: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """A leg never drives the other side of the body (the legs are split at x = 0)."""
    W = W.copy()
    W[np.ix_(verts[:, 0] > 0, [2, 5, 8, 11])] = 0.0
    W[np.ix_(verts[:, 0] < 0, [1, 4, 7, 10])] = 0.0
    return W / W.sum(1, keepdims=True)


def _skin_weights(verts: np.ndarray, edges: np.ndarray, bones, s: float, diffuse: int = 4) -> np.ndarray:
    import scipy.sparse as sp

    V = len(verts)
    eps = 0.012 * s
    score = np.full((V, NUM_JOINTS), np.inf)
    for j, a, b, r in bones:
        d = np.maximum(_sd_cone(verts, a, b, r, r), 0.0) + eps
        score[:, j] = np.minimum(score[:, j], d)
    W = np.where(np.isfinite(score), score ** -4.0, 0.0)
    W = _one_sided(W, verts)
    # Diffuse over the mesh (average with the neighbours) for smooth bends.
    A = sp.coo_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])), shape=(V, V)).tocsr()
    deg = np.maximum(np.asarray(A.sum(1)).ravel(), 1.0)
    for _ in range(diffuse):
        W = 0.5 * W + 0.5 * (A @ W) / deg[:, None]
    W = _one_sided(W, verts)
    # Keep the strongest MAX_INFLUENCES.
    order = np.argsort(-W, axis=1)
    keep = np.zeros_like(W, dtype=bool)
    np.put_along_axis(keep, order[:, :MAX_INFLUENCES], True, axis=1)
    W = np.where(keep, W, 0.0)
    W[W < 1e-3] = 0.0
    return W / W.sum(1, keepdims=True)


def _sample_narrow_band(sdf, lo: np.ndarray, hi: np.ndarray, h: float, coarse: int = 4, band: float = 1.75) -> np.ndarray:
    """Grid values of ``sdf`` at spacing h: exact within ``band`` coarse cells of the surface,
    the nearest coarse value elsewhere (only the sign matters there)."""
    n = np.ceil((hi - lo) / h).astype(int) + 1
    n = ((n - 1 + coarse - 1) // coarse) * coarse + 1  # whole coarse cells
    axes = [lo[i] + h * np.arange(n[i]) for i in range(3)]
    cax = [a[::coarse] for a in axes]
    cg = np.stack(np.meshgrid(*cax, indexing="ij"), -1)
    fc = sdf(cg.reshape(-1, 3)).reshape(cg.shape[:3])
    near = [np.minimum((np.arange(n[i]) + coarse // 2) // coarse, len(cax[i]) - 1) for i in range(3)]
    f = fc[np.ix_(*near)]
    idx = np.argwhere(np.abs(f) < band * coarse * h)
    pts = np.stack([axes[i][idx[:, i]] for i in range(3)], 1)
    f[tuple(idx.T)] = sdf(pts)
    return f


def _decimate(mesh, max_vertices: int):
    """Quadric decimation to about ``max_vertices`` (fast_simplification when installed)."""
    import trimesh

    try:
        import fast_simplification
    except ImportError:
        return mesh
    target = 1.0 - (max_vertices * 0.98) / len(mesh.vertices)
    v, f = fast_simplification.simplify(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32), target_reduction=target)
    out = trimesh.Trimesh(v, f, process=True)
    out.update_faces(out.nondegenerate_faces())
    out.remove_unreferenced_vertices()
    return out


@lru_cache(maxsize=8)
def _build(off_bytes: bytes, voxel: float, max_vertices: int) -> Avatar:
    import trimesh

    offsets = np.frombuffer(off_bytes, dtype=np.float32).reshape(NUM_JOINTS, 3).astype(np.float64)
    J = rest_joints(offsets)
    s = standing_height(offsets) / standing_height(REST_OFFSETS.astype(np.float64))
    body = _Body(J, s)
    h = voxel * s
    lo = J.min(0) - np.array([0.22, 0.1, 0.2]) * s
    hi = J.max(0) + np.array([0.22, 0.22, 0.25]) * s
    f = _sample_narrow_band(body.sdf, lo, hi, h)
    verts, tris = _surface_nets(f, lo, h)
    mesh = trimesh.Trimesh(verts, tris, process=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    # Keep the largest connected piece (drops any stray voxel islands).
    parts = mesh.split(only_watertight=False)
    if len(parts) > 1:
        mesh = max(parts, key=lambda m: len(m.faces))
    trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=-0.53, iterations=10)
    if len(mesh.vertices) > max_vertices:
        mesh = _decimate(mesh, max_vertices)
        trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=-0.53, iterations=3)
    if mesh.volume < 0:
        mesh.invert()
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    W = _skin_weights(verts, np.asarray(mesh.edges_unique), body.bones(), s)
    return Avatar(
        vertices=verts.astype(np.float32),
        faces=np.asarray(mesh.faces, dtype=np.int32),
        skin_weights=W.astype(np.float32),
        rest_joints=J.astype(np.float32),
        offsets=offsets.astype(np.float32),
    )
