"""tssr: artist-style triangle meshes from point clouds (the TSSR discrete diffusion model).

A mesh or a point cloud in, an N-face low-poly mesh out, on numpy arrays::

    import tssr

    model = tssr.load()                            # the built-in model (in the package)
    mesh = model.generate("scan.obj", 200, seed=1)  # or (vertices, faces), (P, 6) points, a trimesh
    mesh.vertices                                  # (V, 3) float32
    mesh.faces                                     # (F, 3) uint32
    mesh.save("scan-200.obj")                      # .obj, .ply or .glb
    mesh.to_trimesh()                              # when trimesh is installed

Editing: :meth:`Model.inpaint` regenerates a region of a mesh (``tssr inpaint``) and
:meth:`Model.complete` completes a partial mesh to fit a scan (``tssr generate --keep``); both keep
every other face exactly.

The same seed gives the same file as the CLI's ``--seed``. The rest of the CLI's mesh tools are
here too: :func:`read_mesh`, :func:`tokenize`, :func:`detokenize`, :func:`sample_points`,
:func:`metrics` and :func:`shapes`.

Errors: ``ValueError`` (:class:`InvalidInputError`) for inputs that cannot be used, ``OSError``
(``FileNotFoundError``, ...) for files, ``TypeError`` for arguments of the wrong kind, and
:class:`Error` subclasses for the rest, with the CLI's messages.
"""

from __future__ import annotations

import json
import operator
import os
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

# As the CLI (crates/cli/src/main.rs): candle's element-wise ops on the calling thread, not on a
# spinning pool of their own beside rayon's workers (faster on every measured size). Read once, when
# the first tensor op runs; set it in the environment before importing tssr to choose otherwise.
os.environ.setdefault("CANDLE_NUM_THREADS", "1")

from . import _tssr  # noqa: E402
from ._errors import CheckpointError, DeviceError, Error, GenerationError, InvalidInputError  # noqa: E402

__version__: str = _tssr.__version__

__all__ = [
    "Mesh",
    "Model",
    "load",
    "read_mesh",
    "read_points",
    "tokenize",
    "detokenize",
    "sample_points",
    "metrics",
    "shapes",
    "set_matmul_precision",
    "matmul_precision",
    "SHAPE_FAMILIES",
    "BUILTIN_MODEL",
    "Error",
    "InvalidInputError",
    "CheckpointError",
    "DeviceError",
    "GenerationError",
]

def set_matmul_precision(name: str) -> None:
    """Set the precision of the network's matrix products for the whole process (every model, every
    thread), as the CLI's ``--matmul``: ``"f32"`` (the default) or ``"bf16"`` (bf16 operands with
    f32 sums, on CPUs with AVX512-BF16: faster, and slightly different meshes for one seed).

    Raises ``ValueError`` for another name and :class:`DeviceError` where the CPU lacks AVX512-BF16.
    """
    if not isinstance(name, str):
        raise TypeError(f"precision must be a str, got {type(name).__name__}")
    _tssr.set_matmul_precision(name)


def matmul_precision() -> str:
    """The precision set by :func:`set_matmul_precision`: ``"f32"`` or ``"bf16"``."""
    return _tssr.matmul_precision()


#: The shape families :func:`shapes` draws from (all of them when ``families`` is None).
SHAPE_FAMILIES: Tuple[str, ...] = tuple(_tssr.shape_families())

#: How :attr:`Model.name` names the built-in model.
BUILTIN_MODEL: str = _tssr.BUILTIN_NAME

PathLike = Union[str, "os.PathLike[str]"]
#: What :meth:`Model.generate` takes: a path, a ``(vertices, faces)`` pair, a ``(P, 6)`` points
#: array with normals, or any object with ``.vertices`` and ``.faces`` (a :class:`Mesh`, a
#: ``trimesh.Trimesh``).
Source = Union[PathLike, Tuple[Any, Any], np.ndarray, Any]
#: What the mesh tools take: a path, a ``(vertices, faces)`` pair, or a mesh-like object.
MeshSource = Union[PathLike, Tuple[Any, Any], Any]

_U32_MAX = 2**32 - 1
_U64_MAX = 2**64 - 1


# --- argument checks -------------------------------------------------------------------------------


def _vertices(x: Any, name: str = "vertices") -> np.ndarray:
    """``x`` as a C-contiguous (V, 3) float32 array, or ValueError."""
    a = np.asarray(x)
    if a.size == 0 and a.ndim == 1:
        a = a.reshape(0, 3)
    if a.dtype.kind not in "fiu":
        raise InvalidInputError(f"{name} must be an array of numbers, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidInputError(f"{name} must have shape (V, 3), got {a.shape}")
    with np.errstate(over="ignore"):  # beyond float32: inf, refused as non-finite below
        return np.ascontiguousarray(a, dtype=np.float32)


def _faces(x: Any, name: str = "faces") -> np.ndarray:
    """``x`` as a C-contiguous (F, 3) uint32 array of vertex indices, or ValueError."""
    a = np.asarray(x)
    if a.size == 0 and a.ndim == 1:
        a = a.reshape(0, 3).astype(np.uint32)
    if a.dtype.kind not in "iu":
        raise InvalidInputError(f"{name} must be an array of integers (vertex indices), got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidInputError(f"{name} must have shape (F, 3) (triangles), got {a.shape}")
    if a.size:
        lo, hi = int(a.min()), int(a.max())
        if lo < 0:
            raise InvalidInputError(f"{name} refer to vertex {lo}; indices must be ≥ 0")
        if hi > _U32_MAX:
            raise InvalidInputError(f"{name} refer to vertex {hi}; indices must be < 2**32")
    return np.ascontiguousarray(a, dtype=np.uint32)


def _int(value: Any, name: str, lo: int = 0, hi: Optional[int] = None) -> int:
    """An integer argument (not a bool) in ``lo..=hi``: TypeError for another kind, ValueError outside."""
    if isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, got a bool")
    try:
        v = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}") from None
    if v < lo or (hi is not None and v > hi):
        bound = f"{lo}..={hi}" if hi is not None else f"≥ {lo}"
        raise InvalidInputError(f"{name}: {v} is not in {bound}")
    return v


def _opt_int(value: Any, name: str, lo: int = 0, hi: Optional[int] = None) -> Optional[int]:
    return None if value is None else _int(value, name, lo, hi)


def _float(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    return float(value)


def _opt_float(value: Any, name: str) -> Optional[float]:
    return None if value is None else _float(value, name)


def _opt_bool(value: Any, name: str) -> Optional[bool]:
    if value is None or isinstance(value, (bool, np.bool_)):
        return None if value is None else bool(value)
    raise TypeError(f"{name} must be True or False, got {type(value).__name__}")


def _opt_str(value: Any, name: str) -> Optional[str]:
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"{name} must be a string, got {type(value).__name__}")


def _path(p: Any, name: str = "path") -> str:
    try:
        return os.fsdecode(os.fspath(p))
    except TypeError:
        raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(p).__name__}") from None


def _is_path(x: Any) -> bool:
    return isinstance(x, (str, bytes, os.PathLike))


def _is_mesh_like(x: Any) -> bool:
    return hasattr(x, "vertices") and hasattr(x, "faces")


def _is_pair(x: Any) -> bool:
    # (faces may be an empty list: the mesh is then refused as empty, not as an unknown source)
    return isinstance(x, (tuple, list)) and len(x) == 2 and np.ndim(x[0]) == 2


def _describe(x: Any) -> str:
    t = type(x)
    return t.__name__ if t.__module__ == "builtins" else f"{t.__module__}.{t.__qualname__}"


def _mesh_source(source: MeshSource, what: str = "mesh") -> Union[str, Tuple[np.ndarray, np.ndarray]]:
    """A mesh for the native module: a path (``str``, read there) or ``(vertices, faces)`` arrays of
    a pair or of an object with ``.vertices`` and ``.faces``."""
    src: Any = source  # dispatched on at run time
    if _is_path(src):
        return _path(src, what)
    if _is_mesh_like(src):
        return _vertices(src.vertices), _faces(src.faces)
    if _is_pair(src):
        return _vertices(src[0]), _faces(src[1])
    raise TypeError(
        f"{what} must be a path, a (vertices, faces) pair or a mesh with .vertices and .faces, got {_describe(source)}"
    )


def _source(source: Source, what: str = "source") -> Union[str, Tuple[np.ndarray, np.ndarray], np.ndarray]:
    """A model input for the native module: a mesh as :func:`_mesh_source` gives it, or a
    ``(P, 6)`` float32 points array."""
    if isinstance(source, np.ndarray):
        if source.dtype.kind not in "fiu":
            raise InvalidInputError(f"points must be an array of numbers, got dtype {source.dtype}")
        if source.ndim != 2 or source.shape[1] not in (3, 6):
            raise InvalidInputError(f"points must have shape (P, 6) (x y z nx ny nz), got {source.shape}")
        with np.errstate(over="ignore"):
            return np.ascontiguousarray(source, dtype=np.float32)
    if _is_path(source) or _is_mesh_like(source) or _is_pair(source):
        return _mesh_source(source, what)
    raise TypeError(
        f"{what} must be a path, a (vertices, faces) pair, a (P, 6) points array or a mesh with "
        f".vertices and .faces, got {_describe(source)}"
    )


def _mesh_arrays(source: MeshSource, what: str = "mesh") -> Tuple[np.ndarray, np.ndarray]:
    """``(vertices, faces)`` of a path (read and validated as the CLI reads inputs), a
    ``(vertices, faces)`` pair, or an object with ``.vertices`` and ``.faces``."""
    m = _mesh_source(source, what)
    if isinstance(m, str):
        r = read_mesh(m)
        return r.vertices, r.faces
    return m


def _face_count(value: Any, name: str) -> int:
    """A face count (N or K): an integer ≥ 1, with the CLI's message for 0."""
    n = _int(value, name, lo=0)
    if n == 0:
        raise InvalidInputError(f"{name}: the face count must be at least 1")
    return n


def _region(region: Any) -> List[float]:
    """``region`` as a list of floats (the native module checks it is six finite numbers, each min
    at most its max, with the CLI's messages)."""
    a = np.asarray(region)
    if a.ndim != 1 or a.dtype.kind not in "fiu":
        raise TypeError(f"region must be six numbers (min x, y, z, max x, y, z), got {_describe(region)}")
    return [float(c) for c in a]


def _face_list(faces: Any) -> List[int]:
    """``faces`` (a sequence of face indices) as a list of ints ≥ 0."""
    a = np.asarray(faces)
    if a.ndim != 1 or (a.size and a.dtype.kind not in "iu"):
        raise TypeError(f"faces must be a sequence of face indices (integers), got {_describe(faces)}")
    indices = [int(f) for f in a]
    for f in indices:
        if f < 0:
            raise InvalidInputError(f"faces: {f} is not a face index (a whole number ≥ 0)")
    return indices


def _options(
    *,
    steps: Any,
    seed: Any,
    temperature: Any,
    sigma: Any,
    method: Any,
    weld: Any,
    manifold_weld: Any,
    manifold: Any,
    fit: Any,
    orient: Any,
    candidates: Any,
    remask_invalid: Any,
    face_grammar: Any,
    early_stop: Any,
    top_k: Any,
    turn: Any = None,
) -> _tssr.SamplerOptions:
    """The sampler keywords of :meth:`Model.generate`, :meth:`Model.inpaint` and
    :meth:`Model.complete`, checked (the CLI's messages) as native sampler options."""
    if not isinstance(method, str):
        raise TypeError(f"method must be a string, got {_describe(method)}")
    return _tssr.SamplerOptions(
        steps=_opt_int(steps, "steps", 1, _tssr.MAX_STEPS),
        sigma=_opt_float(sigma, "sigma"),
        temperature=_opt_float(temperature, "temperature"),
        method=method,
        remask_invalid=_opt_bool(remask_invalid, "remask_invalid"),
        face_grammar=_opt_bool(face_grammar, "face_grammar"),
        early_stop=_opt_bool(early_stop, "early_stop"),
        top_k=_int(top_k, "top_k"),
        weld=_opt_int(weld, "weld", 0, _tssr.MAX_WELD),
        manifold_weld=_opt_bool(manifold_weld, "manifold_weld"),
        manifold=_opt_bool(manifold, "manifold"),
        fit=_opt_float(fit, "fit"),
        orient=_opt_bool(orient, "orient"),
        candidates=_opt_int(candidates, "candidates", 1, _tssr.MAX_CANDIDATES),
        turn=_opt_str(turn, "turn"),
        seed=_int(seed, "seed", 0, _U64_MAX),
    )


def _run_args(up: Any, max_input_faces: Any, progress: Any) -> Dict[str, Any]:
    """The keywords every model run takes besides the sampler's, checked."""
    if not isinstance(up, str):
        raise TypeError(f"up must be a string, got {_describe(up)}")
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable, got {_describe(progress)}")
    return {"up": up, "max_input_faces": _int(max_input_faces, "max_input_faces"), "progress": progress}


def _result(out: Tuple[Tuple[np.ndarray, np.ndarray], np.ndarray, Dict[str, Any]]) -> Mesh:
    """A native run's ``((vertices, faces), tokens, info)`` as a :class:`Mesh` (``tokens`` in its
    metadata)."""
    (v, f), tokens, info = out
    info["tokens"] = tokens
    return Mesh(v, f, info)


# --- meshes ----------------------------------------------------------------------------------------


class Mesh:
    """A triangle mesh as numpy arrays.

    Attributes:
        vertices: ``(V, 3) float32`` positions.
        faces: ``(F, 3) uint32`` vertex indices of the triangles.
        metadata: what made the mesh; for :meth:`Model.generate`: ``faces_asked``,
            ``faces_generated``, ``steps`` (run), ``non_manifold_dropped``, ``vertices_fitted``
            (``None`` with ``fit=0``), ``candidate`` and ``candidate_distances`` (``None`` with one
            candidate), ``turn_degrees``, ``seconds``, ``seed`` and ``tokens`` (``(N, 9) uint32``,
            the sampler's output); for :meth:`Model.inpaint` and
            :meth:`Model.complete`: see there.

    The constructor converts any array-likes of the right shape (e.g. trimesh's float64 / int64
    arrays) and raises ``ValueError`` for others; coordinates and indices are checked where the mesh
    is used (:meth:`save`, :meth:`Model.generate`, ...).
    """

    __slots__ = ("vertices", "faces", "metadata")

    def __init__(self, vertices: Any, faces: Any, metadata: Optional[Dict[str, Any]] = None) -> None:
        self.vertices: np.ndarray = _vertices(vertices)
        self.faces: np.ndarray = _faces(faces)
        self.metadata: Dict[str, Any] = dict(metadata or {})

    def __repr__(self) -> str:
        return f"<tssr.Mesh: {len(self.vertices)} vertices, {len(self.faces)} faces>"

    def save(self, path: PathLike) -> None:
        """Write the mesh to ``path`` (.obj, .ply or .glb, from the extension), atomically: the same
        bytes as the CLI writes for the same mesh."""
        _tssr.write_mesh(_path(path), _vertices(self.vertices), _faces(self.faces))

    def to_trimesh(self) -> Any:
        """The mesh as a ``trimesh.Trimesh`` (vertices and faces as they are: ``process=False``).
        Needs trimesh (``pip install trimesh``)."""
        try:
            import trimesh
        except ImportError as e:
            raise ImportError("Mesh.to_trimesh needs trimesh: pip install trimesh") from e
        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False)


def read_mesh(path: PathLike, *, max_faces: int = _tssr.DEFAULT_MAX_FACES) -> Mesh:
    """Read a mesh file (obj, ply, stl, off, gltf, glb; polygons are triangulated), checked as the
    CLI checks its inputs: not empty, some area, at most ``max_faces`` faces.

    Raises:
        FileNotFoundError, OSError: the file cannot be read.
        InvalidInputError: its content is not a usable mesh (a ``ValueError``).
    """
    v, f = _tssr.read_mesh(_path(path), _int(max_faces, "max_faces"))
    return Mesh(v, f)


def read_points(path: PathLike) -> np.ndarray:
    """Read a point cloud file (.ply without faces, .xyz, .txt) as a ``(P, 6) float32`` array of
    ``x y z nx ny nz`` (zero normals where the file has none)."""
    return _tssr.read_points(_path(path))


# --- the model -------------------------------------------------------------------------------------


class Model:
    """A model loaded by :func:`load`. Thread-safe: several threads may call :meth:`generate`,
    :meth:`inpaint` and :meth:`complete` at once (each releases the GIL while it runs)."""

    __slots__ = ("_inner", "_config")

    def __init__(self, inner: _tssr.Model) -> None:
        self._inner = inner
        self._config: Optional[Dict[str, Any]] = None

    @property
    def name(self) -> str:
        """The checkpoint's path, or :data:`BUILTIN_MODEL`."""
        return self._inner.name

    @property
    def device(self) -> str:
        """The device it runs on, and why (e.g. ``"cpu (this build has no CUDA)"``)."""
        return self._inner.device

    @property
    def max_faces(self) -> int:
        """The most faces it generates."""
        return self._inner.max_faces

    @property
    def trained_steps(self) -> Optional[int]:
        """The training step its checkpoint was saved at, when it says."""
        return self._inner.trained_steps

    @property
    def config(self) -> Dict[str, Any]:
        """The network's config (as the checkpoint stores it)."""
        if self._config is None:
            self._config = json.loads(self._inner.config_json())
        return self._config

    def __repr__(self) -> str:
        return f"<tssr.Model {self.name!r} on {self.device}>"

    def generate(
        self,
        source: Source,
        faces: int,
        *,
        steps: Optional[int] = None,
        seed: int = 0,
        temperature: Optional[float] = None,
        sigma: Optional[float] = None,
        method: str = "hybrid",
        up: str = "y",
        weld: Optional[int] = None,
        manifold_weld: Optional[bool] = None,
        manifold: Optional[bool] = None,
        fit: Optional[float] = None,
        orient: Optional[bool] = None,
        candidates: Optional[int] = None,
        turn: Optional[str] = None,
        remask_invalid: Optional[bool] = None,
        face_grammar: Optional[bool] = None,
        early_stop: Optional[bool] = None,
        top_k: int = 0,
        max_input_faces: int = _tssr.DEFAULT_MAX_FACES,
        progress: Optional[Callable[[int, int], Any]] = None,
    ) -> Mesh:
        """Generate a ``faces``-face mesh for ``source``, in the source's frame (``tssr generate``).

        Args:
            source: a path (a mesh, or a point cloud with normals: .ply without faces, .xyz, .txt),
                a ``(vertices, faces)`` pair, a ``(P, 6)`` array of points with normals
                (``x y z nx ny nz``), or an object with ``.vertices`` and ``.faces`` (a :class:`Mesh`,
                a ``trimesh.Trimesh``).
            faces: N, the faces to generate (1 to :attr:`max_faces`). Welding may merge a few away
                (``metadata["faces_generated"]`` is N, ``len(mesh.faces)`` what is left).
            steps: T, denoising steps (default 3; 200 with ``method="released"``).
            seed: seeds the point sampling and the sampler: the same seed, the same mesh (and the
                same file as ``tssr generate --seed``).
            temperature: τ; 0 is greedy, above 0 samples from softmax(logits/τ) (default 1).
            sigma: σ; re-mask the refiner's tokens whose confidence is below it (default 0.2).
            method: ``"hybrid"`` (Algorithm 2), ``"mask-only"`` (the sculptor alone) or
                ``"released"`` (the authors' released sampler).
            up: the source's up axis, ``"y"`` or ``"z"`` (the output keeps it).
            weld: merge vertices within this many bins after decoding, 0 to 8 (default 2).
            manifold_weld: skip a merge of the weld that would give an edge a third face
                (default True).
            manifold: keep at most two faces per edge after decoding (default False).
            fit: after decoding, move each vertex by up to this many bins per axis (0 to 4) so that
                the faces fit the source's points, never flipping a face; 0 keeps the vertices on
                the model's grid (default 3; ``metadata["vertices_fitted"]`` says how many moved).
            orient: after decoding, wind the faces consistently across their edges and facing the
                source's point normals; moves no vertex (default True; ``metadata["faces_turned"]``
                says how many faces were turned).
            candidates: sample this many meshes (1 to 64; seeds drawn from ``seed``, the first is
                ``seed`` itself) and keep the one whose surface is closest to the source's points
                (Chamfer distance); costs as many runs (default 3; 1 with ``method="released"``).
                ``metadata["candidate"]`` says which was kept (from 0),
                ``metadata["candidate_distances"]`` each one's distance.
            turn: which candidates see the source turned about its up axis so that the smallest
                rectangle holding it seen from above is square to the axes, as the training shapes
                are (the mesh is turned back): ``"none"``, ``"footprint"`` (every one) or
                ``"alternate"`` (the 2nd, 4th, ...); default ``"alternate"``. ``metadata["turn_degrees"]``
                says how far the kept one was turned (0: as given).
            remask_invalid, face_grammar, early_stop: the hybrid sampler's additions to Algorithm 2
                (default True each; see ``tssr generate --help``). With an AR checkpoint
                ``face_grammar`` masks its logits to valid faces and makes it write exactly N.
            top_k: the AR baseline only: sample among the k likeliest tokens (0: all).
            max_input_faces: refuse input meshes with more faces.
            progress: called as ``progress(step, steps)`` after each sampler step (step from 1);
                an exception it raises stops the run and propagates.

        Returns:
            The mesh, with what made it in :attr:`Mesh.metadata`.

        Raises:
            ValueError: (:class:`InvalidInputError`) wrong shapes or dtypes, NaN coordinates, a face
                count out of range, bad options, an input file whose content cannot be used.
            FileNotFoundError, OSError: a path that cannot be read.
            KeyboardInterrupt: Ctrl-C, checked between sampler steps.
            GenerationError: every generated face collapsed when decoded, or the network failed.

        The GIL is released while the model runs.
        """
        run = _run_args(up, max_input_faces, progress)
        n = _face_count(faces, "faces")
        options = _options(
            steps=steps, seed=seed, temperature=temperature, sigma=sigma, method=method, weld=weld,
            manifold_weld=manifold_weld, manifold=manifold, fit=fit, orient=orient, candidates=candidates,
            remask_invalid=remask_invalid,
            face_grammar=face_grammar, early_stop=early_stop, top_k=top_k, turn=turn,
        )
        return _result(self._inner.generate(_source(source), n, options, **run))

    def inpaint(
        self,
        mesh: MeshSource,
        new_faces: int,
        *,
        region: Optional[Sequence[float]] = None,
        faces: Optional[Sequence[int]] = None,
        steps: Optional[int] = None,
        seed: int = 0,
        temperature: Optional[float] = None,
        sigma: Optional[float] = None,
        method: str = "hybrid",
        up: str = "y",
        weld: Optional[int] = None,
        manifold_weld: Optional[bool] = None,
        manifold: Optional[bool] = None,
        fit: Optional[float] = None,
        orient: Optional[bool] = None,
        candidates: Optional[int] = None,
        remask_invalid: Optional[bool] = None,
        face_grammar: Optional[bool] = None,
        early_stop: Optional[bool] = None,
        top_k: int = 0,
        max_input_faces: int = _tssr.DEFAULT_MAX_FACES,
        progress: Optional[Callable[[int, int], Any]] = None,
    ) -> Mesh:
        """Regenerate a region of ``mesh`` as ``new_faces`` new faces, every other face kept exactly
        (``tssr inpaint``; docs/method.md §5.3).

        Args:
            mesh: a path, a ``(vertices, faces)`` pair, or an object with ``.vertices`` and ``.faces``
                (a :class:`Mesh`, a ``trimesh.Trimesh``).
            new_faces: K, the faces to generate for the region (the model's limit,
                :attr:`max_faces`, counts the kept faces too).
            region: the box to regenerate, ``(min_x, min_y, min_z, max_x, max_y, max_z)`` in the
                mesh's own coordinates: every face with a vertex inside it (bounds included).
            faces: or the faces to regenerate: indices into ``mesh``'s faces (from 0; repeats count
                once). Give exactly one of ``region`` and ``faces``.
            steps, seed, temperature, sigma, method, up, weld, manifold_weld, manifold, fit, orient, candidates,
            remask_invalid, face_grammar, early_stop, top_k, max_input_faces, progress: as :meth:`generate` (the
                seed seeds the sampler and the point sampling, as ``tssr inpaint --seed``).

        Returns:
            The mesh: the kept faces first, exactly as ``mesh`` had them (vertex positions bit for
            bit, face and corner order), then the new faces. Its :attr:`Mesh.metadata` has
            ``kept_faces``, ``new_faces`` (in the result), ``new_asked`` (K), ``collapsed`` and
            ``non_manifold_dropped`` (new faces dropped: their vertices merged; they would give an
            edge a third face or repeat a face), ``vertices_fitted`` (new vertices moved by ``fit``;
            the kept ones never move), ``faces_turned`` (new faces whose winding ``orient`` reversed;
            the kept ones keep theirs), ``candidate`` and ``candidate_distances`` (as
            :meth:`generate`), ``steps``, ``seconds``, ``seed`` and ``tokens`` (the
            result's tokenization, ``(F, 9) uint32``). The same seed gives the same file as
            ``tssr inpaint --seed``.

        Raises:
            TypeError: neither or both of ``region`` and ``faces``, or one of the wrong kind.
            ValueError: (:class:`InvalidInputError`) a region that selects no face or every face, a
                box whose minimum is above its maximum, a face index out of range, K = 0, kept and
                new faces beyond the model's limit, ``method="released"`` (it cannot edit), and what
                :meth:`generate` refuses.
            FileNotFoundError, OSError, KeyboardInterrupt, GenerationError: as :meth:`generate`.
        """
        run = _run_args(up, max_input_faces, progress)
        k = _face_count(new_faces, "new_faces")
        options = _options(
            steps=steps, seed=seed, temperature=temperature, sigma=sigma, method=method, weld=weld,
            manifold_weld=manifold_weld, manifold=manifold, fit=fit, orient=orient, candidates=candidates,
            remask_invalid=remask_invalid,
            face_grammar=face_grammar, early_stop=early_stop, top_k=top_k,
        )
        # Neither or both of region and faces: the native module's TypeError.
        box = None if region is None else _region(region)
        indices = None if faces is None else _face_list(faces)
        return _result(self._inner.inpaint(_mesh_source(mesh), k, options, region=box, faces=indices, **run))

    def complete(
        self,
        source: Source,
        keep: MeshSource,
        faces: int,
        *,
        steps: Optional[int] = None,
        seed: int = 0,
        temperature: Optional[float] = None,
        sigma: Optional[float] = None,
        method: str = "hybrid",
        up: str = "y",
        weld: Optional[int] = None,
        manifold_weld: Optional[bool] = None,
        manifold: Optional[bool] = None,
        fit: Optional[float] = None,
        orient: Optional[bool] = None,
        candidates: Optional[int] = None,
        remask_invalid: Optional[bool] = None,
        face_grammar: Optional[bool] = None,
        early_stop: Optional[bool] = None,
        top_k: int = 0,
        max_input_faces: int = _tssr.DEFAULT_MAX_FACES,
        progress: Optional[Callable[[int, int], Any]] = None,
    ) -> Mesh:
        """Complete a partial mesh: generate ``faces`` new faces that, with ``keep`` (kept face for
        face), fit ``source`` (``tssr generate --keep``; docs/method.md §5.3).

        Args:
            source: the whole shape as :meth:`generate` takes it: a point cloud with normals (a
                scan; a path or a ``(P, 6)`` array), or a mesh (standing for its surface: a dense
                sample of it).
            keep: the partial mesh to keep, in the same coordinates as ``source``: a path, a
                ``(vertices, faces)`` pair, or an object with ``.vertices`` and ``.faces``.
            faces: K, the new faces (the model's limit, :attr:`max_faces`, counts the kept faces too).
            steps, seed, temperature, sigma, method, up, weld, manifold_weld, manifold, fit, orient, candidates,
            remask_invalid, face_grammar, early_stop, top_k, max_input_faces, progress: as :meth:`generate`
                (``max_input_faces`` applies to both meshes).

        Returns:
            The mesh: ``keep``'s faces first, exactly as it had them (without unreferenced
            vertices), then the new faces, with the metadata of :meth:`inpaint`. The same seed gives
            the same file as ``tssr generate --keep --seed``.

        Raises:
            ValueError: (:class:`InvalidInputError`) a point cloud without normals, kept and new
                faces beyond the model's limit, ``method="released"``, and what :meth:`generate`
                refuses.
            FileNotFoundError, OSError, KeyboardInterrupt, GenerationError: as :meth:`generate`.
        """
        run = _run_args(up, max_input_faces, progress)
        n = _face_count(faces, "faces")
        options = _options(
            steps=steps, seed=seed, temperature=temperature, sigma=sigma, method=method, weld=weld,
            manifold_weld=manifold_weld, manifold=manifold, fit=fit, orient=orient, candidates=candidates,
            remask_invalid=remask_invalid,
            face_grammar=face_grammar, early_stop=early_stop, top_k=top_k,
        )
        return _result(self._inner.complete(_source(source), _mesh_source(keep, "keep"), n, options, **run))


def load(checkpoint: Optional[PathLike] = None, device: str = "auto") -> Model:
    """Load a model for :meth:`Model.generate`.

    Args:
        checkpoint: a tssr checkpoint (inference or training ``.safetensors``) or the authors'
            released checkpoint folder; None (the default) is the built-in model, which ships inside
            the package.
        device: ``"auto"`` (CUDA when this build has it and a device answers, else the CPU),
            ``"cpu"``, ``"cuda"`` or ``"cuda:N"``.

    Raises:
        FileNotFoundError: no such checkpoint.
        CheckpointError: the file is not a checkpoint tssr can load.
        DeviceError: the device is not available.
        ValueError: an unknown device name.
    """
    if not isinstance(device, str):
        raise TypeError(f"device must be a string, got {_describe(device)}")
    return Model(_tssr.load(None if checkpoint is None else _path(checkpoint, "checkpoint"), device))


# --- the mesh tools --------------------------------------------------------------------------------


def tokenize(vertices: Any, faces: Any, bins: int, *, up: str = "y", normalize: bool = True) -> np.ndarray:
    """Mesh → Meshtron tokens (``tssr tokenize``): normalise (unless ``normalize=False``), quantise to
    ``bins`` bins per axis, clean, sort. Returns ``(F', 9) uint32``, one face per row (F' ≤ F:
    degenerate and repeated faces are dropped)."""
    return _tssr.tokenize(_vertices(vertices), _faces(faces), _int(bins, "bins", 0, _U32_MAX), up, bool(normalize))


def detokenize(tokens: Any, bins: int, *, weld: int = 0) -> Mesh:
    """Tokens (``(F, 9)`` or flat ``(9F,)`` integers) → the mesh in the normalised frame, z up
    (``tssr detokenize``): faces with a non-coordinate id are dropped; ``weld`` merges vertices within
    that many bins first."""
    a = np.asarray(tokens)
    if a.size == 0:
        a = a.reshape(0).astype(np.uint32)
    if a.dtype.kind not in "iu":
        raise InvalidInputError(f"tokens must be an array of integers, got dtype {a.dtype}")
    if not (a.ndim == 1 or (a.ndim == 2 and a.shape[1] == 9)):
        raise InvalidInputError(f"tokens must have shape (F, 9) or (9F,), got {a.shape}")
    if a.size and (int(a.min()) < 0 or int(a.max()) > _U32_MAX):
        raise InvalidInputError("tokens must be in 0..2**32")
    flat = np.ascontiguousarray(a.reshape(-1), dtype=np.uint32)
    v, f = _tssr.detokenize(flat, _int(bins, "bins", 0, _U32_MAX), _int(weld, "weld", 0, _U32_MAX))
    return Mesh(v, f)


def sample_points(
    mesh: MeshSource, points: int, *, seed: int = 0, fps: bool = False, oversample: int = 4
) -> np.ndarray:
    """Area-uniform surface samples with face normals (``tssr sample``): a ``(points, 6) float32``
    array of ``x y z nx ny nz``. With ``fps``, farthest-point samples of ``oversample`` × as many."""
    v, f = _mesh_arrays(mesh)
    return _tssr.sample_points(
        v, f, _int(points, "points"), _int(seed, "seed", 0, _U64_MAX), bool(fps), _int(oversample, "oversample")
    )


def metrics(
    pred: MeshSource, gt: MeshSource, *, points: int = 10_000, tau: float = 0.02, seed: int = 0
) -> Dict[str, float]:
    """Surface metrics of ``pred`` against the ground truth ``gt`` (``tssr metrics``), in the frame
    where gt's bounding box is centred with longest side 2: ``hd`` (Hausdorff), ``cd_l1``, ``cd_l2``
    (×10³), ``nc`` (normal consistency), ``f1`` (F1 at ``tau``) and ``facing`` (NC with the sign
    kept, −1 to 1: a face turned away from gt's counts against), over ``points`` samples each."""
    pv, pf = _mesh_arrays(pred, "pred")
    gv, gf = _mesh_arrays(gt, "gt")
    return _tssr.metrics(pv, pf, gv, gf, _int(points, "points"), _float(tau, "tau"), _int(seed, "seed", 0, _U64_MAX))


def shapes(
    count: int,
    *,
    seed: int = 0,
    families: Optional[Sequence[str]] = None,
    min_faces: int = 12,
    max_faces: int = 800,
    yaw: str = "free",
    up: str = "y",
    out: Optional[PathLike] = None,
) -> List[Mesh]:
    """Seeded procedural low-poly shapes (``tssr shapes``): ``count`` meshes of ``min_faces`` to
    ``max_faces`` faces from ``families`` (all of :data:`SHAPE_FAMILIES` when None), turned about the
    up axis by ``yaw`` (``"none"``, ``"quarter"`` or ``"free"``), ``up`` ``"y"`` or ``"z"``. Each
    mesh's metadata has ``family``, ``seed`` and ``params``. With ``out``, also writes the OBJ files
    and ``manifest.json`` there, the same files as ``tssr shapes --out``."""
    if isinstance(families, str):
        families = [f for f in families.split(",") if f]
    made = _tssr.shapes(
        _int(count, "count"),
        _int(seed, "seed", 0, _U64_MAX),
        list(families or []),
        _int(min_faces, "min_faces"),
        _int(max_faces, "max_faces"),
        yaw,
        up,
        None if out is None else _path(out, "out"),
    )
    return [Mesh(v, f, {"family": fam, "seed": s, "params": json.loads(p)}) for v, f, fam, s, p in made]
