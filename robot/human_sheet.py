"""Contact sheet of imported real dance: the avatar (the body fit) beside the G1 (its reference).

A small flat-shaded software render with matplotlib (painter's order, orthographic front view)
so that the picture needs no GPU or browser. Each cell shows one instant of one take: the
project's default avatar posed with the imported SMPL clip on the left, the G1's visual meshes
posed with the 50 Hz reference on the right, each seen from the front of its own pelvis.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from core.motion.canonical import facing_angle
from core.motion.rotations import rotation_y

LIGHT = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])


def _draw_mesh(ax, V: np.ndarray, F: np.ndarray, color, dx: float) -> None:
    from matplotlib.collections import PolyCollection

    tri = V[F]  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    front = n[:, 2] > 0  # facing the viewer (who looks along -z)
    tri, n = tri[front], n[front]
    order = np.argsort(tri[:, :, 2].mean(axis=1))  # far first
    shade = 0.35 + 0.65 * np.clip(n[order] @ LIGHT, 0, 1)
    col = np.clip(np.asarray(color[:3])[None, :] * shade[:, None], 0, 1)
    polys = tri[order][:, :, :2] + np.array([dx, 0.0])
    ax.add_collection(PolyCollection(polys, facecolors=col, edgecolors="none", antialiased=False))


def _face_viewer(points: np.ndarray, angle: float, pelvis: np.ndarray) -> np.ndarray:
    """Rotate about the pelvis so the body faces +z (the viewer), floor kept at y = 0."""
    R = rotation_y(np.asarray(-angle, dtype=np.float64))
    p = np.asarray(points, dtype=np.float64) - np.array([pelvis[0], 0.0, pelvis[2]])
    return p @ R.T


def contact_sheet(corpus_dir: str | Path, out: str | Path, clips: Sequence[str] | None = None,
                  instants: int = 5, seconds: float | None = None) -> Path:
    """Rows: takes (default: four spread over the corpus); columns: ``instants`` moments evenly
    spread over the first ``seconds`` of each take (default: the whole take)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from core.data.index import corpus_clips
    from core.motion.avatar import default_avatar
    from core.motion.io import load_motion
    from robot.frames import zup_to_yup
    from robot.reference import REF_FPS, load_reference
    from robot.visual import G1Poser, all_vertices_yup, g1_visual_meshes

    corpus_dir = Path(corpus_dir)
    entries = {c.id: c for c in corpus_clips(corpus_dir, None, require_audio=False)}
    if clips is None:
        ids = sorted(entries)
        clips = [ids[i] for i in np.linspace(0, len(ids) - 1, min(4, len(ids))).astype(int)]
    meshes = g1_visual_meshes()
    poser = G1Poser()
    fig, axes = plt.subplots(len(clips), instants, figsize=(2.6 * instants, 2.9 * len(clips)), squeeze=False)
    avatar = None
    for r, cid in enumerate(clips):
        if cid not in entries:
            raise ValueError(f"{corpus_dir}: no clip {cid!r}")
        m = load_motion(entries[cid].motion)
        if avatar is None or not np.allclose(avatar.offsets, m.offsets):
            avatar = default_avatar(m.offsets)
        ref, _ = load_reference(corpus_dir / entries[cid].entry["robot"])
        span = len(m) / m.fps if seconds is None else min(seconds, len(m) / m.fps)
        for c, t in enumerate(np.linspace(0.05 * span, 0.95 * span, instants)):
            ax = axes[r, c]
            f30 = min(len(m) - 1, int(round(t * m.fps)))
            V = avatar.pose(m.rotations[f30], m.root[f30])
            V = _face_viewer(V, float(facing_angle(m.joints[f30])), m.joints[f30, 0])
            _draw_mesh(ax, V, avatar.faces, (0.45, 0.62, 0.85), -0.5)
            k = min(len(ref) - 1, int(round(t * REF_FPS)))
            pos, wxyz = poser.poses_yup(ref[k])
            pv = all_vertices_yup(pos, wxyz)
            d = poser.data
            across = zup_to_yup(d.xpos[poser.model.body("left_hip_roll_link").id]) - zup_to_yup(d.xpos[poser.model.body("right_hip_roll_link").id])
            across += zup_to_yup(d.xpos[poser.model.body("left_shoulder_roll_link").id]) - zup_to_yup(d.xpos[poser.model.body("right_shoulder_roll_link").id])
            ang = float(np.arctan2(-across[2], across[0]))  # left = +x when facing +z
            pel = zup_to_yup(d.xpos[poser.model.body("pelvis").id])
            for (body, _, _, F, rgba), Vb in zip(meshes, pv):
                _draw_mesh(ax, _face_viewer(Vb, ang, pel), F, (0.75, 0.75, 0.78) if rgba[:3].mean() > 0.4 else (0.3, 0.3, 0.33), 0.5)
            ax.axhline(0.0, color="k", lw=0.6)
            ax.set_xlim(-1.05, 1.05)
            ax.set_ylim(-0.05, 1.95)
            ax.set_aspect("equal")
            ax.axis("off")
            ax.set_title(f"{cid}  t={t:.1f} s" if c == 0 else f"t={t:.1f} s", fontsize=8)
    fig.suptitle("G1 Moves (CC BY 4.0): real dance on the avatar (left, SMPL fit) and on the G1 (right, reference)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
