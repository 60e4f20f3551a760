"""Many poses a frame into viser, at a tenth of the cost of its per-attribute setters.

A frame moves the avatar's 22 bones and the G1's bodies: about 80 orientation and position
writes. viser's setters (``handle.wxyz = ...``) cast and compare each value on its own, about
125 us per write on this project's 2-core machine, so the studio loop spent ~40 % of a core
on them and took that core from the engine. ``PoseWriter`` compares all rows at once (the
same closeness test the setters use) and queues viser's own messages for the rows that
moved, keeping each handle's stored pose in step, about 15 us a write
(``python -m studio.poses`` measures both).

The queueing reaches into viser's handle internals (``_impl``, ``_queue_scene_message``):
where an installed viser lacks them, ``PoseWriter`` uses the public setters, so a viser
upgrade costs speed, never correctness (``tests/test_studio.py`` checks both paths agree).
"""
from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np


def _fast_route(handle: Any) -> tuple[Any, Any, Any] | None:
    """(queue, orientation message, position message) builders for ``handle``, or None where
    this viser's internals are not the ones this module knows."""
    try:
        from viser import _messages
        from viser._scene_handles import MeshSkinnedBoneHandle, SceneNodeHandle
    except ImportError:
        return None
    impl = getattr(handle, "_impl", None)
    if impl is None or not isinstance(getattr(impl, "wxyz", None), np.ndarray) \
            or not isinstance(getattr(impl, "position", None), np.ndarray):
        return None
    if isinstance(handle, MeshSkinnedBoneHandle):
        mesh = getattr(impl, "mesh_impl", None)
        queue = getattr(getattr(mesh, "api", None), "_queue_scene_message", None)
        ori, pos = getattr(_messages, "SetBoneOrientationMessage", None), getattr(_messages, "SetBonePositionMessage", None)
        if not callable(queue) or ori is None or pos is None:
            return None
        name, idx = impl.name, impl.bone_index
        return queue, (lambda v: ori(name, idx, v)), (lambda v: pos(name, idx, v))
    if isinstance(handle, SceneNodeHandle):
        queue = getattr(getattr(impl, "api", None), "_queue_scene_message", None)
        ori, pos = getattr(_messages, "SetOrientationMessage", None), getattr(_messages, "SetPositionMessage", None)
        if not callable(queue) or ori is None or pos is None:
            return None
        name = impl.name
        return queue, (lambda v: ori(name, v)), (lambda v: pos(name, v))
    return None


class PoseWriter:
    """Writes (N, 4) orientations (wxyz) and (N, 3) positions to N viser handles (scene nodes
    or skinned-mesh bones), sending only the rows that changed."""

    def __init__(self, handles: Sequence[Any]) -> None:
        self.handles = list(handles)
        routes = [_fast_route(h) for h in self.handles]
        self.fast = bool(self.handles) and all(r is not None for r in routes)
        self._routes = routes if self.fast else []

    def write(self, wxyz: np.ndarray, position: np.ndarray) -> int:
        """Send the rows that moved (viser's own test: ``np.allclose`` of old and new); returns
        how many values were sent."""
        wxyz = np.asarray(wxyz, np.float64).reshape(len(self.handles), 4)
        position = np.asarray(position, np.float64).reshape(len(self.handles), 3)
        if not self.fast:
            for h, q, p in zip(self.handles, wxyz, position):
                h.wxyz, h.position = q, p
            return 2 * len(self.handles)
        # compared with what each handle holds (not a copy of it: a write elsewhere stays seen)
        w_moved = ~np.isclose(wxyz, np.array([h._impl.wxyz for h in self.handles])).all(axis=1)
        p_moved = ~np.isclose(position, np.array([h._impl.position for h in self.handles])).all(axis=1)
        sent = 0
        wl, pl = wxyz.tolist(), position.tolist()
        for i in np.flatnonzero(w_moved | p_moved):
            h, (queue, ori, pos) = self.handles[i], self._routes[i]
            if w_moved[i]:
                h._impl.wxyz[:] = wxyz[i]
                queue(ori(tuple(wl[i])))
                sent += 1
            if p_moved[i]:
                h._impl.position[:] = position[i]
                queue(pos(tuple(pl[i])))
                sent += 1
        return sent


def _bench(frames: int = 300, bones: int = 22) -> dict[str, float]:
    """ms per frame of ``bones`` bone poses: viser's setters against ``PoseWriter``."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        mesh = server.scene.add_mesh_skinned(
            "/bench", np.random.default_rng(0).random((8, 3)).astype(np.float32), np.array([[0, 1, 2]]),
            bone_wxyzs=np.tile([1.0, 0, 0, 0], (bones, 1)), bone_positions=np.zeros((bones, 3)),
            skin_weights=np.full((8, bones), 1.0 / bones))
        rng = np.random.default_rng(0)
        poses = [(q / np.linalg.norm(q, axis=1, keepdims=True), rng.standard_normal((bones, 3)))
                 for q in rng.standard_normal((frames, bones, 4))]
        out = {}
        t0 = time.perf_counter()
        for q, p in poses:
            with server.atomic():
                for b, qi, pi in zip(mesh.bones, q, p):
                    b.wxyz, b.position = qi, pi
        out["setters_ms_per_frame"] = (time.perf_counter() - t0) / frames * 1e3
        writer = PoseWriter(mesh.bones)
        t0 = time.perf_counter()
        for q, p in poses[::-1]:
            with server.atomic():
                writer.write(q, p)
        out["pose_writer_ms_per_frame"] = (time.perf_counter() - t0) / frames * 1e3
        out["fast_path"] = float(writer.fast)
        return out
    finally:
        server.stop()


if __name__ == "__main__":
    import json

    print(json.dumps(_bench(), indent=2))
