"""Type stubs of the Rust extension module ``vehpose._vehpose`` (re-exported by ``vehpose``)."""

from os import PathLike
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_Progress = Union[None, bool, Callable[[int, int], Any]]
_Array = npt.ArrayLike

__version__: str
JOINTS: int
__all__ = [
    "VehposeError",
    "__version__",
    "JOINTS",
    "SceneSet",
    "SampleSet",
    "Batches",
    "Run",
    "open_scenes",
    "write_scenes",
    "synth",
    "segment",
    "joint_names",
    "box_corners",
    "build_real_set",
    "import_womd",
    "import_av2",
    "import_waymo_v2",
    "import_skelmo",
    "import_mrt",
    "import_bvh",
    "open_samples",
    "load_run",
    "train",
    "backends",
    "pose_errors",
    "metric_report",
]

class VehposeError(Exception):
    """An error of the vehpose library, with the message the command line prints."""

@final
class SceneSet:
    """A scene set on disk; ``len``, indexing (negative too) and iteration give scene dicts."""

    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Dict[str, Any]]: ...
    def __getitem__(self, i: int, /) -> Dict[str, Any]:
        """Scene ``i``: ``id``, ``source``, ``split``, ``timestamps_us`` ``[T]`` (int64),
        ``pedestrians`` (``ids``, ``joints`` ``[P, T, 15, 3]``), ``vehicles`` and
        ``box_tracks`` (``ids``, ``categories``, ``boxes`` ``[K, T, 7]``); NaN where absent."""
    @property
    def ids(self) -> List[str]: ...
    @property
    def skeleton(self) -> str: ...
    @property
    def path(self) -> Path: ...
    def manifest(self) -> Dict[str, Any]: ...

@final
class SampleSet:
    """The samples of one condition and split, normalised as the networks see them."""

    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Dict[str, Any]]: ...
    def __getitem__(self, i: int, /) -> Dict[str, Any]:
        """``poses`` ``[N_p, T, 15, 3]``, ``corners`` ``[K, T, 8, 3]`` (float32), ``offset``
        ``[3]`` (world = normalised + offset), ``scene``, ``start``, ``pedestrians``,
        ``vehicles``; synthetic samples also ``vehicle_effect`` ``[N_p, T_out, 3]`` (the
        pelvis with minus without the vehicles, m) and ``effect_causes`` (vehicle id or None
        per pedestrian)."""
    def batch(self, indices: Sequence[int]) -> Dict[str, np.ndarray]:
        """``poses`` ``[B, N_p, T, 15, 3]``, ``corners`` ``[B, K, T, 8, 3]``, ``offsets`` ``[B, 3]``."""
    def batches(
        self,
        batch_size: int,
        shuffle: bool = False,
        seed: int = 0,
        drop_last: bool = False,
        progress: _Progress = None,
    ) -> Batches: ...
    @property
    def condition(self) -> Tuple[int, int]: ...
    @property
    def split(self) -> str: ...
    @property
    def frames(self) -> int: ...
    @property
    def t_in(self) -> int: ...
    @property
    def t_out(self) -> int: ...
    @property
    def fps(self) -> float: ...
    @property
    def protocol(self) -> str: ...
    @property
    def horizons(self) -> List[int]: ...
    @property
    def skeleton(self) -> str: ...
    @property
    def path(self) -> Path: ...
    def index_json(self) -> Dict[str, Any]: ...
    def window_store(self) -> Dict[str, Any]:
        """The memory-mapped window store as read-only numpy views (no copy), and how each
        sample refers to it."""

@final
class Batches:
    """An iterator over the batches of a ``SampleSet``."""

    def __iter__(self) -> Batches: ...
    def __next__(self) -> Dict[str, np.ndarray]: ...
    def __len__(self) -> int: ...

@final
class Run:
    """A trained run and its network on a backend."""

    def predict(
        self, pedestrians: _Array, vehicles: Optional[_Array] = None, progress: _Progress = None
    ) -> np.ndarray:
        """Forecast ``[W, N_p, T_out, 15, 3]`` from windows ``[W, N_p, T_in, 15, 3]`` and box
        corners ``[W, K, T_in, 8, 3]``, world coordinates (as ``vehpose predict``)."""
    def predict_scenes(
        self, scenes: _Path, frame: Optional[int] = None, progress: _Progress = None
    ) -> Dict[str, Any]:
        """``forecasts`` ``[W, N_p, T_out, 15, 3]``, ``sources``, ``skipped``."""
    def evaluate(
        self,
        samples: SampleSet,
        horizons: Optional[Sequence[int]] = None,
        reliance: bool = True,
        batch_size: int = 64,
        progress: _Progress = None,
    ) -> Dict[str, Any]:
        """The report ``vehpose eval`` writes, plus its ``markdown``."""
    @property
    def variant(self) -> str: ...
    @property
    def condition(self) -> Tuple[int, int]: ...
    @property
    def fps(self) -> float: ...
    @property
    def t_in(self) -> int: ...
    @property
    def t_out(self) -> int: ...
    @property
    def skeleton(self) -> str: ...
    @property
    def samples(self) -> Path: ...
    @property
    def path(self) -> Path: ...
    @property
    def checkpoint(self) -> str: ...
    @property
    def backend(self) -> str: ...
    def spec(self) -> Dict[str, Any]: ...

def open_scenes(path: _Path, verify: bool = True) -> SceneSet: ...
def write_scenes(
    path: _Path,
    scenes: List[Dict[str, Any]],
    skeleton: str = "mrt",
    overwrite: bool = False,
    scenes_per_shard: int = 16,
) -> SceneSet: ...
def synth(
    out: _Path,
    config: Optional[Dict[str, Any]] = None,
    skeleton: str = "mrt",
    overwrite: bool = False,
) -> Tuple[SceneSet, Dict[str, int]]: ...
def segment(
    scenes: _Path,
    out: _Path,
    protocol: str = "paper",
    stride: Optional[int] = None,
    group_radius: Optional[float] = None,
    vehicle_radius: Optional[float] = None,
    max_peds: Optional[int] = None,
    max_vehicles: Optional[int] = None,
    split: Tuple[float, float] = ...,
    split_seed: int = 0,
    overwrite: bool = False,
    counts_only: bool = False,
    verify: bool = True,
) -> Dict[str, Any]: ...
def build_real_set(
    real: _Path, out: _Path, overwrite: bool = False
) -> Dict[str, Any]: ...
def open_samples(
    path: _Path, condition: Tuple[int, int] = ..., split: str = "test"
) -> SampleSet: ...
def train(
    samples: _Path,
    out: _Path,
    variant: str = "full",
    condition: Tuple[int, int] = ...,
    config: Optional[_Path] = None,
    preset: Optional[str] = None,
    epochs: Optional[int] = None,
    seed: Optional[int] = None,
    overwrite: bool = False,
    backend: str = "flex",
    progress: _Progress = None,
) -> Run: ...
def load_run(path: _Path, last: bool = False, backend: str = "flex") -> Run: ...
def backends() -> List[str]: ...
def joint_names(skeleton: str = "mrt") -> List[str]: ...
def box_corners(boxes: _Array) -> np.ndarray: ...
def import_womd(inputs: Sequence[_Path], out: _Path, overwrite: bool = False) -> SceneSet: ...
def import_av2(logs: Sequence[_Path], out: _Path, overwrite: bool = False) -> SceneSet: ...
def import_waymo_v2(
    roots: Sequence[_Path], out: _Path, skeletons: Optional[_Path] = None, overwrite: bool = False
) -> SceneSet: ...
def import_skelmo(
    motion: _Path,
    smpl_model: _Path,
    waymo_v2: _Path,
    out: _Path,
    fps: int = 10,
    betas: str = "zero",
    overwrite: bool = False,
) -> SceneSet: ...
def import_mrt(
    inputs: Sequence[_Path], out: _Path, fps: float, unit_scale: float = 1.0, overwrite: bool = False
) -> SceneSet: ...
def import_bvh(
    inputs: Sequence[_Path],
    out: _Path,
    one_scene: Optional[str] = None,
    unit_scale: Optional[float] = None,
    z_up: bool = False,
    overwrite: bool = False,
) -> SceneSet: ...
def pose_errors(pred: _Array, truth: _Array, frames: Sequence[int]) -> np.ndarray: ...
def metric_report(
    pred: _Array, truth: _Array, frames: Sequence[int], fps: float
) -> Dict[str, Any]: ...
