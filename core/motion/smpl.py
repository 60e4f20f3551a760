"""The user's own SMPL body model: load it safely, pose it through ``smplx``, export skinning.

SMPL model files are licensed to each user; this project ships none. ``SMPLBody.load`` reads

- ``.npz`` (numeric arrays only, never object arrays), handed to ``smplx.SMPL`` through
  ``data_struct=Struct(**arrays)``;
- ``.pkl`` (the official release), through a *restricted* unpickler: chumpy objects
  (``chumpy.ch.Ch`` and every other ``chumpy.*`` class) are replaced by stand-ins whose
  stored value ``x`` becomes a numpy array, without importing chumpy; numpy arrays and
  scipy sparse matrices load as usual; every other global is refused;
- a directory holding ``SMPL_{NEUTRAL,MALE,FEMALE}.{npz,pkl}`` or the official
  ``basic(M|m)odel_{neutral,m,f}_lbs_*.pkl`` names, picked by ``gender``.

The SMPL frame is this project's world frame (y up, facing +z, left = +x), so the model's
rest joints ``J_regressor @ v_template`` give offsets that can replace ``REST_OFFSETS``.

Posing convention (same as ``core.motion.fk``): ``rotations`` (..., 22, 3, 3) parent-relative
with the root's global, ``root`` (..., 3) the pelvis position in the world. SMPL's hand joints
(22, 23) stay at identity.
"""
from __future__ import annotations

import contextlib
import io
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.motion.skeleton import NUM_JOINTS, SMPL24_PARENTS

NUM_SMPL_JOINTS = 24
NUM_POSE_BASIS = 9 * (NUM_SMPL_JOINTS - 1)  # 207
REQUIRED_KEYS = ("v_template", "f", "J_regressor", "weights", "shapedirs", "posedirs")


class SMPLModelError(ValueError):
    """An SMPL model file that is missing, unreadable, unsafe or malformed (message names it)."""


# --------------------------------------------------------------------------- restricted pickle


class _ChumpyStandIn:
    """Takes the place of a chumpy object while unpickling and keeps its pickled state."""

    chumpy_name = "chumpy.ch.Ch"

    def __new__(cls, *args: Any, **kwargs: Any) -> "_ChumpyStandIn":
        obj = object.__new__(cls)
        obj._state = None
        return obj

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        self._state = state

    def to_numpy(self) -> np.ndarray:
        state = self._state
        if isinstance(state, tuple) and state and isinstance(state[0], dict):
            state = state[0]
        if isinstance(state, dict):
            x = state.get("x")
            if isinstance(x, _ChumpyStandIn):
                return x.to_numpy()
            if isinstance(x, np.ndarray) or np.isscalar(x):
                return np.asarray(x)
        raise TypeError(f"a {self.chumpy_name} object holds no plain array 'x' (a chumpy expression); "
                        "re-export the model with plain arrays")


_STANDINS: dict[str, type] = {}


def _chumpy_class(module: str, name: str) -> type:
    key = f"{module}.{name}"
    if key not in _STANDINS:
        _STANDINS[key] = type(name, (_ChumpyStandIn,), {"chumpy_name": key, "__module__": __name__})
    return _STANDINS[key]


def _safe_codecs_encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    # Protocol-2 pickles written by Python 3 store bytes as _codecs.encode(str, 'latin1').
    if not isinstance(obj, str) or encoding not in ("latin1", "latin-1", "utf-8", "utf8"):
        raise pickle.UnpicklingError("refused _codecs.encode call with unexpected arguments")
    return obj.encode(encoding, errors)


def _allowed_sparse() -> dict[str, type]:
    import scipy.sparse as sp

    return {n: getattr(sp, n) for n in ("csc_matrix", "csr_matrix", "coo_matrix", "csc_array", "csr_array", "coo_array")}


def _safe_reconstructor(cls: type, base: type, state: Any) -> Any:
    # copy_reg._reconstructor for protocol 0/1 pickles of new-style classes.
    allowed = tuple(_allowed_sparse().values())
    if base is not object or not (isinstance(cls, type) and (issubclass(cls, _ChumpyStandIn) or cls in allowed)):
        raise pickle.UnpicklingError(f"refused copy_reg._reconstructor for {cls!r}")
    return object.__new__(cls) if issubclass(cls, _ChumpyStandIn) else cls.__new__(cls)


_SAFE_BUILTINS = {"object": object, "set": set, "frozenset": frozenset, "complex": complex, "slice": slice}


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickles numpy arrays, scipy sparse matrices and chumpy arrays (as stand-ins), nothing else."""

    def find_class(self, module: str, name: str) -> Any:
        import numpy._core.multiarray as ma
        import numpy._core.numeric as nu

        if module in ("numpy.core.multiarray", "numpy._core.multiarray") and name in ("_reconstruct", "scalar"):
            return getattr(ma, name)
        if module in ("numpy.core.numeric", "numpy._core.numeric") and name == "_frombuffer":
            return nu._frombuffer
        if module == "numpy" and name in ("ndarray", "dtype"):
            return getattr(np, name)
        if module.startswith("numpy.dtypes") and name.endswith("DType"):
            return getattr(np.dtypes, name)
        if module == "chumpy" or module.startswith("chumpy."):
            return _chumpy_class(module, name)
        if module.startswith("scipy.sparse") and name in _allowed_sparse():
            return _allowed_sparse()[name]
        if module in ("copy_reg", "copyreg") and name == "_reconstructor":
            return _safe_reconstructor
        if module in ("__builtin__", "builtins") and name in _SAFE_BUILTINS:
            return _SAFE_BUILTINS[name]
        if module == "_codecs" and name == "encode":
            return _safe_codecs_encode
        raise pickle.UnpicklingError(f"refused to load global '{module}.{name}' (only numpy, scipy.sparse and chumpy arrays are allowed)")


def _plain(value: Any) -> Any:
    """Replace chumpy stand-ins by numpy arrays, recursively through dicts, lists and tuples."""
    if isinstance(value, _ChumpyStandIn):
        return value.to_numpy()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_plain(v) for v in value)
    return value


def restricted_load(path: str | Path) -> Any:
    """Load a pickle that may hold only numpy/scipy-sparse/chumpy arrays (and plain containers).

    Raises ``SMPLModelError`` naming the file for a missing, truncated, corrupt or unsafe pickle.
    Chumpy arrays come back as numpy arrays; chumpy is never imported.
    """
    path = Path(path)
    if not path.is_file():
        raise SMPLModelError(f"{path}: no such file")
    data = path.read_bytes()
    try:
        obj = RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()
    except EOFError as e:
        raise SMPLModelError(f"{path}: truncated pickle (ended after {len(data)} bytes)") from e
    except pickle.UnpicklingError as e:
        msg = str(e)
        if "truncated" in msg or "ran out of input" in msg.lower():
            raise SMPLModelError(f"{path}: truncated pickle ({msg})") from e
        raise SMPLModelError(f"{path}: unsafe or corrupt pickle ({msg})") from e
    except Exception as e:  # noqa: BLE001 - any parse failure is a bad file
        raise SMPLModelError(f"{path}: unreadable pickle ({type(e).__name__}: {e})") from e
    try:
        return _plain(obj)
    except TypeError as e:
        raise SMPLModelError(f"{path}: {e}") from e


# --------------------------------------------------------------------------- model data


def _find_model_file(path: Path, gender: str) -> Path:
    if path.is_file():
        return path
    if not path.exists():
        raise SMPLModelError(f"{path}: no such SMPL model file or directory")
    g = gender.lower()
    short = {"neutral": "neutral", "male": "m", "female": "f"}[g]
    candidates = [f"SMPL_{g.upper()}.npz", f"SMPL_{g.upper()}.pkl", f"smpl_{g}.npz", f"smpl_{g}.pkl"]
    for c in candidates:
        if (path / c).is_file():
            return path / c
    for p in sorted(path.iterdir()):
        n = p.name.lower()
        if n.startswith(f"basicmodel_{short}_lbs") and n.endswith(".pkl"):
            return p
    raise SMPLModelError(f"{path}: no {g} SMPL model in this directory (looked for {', '.join(candidates)}, basicModel_{short}_lbs_*.pkl)")


def _read_arrays(path: Path) -> dict[str, Any]:
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except Exception as e:  # noqa: BLE001
            raise SMPLModelError(f"{path}: not a readable numeric .npz ({type(e).__name__}: {e})") from e
    if path.suffix.lower() in (".pkl", ".pickle"):
        obj = restricted_load(path)
        if not isinstance(obj, dict):
            raise SMPLModelError(f"{path}: the pickle holds a {type(obj).__name__}, expected a dict of arrays")
        return obj
    raise SMPLModelError(f"{path}: unknown SMPL model format '{path.suffix}' (use .npz or .pkl)")


@dataclass(frozen=True)
class SMPLData:
    """The arrays of one SMPL model, checked (dense float64 / int64)."""

    v_template: np.ndarray  # (V, 3)
    shapedirs: np.ndarray  # (V, 3, B)
    posedirs: np.ndarray  # (V, 3, 207)
    J_regressor: np.ndarray  # (24, V) dense
    weights: np.ndarray  # (V, 24)
    kintree_table: np.ndarray  # (2, 24)
    f: np.ndarray  # (F, 3)


def _check(raw: dict[str, Any], path: Path) -> SMPLData:
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise SMPLModelError(f"{path}: missing key(s) {missing} (an SMPL model needs {list(REQUIRED_KEYS)})")

    def arr(key: str, dtype=np.float64) -> np.ndarray:
        v = raw[key]
        if hasattr(v, "toarray"):  # scipy sparse
            v = v.toarray()
        try:
            a = np.asarray(v, dtype=dtype)
        except Exception as e:  # noqa: BLE001
            raise SMPLModelError(f"{path}: '{key}' is not a numeric array ({e})") from e
        if dtype is np.float64 and not np.all(np.isfinite(a)):
            raise SMPLModelError(f"{path}: '{key}' contains NaN or inf")
        return a

    v = arr("v_template")
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 1:
        raise SMPLModelError(f"{path}: 'v_template' has shape {v.shape}, expected (V, 3)")
    V = v.shape[0]
    f = arr("f", np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise SMPLModelError(f"{path}: 'f' has shape {f.shape}, expected (F, 3)")
    if f.size and (f.min() < 0 or f.max() >= V):
        raise SMPLModelError(f"{path}: 'f' indexes vertices outside [0, {V})")
    jr = arr("J_regressor")
    if jr.shape != (NUM_SMPL_JOINTS, V):
        raise SMPLModelError(f"{path}: 'J_regressor' has shape {jr.shape}, expected ({NUM_SMPL_JOINTS}, {V})")
    w = arr("weights")
    if w.shape != (V, NUM_SMPL_JOINTS):
        raise SMPLModelError(f"{path}: 'weights' has shape {w.shape}, expected ({V}, {NUM_SMPL_JOINTS})")
    sd = arr("shapedirs")
    if sd.ndim != 3 or sd.shape[:2] != (V, 3):
        raise SMPLModelError(f"{path}: 'shapedirs' has shape {sd.shape}, expected ({V}, 3, B)")
    pd = arr("posedirs")
    if pd.shape != (V, 3, NUM_POSE_BASIS):
        raise SMPLModelError(f"{path}: 'posedirs' has shape {pd.shape}, expected ({V}, 3, {NUM_POSE_BASIS})")
    if "kintree_table" in raw:
        kt = arr("kintree_table", np.int64)
        if kt.shape != (2, NUM_SMPL_JOINTS):
            raise SMPLModelError(f"{path}: 'kintree_table' has shape {kt.shape}, expected (2, {NUM_SMPL_JOINTS})")
        if tuple(int(p) for p in kt[0, 1:]) != SMPL24_PARENTS[1:]:
            raise SMPLModelError(f"{path}: 'kintree_table' parents {kt[0].tolist()} are not SMPL's")
    else:
        kt = np.stack([np.array((-1,) + SMPL24_PARENTS[1:]), np.arange(NUM_SMPL_JOINTS)]).astype(np.int64)
    return SMPLData(v, sd, pd, jr, w, kt, f)


def _vertex_ids(num_vertices: int) -> dict[str, int] | None:
    """smplx's extra-joint vertex ids, valid for a model with fewer vertices than SMPL's 6890."""
    if num_vertices >= 6890:
        return None
    from smplx.vertex_ids import vertex_ids

    return {k: int(i) % num_vertices for k, i in vertex_ids["smplh"].items()}


# --------------------------------------------------------------------------- the body


class SMPLBody:
    """One loaded SMPL model with fixed shape ``betas``.

    ``vertices`` poses the mesh through ``smplx``; ``skinning`` and ``offsets`` export what the
    studio's skinned mesh and this project's skeleton need.
    """

    def __init__(self, data: SMPLData, path: Path, gender: str = "neutral", betas: np.ndarray | None = None) -> None:
        self.data = data
        self.path = Path(path)
        self.gender = gender
        nb = data.shapedirs.shape[-1]
        b = np.zeros(nb) if betas is None else np.asarray(betas, dtype=np.float64).reshape(-1)
        if b.shape[0] > nb:
            raise ValueError(f"{path}: {b.shape[0]} betas given, the model has {nb} shape components")
        self.betas = np.pad(b, (0, nb - b.shape[0]))
        self._layer = None

    @classmethod
    def load(cls, path: str | Path, gender: str = "neutral", betas: np.ndarray | None = None) -> "SMPLBody":
        """Load ``path`` (an ``.npz``, an ``.pkl`` or a directory of models, see the module doc)."""
        if gender.lower() not in ("neutral", "male", "female"):
            raise ValueError(f"gender must be neutral, male or female, not {gender!r}")
        p = _find_model_file(Path(path), gender)
        return cls(_check(_read_arrays(p), p), p, gender.lower(), betas)

    # -- rest shape
    @property
    def faces(self) -> np.ndarray:
        """(F, 3) int64 triangle indices."""
        return self.data.f

    @property
    def num_vertices(self) -> int:
        return int(self.data.v_template.shape[0])

    def rest_vertices(self) -> np.ndarray:
        """(V, 3) shaped template (betas applied, no pose)."""
        return self.data.v_template + self.data.shapedirs @ self.betas

    def rest_joints(self) -> np.ndarray:
        """(24, 3) rest joint positions, ``J_regressor @ rest_vertices``, in the model's frame."""
        return self.data.J_regressor @ self.rest_vertices()

    def offsets(self) -> np.ndarray:
        """(22, 3) float32 offsets of each joint from its parent (root 0); replaces REST_OFFSETS."""
        j = self.rest_joints()[:NUM_JOINTS]
        off = np.zeros((NUM_JOINTS, 3))
        for i in range(1, NUM_JOINTS):
            off[i] = j[i] - j[SMPL24_PARENTS[i]]
        return off.astype(np.float32)

    def skinning(self, num_joints: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Skinning data for a viewer: ``(rest_vertices (V,3), faces (F,3), skin_weights (V,J),
        rest_joints (J,3))``, float32, with the pelvis at the origin (as ``rest_joints(offsets())``).

        ``num_joints=22`` folds the hand weights (22, 23) into the wrists (20, 21) so the mesh is
        driven by this project's 22 rotations alone.
        """
        if num_joints not in (22, 24):
            raise ValueError("num_joints must be 22 or 24")
        rj = self.rest_joints()
        verts = self.rest_vertices() - rj[0]
        w = self.data.weights.copy()
        if num_joints == 22:
            w[:, 20] += w[:, 22]
            w[:, 21] += w[:, 23]
            w = w[:, :22]
        return (verts.astype(np.float32), self.data.f.astype(np.int64), w.astype(np.float32),
                (rj[:num_joints] - rj[0]).astype(np.float32))

    # -- posing
    def _smplx(self):
        if self._layer is None:
            import smplx
            import torch
            from smplx.utils import Struct

            d = self.data
            struct = Struct(v_template=d.v_template, shapedirs=d.shapedirs, posedirs=d.posedirs,
                            J_regressor=d.J_regressor, weights=d.weights, kintree_table=d.kintree_table, f=d.f)
            with contextlib.redirect_stdout(io.StringIO()):  # smplx prints a note on 10-beta models
                self._layer = smplx.SMPL(str(self.path), data_struct=struct, gender=self.gender,
                                         num_betas=d.shapedirs.shape[-1], vertex_ids=_vertex_ids(self.num_vertices),
                                         dtype=torch.float64)
            self._layer.requires_grad_(False)
        return self._layer

    def vertices(self, rotations: np.ndarray, root: np.ndarray, chunk: int = 256) -> np.ndarray:
        """Posed vertices (..., V, 3) float32 from ``rotations`` (..., 22, 3, 3) and ``root`` (..., 3)
        (the pelvis position in the world), through smplx (pose blend shapes included)."""
        import torch

        R = np.asarray(rotations, dtype=np.float64)
        t = np.asarray(root, dtype=np.float64)
        if R.shape[-3:] != (NUM_JOINTS, 3, 3) or t.shape[-1] != 3 or R.shape[:-3] != t.shape[:-1]:
            raise ValueError(f"rotations {R.shape} / root {t.shape}: expected (..., 22, 3, 3) and (..., 3)")
        lead = R.shape[:-3]
        R = R.reshape(-1, NUM_JOINTS, 3, 3)
        t = t.reshape(-1, 3)
        layer = self._smplx()
        j0 = self.rest_joints()[0]
        out = []
        with torch.no_grad():
            for s in range(0, R.shape[0], chunk):
                r = torch.from_numpy(R[s : s + chunk])
                B = r.shape[0]
                hands = torch.eye(3, dtype=r.dtype).expand(B, 2, 3, 3)
                body = torch.cat([r[:, 1:], hands], 1)
                betas = torch.from_numpy(self.betas).expand(B, -1)
                transl = torch.from_numpy(t[s : s + chunk] - j0)
                o = layer(betas=betas, global_orient=r[:, :1], body_pose=body, transl=transl, pose2rot=False)
                out.append(o.vertices.numpy())
        return np.concatenate(out, 0).reshape(lead + (self.num_vertices, 3)).astype(np.float32)
