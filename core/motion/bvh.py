"""BVH export/import of the SMPL 22-joint body, for Blender and other animation tools.

Written files:

- hierarchy: SMPL's 22 joints with their names and parents (``core.motion.skeleton``), End Sites
  after the head, wrists and toes; OFFSETs are the motion's rest offsets (T-pose), root at 0;
- units: **metres** by default (Blender's BVH importer then gives a life-size body at scale 1);
  ``scale=100`` writes centimetres for tools that expect them;
- axes: as this project's world, y up, the body facing +z (Blender's importer default
  "Forward -Z, Up Y" maps it upright);
- channels: root ``Xposition Yposition Zposition Zrotation Yrotation Xrotation``, every other
  joint ``Zrotation Yrotation Xrotation``, degrees; a joint's local rotation is
  Rz(z) @ Ry(y) @ Rx(x) (column vectors), the BVH convention for that channel order;
- the root position channels hold the pelvis position in the world; frame time 1/fps (30 fps).

``read_bvh`` parses any channel order and either unit (pass ``scale``, or it guesses
centimetres when the legs are longer than 5 units) and needs the joint names written here.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from core.motion.io import Motion
from core.motion.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS

_ROT_ORDER = "ZYX"
_END_SITES = {15: (0.0, 0.15, 0.0), 10: (0.0, 0.0, 0.05), 11: (0.0, 0.0, 0.05)}  # metres


class BVHError(ValueError):
    """A BVH file that cannot be read as this body (message names the file)."""


def _children(j: int) -> list[int]:
    return [c for c in range(NUM_JOINTS) if PARENTS[c] == j]


def write_bvh(path: str | Path, motion: Motion, scale: float = 1.0) -> Path:
    """Write ``motion`` as BVH (metres when ``scale`` is 1, centimetres when 100); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    off = np.asarray(motion.offsets, dtype=np.float64) * scale
    lines: list[str] = ["HIERARCHY"]

    def end_site(j: int, depth: int) -> None:
        pad = "\t" * depth
        if j in _END_SITES:
            e = np.array(_END_SITES[j]) * scale
        else:  # wrists: continue along the forearm, 10 cm
            d = off[j] / max(np.linalg.norm(off[j]), 1e-9)
            e = d * 0.1 * scale
        lines.extend([f"{pad}End Site", f"{pad}{{", f"{pad}\tOFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}", f"{pad}}}"])

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        if j == 0:
            lines.append(f"ROOT {JOINT_NAMES[0]}")
            o = np.zeros(3)
            ch = "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
        else:
            lines.append(f"{pad}JOINT {JOINT_NAMES[j]}")
            o = off[j]
            ch = "CHANNELS 3 Zrotation Yrotation Xrotation"
        lines.extend([f"{pad}{{", f"{pad}\tOFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}", f"{pad}\t{ch}"])
        kids = _children(j)
        for c in kids:
            joint(c, depth + 1)
        if not kids:
            end_site(j, depth + 1)
        lines.append(f"{pad}}}")

    joint(0, 0)
    R = np.asarray(motion.rotations, dtype=np.float64)
    T = R.shape[0]
    with warnings.catch_warnings():  # gimbal lock: scipy still returns a valid decomposition
        warnings.simplefilter("ignore", UserWarning)
        eul = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_euler(_ROT_ORDER, degrees=True).reshape(T, NUM_JOINTS, 3)
    order = [j for j in _dfs_order()]
    root = np.asarray(motion.root, dtype=np.float64) * scale
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {1.0 / motion.fps:.8f}"]
    for t in range(T):
        vals = list(root[t]) + [v for j in order for v in eul[t, j]]
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    path.write_text("\n".join(lines) + "\n")
    return path


def _dfs_order() -> list[int]:
    out: list[int] = []

    def visit(j: int) -> None:
        out.append(j)
        for c in _children(j):
            visit(c)

    visit(0)
    return out


def read_bvh(path: str | Path, scale: float | None = None) -> Motion:
    """Read a BVH of this body (joint names as written by ``write_bvh``) into a ``Motion`` (metres).

    ``scale`` is the file's units per metre (1 for metres, 100 for centimetres); by default it is
    guessed from the leg length.
    """
    path = Path(path)
    if not path.is_file():
        raise BVHError(f"{path}: no such file")
    tokens = path.read_text().split()
    pos = 0

    def take() -> str:
        nonlocal pos
        if pos >= len(tokens):
            raise BVHError(f"{path}: unexpected end of file")
        pos += 1
        return tokens[pos - 1]

    if take() != "HIERARCHY":
        raise BVHError(f"{path}: does not start with HIERARCHY")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    channels: list[list[str]] = []
    stack: list[int] = []
    while True:
        tok = take()
        if tok in ("ROOT", "JOINT"):
            names.append(take())
            parents.append(stack[-1] if stack else -1)
            if take() != "{":
                raise BVHError(f"{path}: expected '{{' after {tok} {names[-1]}")
            stack.append(len(names) - 1)
            offsets.append(np.zeros(3))
            channels.append([])
        elif tok == "OFFSET":
            offsets[stack[-1]] = np.array([float(take()) for _ in range(3)])
        elif tok == "CHANNELS":
            channels[stack[-1]] = [take() for _ in range(int(take()))]
        elif tok == "End":
            take()  # Site
            depth = 0
            while True:
                t = take()
                depth += t == "{"
                depth -= t == "}"
                if depth == 0 and t == "}":
                    break
        elif tok == "}":
            stack.pop()
        elif tok == "MOTION":
            break
        else:
            raise BVHError(f"{path}: unexpected token '{tok}' in the hierarchy")
    try:
        if take() != "Frames:":
            raise BVHError(f"{path}: expected 'Frames:'")
        T = int(take())
        if (take(), take()) != ("Frame", "Time:"):
            raise BVHError(f"{path}: expected 'Frame Time:'")
        frame_time = float(take())
        n = sum(len(c) for c in channels)
        data = np.array(tokens[pos : pos + T * n], dtype=np.float64)
    except ValueError as e:
        raise BVHError(f"{path}: bad MOTION section ({e})") from e
    if data.size != T * n:
        raise BVHError(f"{path}: {data.size} motion values, expected {T} frames x {n} channels")
    data = data.reshape(T, n)

    missing = [nm for nm in JOINT_NAMES if nm not in names]
    if missing:
        raise BVHError(f"{path}: joints {missing} not found (needs SMPL's 22 joint names)")
    idx = [names.index(nm) for nm in JOINT_NAMES]
    for j, i in enumerate(idx):
        pj = PARENTS[j]
        if (parents[i] == -1) != (pj == -1) or (pj >= 0 and names[parents[i]] != JOINT_NAMES[pj]):
            raise BVHError(f"{path}: joint '{JOINT_NAMES[j]}' has the wrong parent")

    off = np.stack([offsets[i] for i in idx])
    if scale is None:
        leg = np.linalg.norm(off[4]) + np.linalg.norm(off[7])
        scale = 100.0 if leg > 5.0 else 1.0
    col = 0
    rot = np.zeros((T, NUM_JOINTS, 3, 3))
    root = np.zeros((T, 3))
    starts = {}
    for i, ch in enumerate(channels):
        starts[i] = col
        col += len(ch)
    for j, i in enumerate(idx):
        ch = channels[i]
        vals = data[:, starts[i] : starts[i] + len(ch)]
        Rj = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
        for k, c in enumerate(ch):
            axis = c[0].upper()
            if c.endswith("rotation"):
                Rj = Rj @ Rotation.from_euler(axis, vals[:, k : k + 1], degrees=True).as_matrix()
            elif c.endswith("position") and j == 0:
                root[:, "XYZ".index(axis)] = vals[:, k]
        rot[:, j] = Rj
    root += offsets[idx[0]]  # the root's OFFSET (0 in our files) plus its position channels
    off[0] = 0.0
    return Motion(rotations=rot, root=root / scale, offsets=off / scale, fps=int(round(1.0 / frame_time)),
                  meta={"source": str(path)})
