"""The 3D scene: the avatar (one skinned mesh), the G1 (one mesh node per body), a floor grid,
and a beat ring on the floor. ``Stage.show(frame, robot_poses)`` sends one frame's changes.

Both bodies stand side by side, 1.5 m apart. Two ways to keep them in view (``Stage.set_mode``):
``"recentre"``: each body is drawn around a slowly smoothed copy of its own root XZ, never more
than ``MAX_DRIFT`` from its mark, so travel shows as a drift that returns instead of walking
out of view; ``"follow"``: the bodies travel the floor in world coordinates and every browser's
camera (and the floor grid) glides after them. Avatar bones are sent as WORLD transforms
(viser's skinned-mesh convention).
"""
from __future__ import annotations

import hashlib
import time
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.motion.skeleton import PARENTS, REST_OFFSETS, pelvis_height, rest_joints
from studio.poses import PoseWriter

AVATAR_X = -0.75
ROBOT_X = 0.75
MAX_DRIFT = 0.6  # metres a body may stray from its mark in "recentre" mode
CAMERA_POSITION = (0.9, 1.6, 4.0)
CAMERA_LOOK_AT = (0.55, 0.8, 0.0)
MODES = ("recentre", "follow")
# MuJoCo (x forward, y left, z up) -> studio world (x left, y up, z forward).


# --------------------------------------------------------------------------- small math
def global_rotations_np(R: np.ndarray) -> np.ndarray:
    G = np.empty_like(R)
    for j, p in enumerate(PARENTS[: len(R)]):
        G[j] = R[j] if p < 0 else G[p] @ R[j]
    return G


def mat_to_wxyz(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) w first, w >= 0."""
    R = np.asarray(R, np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    q = np.stack([
        np.sqrt(np.maximum(0, 1 + m00 + m11 + m22)),
        np.sqrt(np.maximum(0, 1 + m00 - m11 - m22)),
        np.sqrt(np.maximum(0, 1 - m00 + m11 - m22)),
        np.sqrt(np.maximum(0, 1 - m00 - m11 + m22)),
    ], -1) / 2
    q[..., 1] = np.copysign(q[..., 1], R[..., 2, 1] - R[..., 1, 2])
    q[..., 2] = np.copysign(q[..., 2], R[..., 0, 2] - R[..., 2, 0])
    q[..., 3] = np.copysign(q[..., 3], R[..., 1, 0] - R[..., 0, 1])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# --------------------------------------------------------------------------- avatar mesh
@dataclass(frozen=True)
class AvatarMesh:
    """A skinned body in its bind pose: bones at ``bind_joints`` with identity rotations."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    skin_weights: np.ndarray  # (V, 22)
    bind_joints: np.ndarray  # (22, 3)
    name: str


_RADII = {1: 0.085, 2: 0.085, 3: 0.11, 4: 0.07, 5: 0.07, 6: 0.115, 7: 0.052, 8: 0.052, 9: 0.12,
          10: 0.04, 11: 0.04, 12: 0.055, 13: 0.06, 14: 0.06, 15: 0.05, 16: 0.055, 17: 0.055,
          18: 0.045, 19: 0.045, 20: 0.038, 21: 0.038}


def capsule_avatar(offsets: np.ndarray = REST_OFFSETS) -> AvatarMesh:
    """A fallback body: a capsule around each bone, rigidly skinned to the bone's parent joint."""
    import trimesh

    J = rest_joints(np.asarray(offsets, np.float64))
    J[:, 1] += pelvis_height(offsets)
    verts, faces, weights, nv = [], [], [], 0

    def add(mesh: Any, joint: int) -> None:
        nonlocal nv
        verts.append(np.asarray(mesh.vertices))
        faces.append(np.asarray(mesh.faces) + nv)
        w = np.zeros((len(mesh.vertices), 22))
        w[:, joint] = 1.0
        weights.append(w)
        nv += len(mesh.vertices)

    for j in range(1, 22):
        p = PARENTS[j]
        a, b = J[p], J[j]
        d = b - a
        L = float(np.linalg.norm(d))
        r = _RADII.get(j, 0.05)
        cap = trimesh.creation.capsule(height=max(L, 1e-3), radius=r, count=[10, 10])
        z = d / max(L, 1e-9)
        T = trimesh.geometry.align_vectors([0, 0, 1], z)
        T[:3, 3] = (a + b) / 2
        cap.apply_transform(T)
        add(cap, p)
    head = trimesh.creation.icosphere(subdivisions=2, radius=0.105)
    head.apply_translation(J[15] + [0, 0.07, 0.01])
    add(head, 15)
    for w, e in ((20, 18), (21, 19)):
        hand = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
        d = J[w] - J[e]
        hand.apply_translation(J[w] + 0.07 * d / np.linalg.norm(d))
        add(hand, w)
    return AvatarMesh(np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.int32),
                      np.concatenate(weights).astype(np.float32), J.astype(np.float32), "capsule body")


def _fold_weights(w: np.ndarray) -> np.ndarray:
    w = np.asarray(w, np.float32)
    if w.shape[1] == 24:  # SMPL hands hang off the wrists
        w = w[:, :22].copy() + np.pad(w[:, 22:24], ((0, 0), (20, 0)))[:, :22]
    return w[:, :22]


def load_avatar(smpl_model: str | Path | None = None, cache_dir: Path | None = None) -> tuple[AvatarMesh, list[str], np.ndarray | None]:
    """(mesh, notes, offsets): the SMPL mesh of ``smpl_model`` (and its skeleton's offsets), else
    ``core.motion.avatar.default_avatar()`` (cached on disk: it takes seconds to build), else capsules."""
    notes: list[str] = []
    if smpl_model is not None:
        p = Path(smpl_model)
        if not p.exists():
            raise FileNotFoundError(f"--smpl-model {p}: no such file")
        from core.motion.smpl import SMPLBody

        body = SMPLBody.load(p)
        V, F, W, J = body.skinning(22)
        return _standing(V, F, W, J, f"SMPL ({p.name})"), notes, np.asarray(body.offsets(), np.float32)
    try:
        from core.motion.avatar import default_avatar

        key = hashlib.sha1(np.ascontiguousarray(REST_OFFSETS).tobytes()).hexdigest()[:12]
        cache = (cache_dir or Path(tempfile.gettempdir()) / "discoforcing-studio-cache") / f"avatar-{key}.npz"
        if cache.exists():
            try:
                with np.load(cache) as z:
                    return _standing(z["V"], z["F"], z["W"], z["J"], "default avatar"), notes, None
            except Exception:
                pass
        a = default_avatar()
        try:
            cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_suffix(".tmp.npz")
            np.savez(tmp, V=a.vertices, F=a.faces, W=a.skin_weights, J=a.rest_joints)
            tmp.replace(cache)
        except OSError:
            pass
        return _standing(a.vertices, a.faces, a.skin_weights, a.rest_joints, "default avatar"), notes, None
    except ImportError:
        pass
    except Exception as e:
        notes.append(f"The default avatar failed to load ({type(e).__name__}: {e}); showing a capsule body.")
    return capsule_avatar(), notes, None


def _standing(V: np.ndarray, F: np.ndarray, W: np.ndarray, J: np.ndarray, name: str) -> AvatarMesh:
    """Bind pose standing on the floor (vertices and bones lifted together)."""
    V = np.asarray(V, np.float32)
    J = np.asarray(J, np.float32)[:22]
    lift = np.array([0.0, -float(V[:, 1].min()), 0.0], np.float32)
    return AvatarMesh(V + lift, np.asarray(F, np.int32), _fold_weights(W), J + lift, name)


# --------------------------------------------------------------------------- G1 meshes
@dataclass(frozen=True)
class RobotBodyMesh:
    """One G1 body's visual mesh, vertices in the body frame; drawn at pose ``body_id``."""

    body_id: int
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[int, int, int] = (70, 74, 82)


def _merge_per_body(items: list[tuple[int, str, np.ndarray, np.ndarray, Any]], names: list[str]) -> list[RobotBodyMesh]:
    per: dict[int, tuple[list, list, int, Any]] = {}
    for body, _name, V, F, rgba in items:
        vs, fs, n, c = per.get(body, ([], [], 0, rgba))
        vs.append(np.asarray(V, np.float32))
        fs.append(np.asarray(F, np.int32) + n)
        per[body] = (vs, fs, n + len(V), c)
    out = []
    for b, (vs, fs, _, rgba) in sorted(per.items()):
        col = (70, 74, 82)
        if rgba is not None and np.size(rgba) >= 3:
            c = np.asarray(rgba, np.float64)[:3]
            col = tuple(int(x) for x in np.clip(c * 255 if c.max() <= 1.0 else c, 0, 255))
        out.append(RobotBodyMesh(b, names[b] if b < len(names) else f"body{b}", np.concatenate(vs), np.concatenate(fs), col))
    return out


def load_robot_meshes() -> tuple[list[RobotBodyMesh], tuple[np.ndarray, np.ndarray] | None, list[str]]:
    """Per-body G1 meshes and a standing rest pose (positions (B,3), wxyz (B,4), y-up world),
    from ``robot.visual``; on failure, none and a note for the page."""
    try:
        from robot.retarget import standing_qpos
        from robot.visual import G1Poser, body_names, g1_visual_meshes

        meshes = _merge_per_body(list(g1_visual_meshes()), body_names())
        return meshes, G1Poser().poses_yup(standing_qpos()), []
    except Exception as e:
        return [], None, [f"The G1 model could not be loaded ({type(e).__name__}: {e})."]


# --------------------------------------------------------------------------- the stage
class Recentre:
    """A slowly smoothed copy of a root's XZ (time constant ``tau`` seconds at 30 Hz), kept
    within ``max_drift`` metres of the root (so ``xz - centre`` is bounded however far it travels)."""

    def __init__(self, tau: float = 2.0, max_drift: float = MAX_DRIFT) -> None:
        self.alpha = 1.0 - np.exp(-1.0 / (30.0 * tau))
        self.max_drift = float(max_drift)
        self.c: np.ndarray | None = None

    def __call__(self, xz: np.ndarray) -> np.ndarray:
        xz = np.asarray(xz, np.float64)
        if self.c is None or np.linalg.norm(xz - self.c) > 3.0:  # a jump (new take, loop): snap
            self.c = xz.copy()
        self.c = self.c + self.alpha * (xz - self.c)
        d = xz - self.c
        n = float(np.linalg.norm(d))
        if n > self.max_drift:
            self.c = xz - d * (self.max_drift / n)
        return self.c


class Stage:
    """Everything 3D; ``show`` turns a frame (and robot body poses) into scene updates."""

    def __init__(self, server: Any, avatar: AvatarMesh, robot_meshes: list[RobotBodyMesh],
                 robot_rest: tuple[np.ndarray, np.ndarray] | None, mode: str = "recentre") -> None:
        import trimesh

        self.server = server
        scene = server.scene
        scene.set_up_direction("+y")
        scene.configure_fog(near=20.0, far=60.0, enabled=False)
        scene.configure_environment_map("studio", environment_intensity=0.45)
        scene.configure_default_lights(enabled=True, cast_shadow=True)
        self.floor = scene.add_grid("/floor", width=8.0, height=8.0, plane="xz", cell_size=0.5, section_size=1.0,
                       cell_color=(210, 214, 222), section_color=(160, 166, 180), shadow_opacity=0.2,
                       plane_color=(246, 247, 250), plane_opacity=1.0, position=(0.0, -0.001, 0.0))
        ring = trimesh.creation.annulus(r_min=0.42, r_max=0.47, height=0.004, sections=64)
        ring.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
        self.ring = scene.add_mesh_simple("/beat_ring", np.asarray(ring.vertices, np.float32), np.asarray(ring.faces),
                                          color=(255, 140, 60), opacity=0.5, position=(AVATAR_X, 0.002, 0.0),
                                          cast_shadow=False, receive_shadow=False)
        self.avatar = avatar
        self.bind = avatar.bind_joints.astype(np.float64)
        offset = np.array([AVATAR_X, 0.0, 0.0])
        self.skinned = scene.add_mesh_skinned(
            "/avatar", avatar.vertices + offset.astype(np.float32), avatar.faces,
            bone_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (22, 1)), bone_positions=self.bind + offset,
            skin_weights=avatar.skin_weights, color=(86, 140, 225), material="standard")
        self.robot_nodes: list[tuple[int, Any]] = []
        P0, Q0 = robot_rest if robot_rest is not None else (None, None)
        for m in robot_meshes:
            pos = (0.0, 0.0, 0.0) if P0 is None else P0[m.body_id] + [ROBOT_X, 0, 0]
            wxyz = (1.0, 0.0, 0.0, 0.0) if Q0 is None else Q0[m.body_id]
            h = scene.add_mesh_simple(f"/g1/{m.name}", m.vertices, m.faces, color=m.color, wxyz=wxyz, position=pos)
            self.robot_nodes.append((m.body_id, h))
        # ~70 poses a frame: written in one batch each, not through viser's per-value setters
        self._bone_writer = PoseWriter(self.skinned.bones)
        self._robot_bodies = np.array([b for b, _ in self.robot_nodes], np.int64)
        self._robot_writer = PoseWriter([h for _, h in self.robot_nodes])
        self._avatar_centre = Recentre()
        self._robot_centre = Recentre()
        self.last_wxyzs: np.ndarray | None = None
        self.last_positions: np.ndarray | None = None
        self.frames_shown = 0
        self.show_ms = 0.0
        self.hold = False  # True: send nothing (a still frame for screenshots in software WebGL)
        self._robot_sent: np.ndarray | None = None
        # "follow": the world point the camera looks at, relative to its start (smoothed root XZ)
        self._follow = np.zeros(2)
        self._follow_sent = np.zeros(2)
        self._follow_root = np.zeros(2)
        self._follow_t = 0.0
        self.mode = "recentre"
        self.set_mode(mode)
        self.show_at_ease()  # the mesh's bind pose is SMPL's T-pose: never let a page show it
        # Both bodies in view, a little left of centre (the panel covers the right of the page).
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_LOOK_AT
        server.initial_camera.fov = np.deg2rad(50.0)

    # ------------------------------------------------------------------ keeping the dancers in view
    def set_mode(self, mode: str) -> None:
        """``"recentre"`` or ``"follow"`` (see the module docstring)."""
        if mode not in MODES:
            raise ValueError(f"view mode {mode!r}: expected one of {MODES}")
        if mode == self.mode:
            return
        self.mode = mode
        self._avatar_centre.c = None
        self._robot_centre.c = None
        self._follow = self._follow_root.copy()
        self._follow_sent = self._follow.copy()
        self.reset_cameras()

    def view_target(self) -> np.ndarray:
        """World XZ offset of the camera from its start (zero in "recentre" mode)."""
        return self._follow_sent.copy() if self.mode == "follow" else np.zeros(2)

    def reset_cameras(self) -> None:
        """Every browser's camera back to the starting view (moved with the dancers in "follow")."""
        d = self.view_target()
        for client in self.server.get_clients().values():
            with client.atomic():
                client.camera.position = (CAMERA_POSITION[0] + d[0], CAMERA_POSITION[1], CAMERA_POSITION[2] + d[1])
                client.camera.look_at = (CAMERA_LOOK_AT[0] + d[0], CAMERA_LOOK_AT[1], CAMERA_LOOK_AT[2] + d[1])
        self._set_floor(d)

    def _set_floor(self, d: np.ndarray) -> None:
        # the grid moves in whole cells so that its lines look fixed to the floor
        self.floor.position = (float(np.round(d[0] / 0.5) * 0.5), -0.001, float(np.round(d[1] / 0.5) * 0.5))

    def follow_cameras(self, period_s: float = 0.1, tau_s: float = 1.0) -> None:
        """In "follow" mode, glide every camera after the dancers (a few times a second): each
        client's camera moves by the step of the smoothed root, so its own orbit is kept."""
        if self.mode != "follow":
            return
        now = time.monotonic()
        if now - self._follow_t < period_s:
            return
        dt = min(1.0, now - self._follow_t)
        self._follow_t = now
        self._follow = self._follow + (1.0 - np.exp(-dt / tau_s)) * (self._follow_root - self._follow)
        step = self._follow - self._follow_sent
        if float(np.abs(step).max()) < 0.005:
            return
        self._follow_sent = self._follow.copy()
        for client in self.server.get_clients().values():
            cam = client.camera
            p, a = np.asarray(cam.position, np.float64), np.asarray(cam.look_at, np.float64)
            with client.atomic():
                cam.position = (p[0] + step[0], p[1], p[2] + step[1])
                cam.look_at = (a[0] + step[0], a[1], a[2] + step[1])
        self._set_floor(self._follow_sent)

    def show_at_ease(self) -> None:
        """Pose the avatar standing at ease (``core.motion.at_ease``) on its mark: what a page
        shows before the first frame arrives."""
        from types import SimpleNamespace

        from core.motion.at_ease import at_ease

        offsets = self.bind - self.bind[[max(p, 0) for p in PARENTS[:len(self.bind)]]]
        rest = at_ease(offsets)
        self.show(SimpleNamespace(rotations=rest["rotations"], joints=rest["joints"], beat_phase=0.0), None, silent=True)

    def show(self, frame: Any, robot_poses: Any = None, silent: bool = False) -> None:
        """One frame: avatar bones (world), robot bodies, beat ring (still when ``silent``: no
        beat is shown without music). Only changed values are sent."""
        if self.hold:
            return
        t0 = time.perf_counter()
        G = global_rotations_np(np.asarray(frame.rotations, np.float64))
        joints = np.asarray(frame.joints, np.float64)
        root = joints[0, [0, 2]]
        if self.mode == "follow":
            if self._avatar_centre.c is None or np.linalg.norm(root - self._avatar_centre.c) > 3.0:
                self._follow = self._follow_sent = root.copy()  # a jump (new take): the view snaps
                self._follow_t = 0.0
            self._avatar_centre.c = root.copy()
            self._follow_root = root.copy()
            c = np.zeros(2)
        else:
            c = self._avatar_centre(root)
            self._follow_root = root.copy()
        pos = joints.copy()
        pos[:, 0] += AVATAR_X - c[0]
        pos[:, 2] -= c[1]
        wxyz = mat_to_wxyz(G)
        phase = float(frame.beat_phase) % 1.0
        pulse = 0.0 if silent else float(np.exp(-5.0 * phase))
        # The G1 costs ~60 messages a frame: send it every other frame (15 Hz), and only if it moved.
        robot = self._robot_updates(robot_poses) if self.frames_shown % 2 == 0 else None
        if robot is not None and self._robot_sent is not None and np.abs(robot[0] - self._robot_sent).max() < 1e-4:
            robot = None
        with self.server.atomic():
            self._bone_writer.write(wxyz[:len(self.skinned.bones)], pos[:len(self.skinned.bones)])
            self.ring.position = (round(pos[0, 0], 3), 0.002, round(pos[0, 2], 3))
            self.ring.scale = round(1.0 + 0.18 * pulse, 2)
            self.ring.opacity = round(0.25 + 0.55 * pulse, 1)
            if robot is not None and self.robot_nodes:
                self._robot_writer.write(robot[1][self._robot_bodies], robot[0][self._robot_bodies])
        self.last_wxyzs, self.last_positions = wxyz, pos
        if robot is not None:
            self._robot_sent = robot[0]
        self.frames_shown += 1
        ms = (time.perf_counter() - t0) * 1e3
        self.show_ms = ms if self.frames_shown == 1 else 0.9 * self.show_ms + 0.1 * ms

    def _robot_updates(self, poses: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """Body poses (positions (B,3), wxyz (B,4)) in the y-up world -> re-centred on the pelvis."""
        if poses is None or not self.robot_nodes:
            return None
        P, Q = np.asarray(poses[0], np.float64).copy(), np.asarray(poses[1], np.float64)
        if Q.shape[-1] != 4:
            Q = mat_to_wxyz(Q)
        pelvis = self.robot_nodes[0][0]
        c = np.zeros(2) if self.mode == "follow" else self._robot_centre(P[pelvis, [0, 2]])
        P[:, 0] += ROBOT_X - c[0]
        P[:, 2] -= c[1]
        return P, Q
