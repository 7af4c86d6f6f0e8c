"""Type stub of the native module ``tssr._tssr`` (crates/python/src). Use the package ``tssr``:
it checks arguments and wraps these functions; they take C-contiguous float32 / uint32 arrays."""

from typing import Callable, Dict, List, Optional, Tuple, Union, final

import numpy as np
import numpy.typing as npt

# Defaults written `...` are Rust-side (the same values as the package's wrappers show).

__all__ = [
    "__version__",
    "DEFAULT_MAX_FACES",
    "MAX_STEPS",
    "MAX_WELD",
    "MAX_CANDIDATES",
    "BUILTIN_NAME",
    "Model",
    "SamplerOptions",
    "load",
    "read_mesh",
    "read_points",
    "write_mesh",
    "tokenize",
    "detokenize",
    "sample_points",
    "metrics",
    "shapes",
    "shape_families",
    "set_matmul_precision",
    "matmul_precision",
    "_panic_for_tests",
]
__version__: str
DEFAULT_MAX_FACES: int
MAX_STEPS: int
MAX_WELD: int
MAX_CANDIDATES: int
BUILTIN_NAME: str

_F32 = npt.NDArray[np.float32]
_U32 = npt.NDArray[np.uint32]
# A model input: a path, (vertices, faces), or (P, 6) points with normals.
_Source = Union[str, Tuple[_F32, _U32], _F32]
_Mesh = Union[str, Tuple[_F32, _U32]]
_Progress = Optional[Callable[[int, int], object]]
_Result = Tuple[Tuple[_F32, _U32], _U32, Dict[str, object]]

@final
class SamplerOptions:
    def __new__(
        cls,
        *,
        steps: Optional[int] = None,
        sigma: Optional[float] = None,
        temperature: Optional[float] = None,
        method: str = ...,
        remask_invalid: Optional[bool] = None,
        face_grammar: Optional[bool] = None,
        early_stop: Optional[bool] = None,
        top_k: int = 0,
        weld: Optional[int] = None,
        manifold_weld: Optional[bool] = None,
        manifold: Optional[bool] = None,
        fit: Optional[float] = None,
        orient: Optional[bool] = None,
        candidates: Optional[int] = None,
        turn: Optional[str] = None,
        seed: int = 0,
    ) -> SamplerOptions: ...

@final
class Model:
    @property
    def name(self) -> str: ...
    @property
    def device(self) -> str: ...
    @property
    def max_faces(self) -> int: ...
    @property
    def trained_steps(self) -> Optional[int]: ...
    def config_json(self) -> str: ...
    def generate(
        self,
        source: _Source,
        faces: int,
        options: SamplerOptions,
        *,
        up: str = ...,
        max_input_faces: int = ...,
        progress: _Progress = None,
    ) -> _Result: ...
    def inpaint(
        self,
        source: _Mesh,
        new_faces: int,
        options: SamplerOptions,
        *,
        region: Optional[List[float]] = None,
        faces: Optional[List[int]] = None,
        up: str = ...,
        max_input_faces: int = ...,
        progress: _Progress = None,
    ) -> _Result: ...
    def complete(
        self,
        source: _Source,
        keep: _Mesh,
        faces: int,
        options: SamplerOptions,
        *,
        up: str = ...,
        max_input_faces: int = ...,
        progress: _Progress = None,
    ) -> _Result: ...

def load(checkpoint: Optional[str] = None, device: str = ...) -> Model: ...
def read_mesh(path: str, max_faces: int = ...) -> Tuple[_F32, _U32]: ...
def read_points(path: str) -> _F32: ...
def write_mesh(path: str, vertices: _F32, faces: _U32) -> None: ...
def tokenize(vertices: _F32, faces: _U32, bins: int, up: str = ..., normalize: bool = True) -> _U32: ...
def detokenize(tokens: _U32, bins: int, weld: int = 0) -> Tuple[_F32, _U32]: ...
def sample_points(
    vertices: _F32, faces: _U32, points: int, seed: int = 0, fps: bool = False, oversample: int = 4
) -> _F32: ...
def metrics(
    pred_vertices: _F32,
    pred_faces: _U32,
    gt_vertices: _F32,
    gt_faces: _U32,
    points: int = 10000,
    tau: float = 0.02,
    seed: int = 0,
) -> Dict[str, float]: ...
def shapes(
    count: int,
    seed: int = 0,
    families: List[str] = ...,
    min_faces: int = 12,
    max_faces: int = 800,
    yaw: str = ...,
    up: str = ...,
    out: Optional[str] = None,
) -> List[Tuple[_F32, _U32, str, int, str]]: ...
def shape_families() -> List[str]: ...
def set_matmul_precision(name: str) -> None: ...
def matmul_precision() -> str: ...
def _panic_for_tests(message: str) -> None: ...
