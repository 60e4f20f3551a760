"""Motion files: the ``.npz`` schema of DESIGN.md (write, read, validate), and ``read_npz``."""
from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from core.motion.fk import forward_kinematics
from core.motion.rep272 import FEATURE_DIM, encode_272
from core.motion.skeleton import NUM_JOINTS

from core.timebase import FPS


class MotionFileError(ValueError):
    """A motion file that is missing, unreadable or breaks the schema (message names both)."""


@dataclass
class Motion:
    """One motion clip in the world frame (y up, metres, 30 fps)."""

    rotations: np.ndarray  # (T, 22, 3, 3) parent-relative, root global
    root: np.ndarray  # (T, 3)
    offsets: np.ndarray  # (22, 3)
    joints: np.ndarray | None = None  # (T, 22, 3); FK of the above when None
    features: np.ndarray | None = None  # (T, 272); encoded from the above when None
    fps: int = FPS
    meta: dict[str, Any] = field(default_factory=dict)
    audio: str | None = None
    beats: np.ndarray | None = None
    downbeats: np.ndarray | None = None
    silence: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.rotations = np.asarray(self.rotations, dtype=np.float32)
        self.root = np.asarray(self.root, dtype=np.float32)
        self.offsets = np.asarray(self.offsets, dtype=np.float32)
        if self.joints is None:
            self.joints = forward_kinematics(self.rotations.astype(np.float64), self.root.astype(np.float64), self.offsets.astype(np.float64)).astype(np.float32)
        if self.features is None:
            self.features = encode_272(self.rotations, self.root, self.offsets)

    def __len__(self) -> int:
        return int(self.rotations.shape[0])


def motion_from_frames(frames: Sequence[Any], meta: dict[str, Any] | None = None) -> Motion:
    """One clip of a stream's emitted frames, in order: the one way a stream becomes a ``Motion``
    (``generate``, the evaluation protocol, a recorded take).

    Each frame carries ``rotations`` (22, 3, 3), ``root`` (3,), ``offsets`` (22, 3) and the
    generated ``features`` (272,), as ``core.engine.Frame`` does. ``joints`` are forward kinematics
    of the stacked rotations, root and the first frame's offsets (the schema's rule). Where every
    frame also carries ``joints_decoded`` (the joints its position channels say), their mean
    distance to those joints goes into ``meta["self_consistency_m"]``. ``meta`` is copied."""
    frames = list(frames)
    if not frames:
        raise ValueError("no frames to make a motion of")
    m = Motion(rotations=np.stack([f.rotations for f in frames]), root=np.stack([f.root for f in frames]),
               offsets=frames[0].offsets, features=np.stack([f.features for f in frames]), meta=dict(meta or {}))
    decoded = [getattr(f, "joints_decoded", None) for f in frames]
    if all(d is not None for d in decoded):
        m.meta["self_consistency_m"] = float(np.linalg.norm(np.stack(decoded) - m.joints, axis=-1).mean())
    return m


def validate(data: dict[str, Any], name: str = "motion") -> None:
    """Raise MotionFileError naming ``name`` and the problem if ``data`` breaks the schema."""
    for key in ("joints", "rotations", "root", "offsets", "features", "fps"):
        if key not in data:
            raise MotionFileError(f"{name}: missing key '{key}'")
    T = np.shape(data["joints"])[0] if np.ndim(data["joints"]) else -1
    shapes = {
        "joints": (T, NUM_JOINTS, 3),
        "rotations": (T, NUM_JOINTS, 3, 3),
        "root": (T, 3),
        "offsets": (NUM_JOINTS, 3),
        "features": (T, FEATURE_DIM),
    }
    for key, shp in shapes.items():
        a = np.asarray(data[key])
        if a.shape != shp:
            raise MotionFileError(f"{name}: '{key}' has shape {a.shape}, expected {shp}")
        if not np.all(np.isfinite(a)):
            raise MotionFileError(f"{name}: '{key}' contains NaN or inf")
    if T < 1:
        raise MotionFileError(f"{name}: the clip has no frames")


def save_motion(path: str | Path, motion: Motion, extras: dict[str, Any] | None = None) -> Path:
    """Write ``motion`` as a DESIGN.md ``.npz`` (plus ``extras``, e.g. per-frame annotations);
    returns the path. The bytes depend only on the content (fixed zip timestamps), so the
    same clip always writes the same file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {
        "joints": motion.joints.astype(np.float32),
        "rotations": motion.rotations.astype(np.float32),
        "root": motion.root.astype(np.float32),
        "offsets": motion.offsets.astype(np.float32),
        "features": np.asarray(motion.features, dtype=np.float32),
        "fps": np.asarray(motion.fps),
        "meta": np.asarray(json.dumps(motion.meta, default=_json_default)),
    }
    validate(data, str(path))
    if motion.audio is not None:
        data["audio"] = np.asarray(motion.audio)
    for key in ("beats", "downbeats"):
        v = getattr(motion, key)
        if v is not None:
            data[key] = np.asarray(v, dtype=np.int64)
    if motion.silence is not None:
        data["silence"] = np.asarray(motion.silence, dtype=np.int64).reshape(-1, 2)
    for k, v in (extras or {}).items():
        if k in data:
            raise ValueError(f"extra key '{k}' collides with the motion schema")
        data[k] = np.asarray(v)
    path.write_bytes(_npz_bytes(data))
    return path


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An uncompressed .npz with fixed timestamps (np.savez stamps the current time)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for k, v in arrays.items():
            info = zipfile.ZipInfo(k + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            b = io.BytesIO()
            np.lib.format.write_array(b, np.asanyarray(v), allow_pickle=False)
            zf.writestr(info, b.getvalue())
    return buf.getvalue()


def read_npz(path: Path, error: type[Exception] = ValueError) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` (never unpickles objects); ``error`` naming the file when it is
    not a readable archive (zip errors, truncation, object arrays)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:  # noqa: BLE001 - whatever np.load raises, the message names it
        raise error(f"{path}: not a readable .npz ({e})") from e


def load_motion(path: str | Path) -> Motion:
    """Read and validate a motion ``.npz`` (never unpickles objects)."""
    path = Path(path)
    if not path.exists():
        raise MotionFileError(f"{path}: no such file")
    data = read_npz(path, MotionFileError)
    validate(data, str(path))
    meta = json.loads(str(data["meta"])) if "meta" in data else {}
    return Motion(
        rotations=data["rotations"], root=data["root"], offsets=data["offsets"], joints=data["joints"],
        features=data["features"], fps=int(data["fps"]), meta=meta,
        audio=str(data["audio"]) if "audio" in data else None,
        beats=data.get("beats"), downbeats=data.get("downbeats"), silence=data.get("silence"),
    )


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o)}")
