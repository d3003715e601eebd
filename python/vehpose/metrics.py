"""The paper's metrics (§4.1), computed by the same Rust code as ``vehpose eval``.

``pred`` and ``truth`` are forecasts ``[B, P, T_out, 15, 3]`` (``[P, T_out, 15, 3]`` and
``[T_out, 15, 3]`` are one sample); ``frames`` are 1-based forecast frames. The values are
computed in float32, the precision of the networks' forecasts, and summed in float64.

* JPE: mean over joints of the distance between forecast and true joint;
* APE: the same after moving both poses' roots (pelvis) to the origin;
* FDE: distance between forecast and true root.

Each is the mean over a sample's persons, then over the samples.
"""

from __future__ import annotations

from typing import Any, Dict, Sequence

import numpy as np

from . import _vehpose

__all__ = ["jpe", "ape", "fde", "errors", "report"]


def _batch(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 3:
        a = a[None, None]
    elif a.ndim == 4:
        a = a[None]
    elif a.ndim != 5:
        raise ValueError(f"{name}: shape {a.shape}, expected [B, P, T_out, 15, 3]")
    return a


def errors(pred: Any, truth: Any, frames: Sequence[int]) -> np.ndarray:
    """Per-sample (JPE, APE, FDE) ``[B, len(frames), 3]`` in the input's unit."""
    return _vehpose.pose_errors(_batch(pred, "pred"), _batch(truth, "truth"), list(frames))


def jpe(pred: Any, truth: Any, frames: Sequence[int]) -> np.ndarray:
    """Joint position error at each frame, ``[len(frames)]``, in the input's unit."""
    mean: np.ndarray = errors(pred, truth, frames)[:, :, 0].mean(axis=0)
    return mean


def ape(pred: Any, truth: Any, frames: Sequence[int]) -> np.ndarray:
    """Aligned (root-relative) position error at each frame, in the input's unit."""
    mean: np.ndarray = errors(pred, truth, frames)[:, :, 1].mean(axis=0)
    return mean


def fde(pred: Any, truth: Any, frames: Sequence[int]) -> np.ndarray:
    """Final (root) displacement error at each frame, in the input's unit."""
    mean: np.ndarray = errors(pred, truth, frames)[:, :, 2].mean(axis=0)
    return mean


def report(pred: Any, truth: Any, frames: Sequence[int], fps: float) -> Dict[str, Any]:
    """The metric report of ``vehpose eval`` (inputs in metres, values in millimetres):
    ``samples``, per-horizon ``horizons`` (``frame``, ``seconds``, ``jpe``, ``ape``, ``fde``)
    and their means in ``overall``."""
    return _vehpose.metric_report(
        _batch(pred, "pred"), _batch(truth, "truth"), list(frames), float(fps)
    )
