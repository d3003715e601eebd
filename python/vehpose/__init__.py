"""vehpose: vehicle-conditioned 3D pedestrian pose forecasting, from Python.

The Rust library behind the ``vehpose`` command line, over numpy arrays:

* scene sets: :func:`open_scenes`, :func:`write_scenes`, :func:`synth`, the importers
  (:func:`import_womd`, :func:`import_av2`, :func:`import_waymo_v2`, :func:`import_skelmo`,
  :func:`import_mrt`, :func:`import_bvh`);
* sample sets: :func:`segment`, :func:`open_samples`; the real evaluation set:
  :func:`build_real_set` (never trained on; ``Run.evaluate`` scores a run there);
* trained runs: :func:`train`, :func:`load_run`, then ``Run.predict`` / ``Run.predict_scenes`` /
  ``Run.evaluate``;
* the paper's metrics: :mod:`vehpose.metrics`.

Poses are ``[..., 15, 3]`` arrays in metres, world frame z up, joints in the SPEC §1 order
(:func:`joint_names`); vehicles are boxes ``[..., 7]`` (centre x y z, length, width, height,
heading) or their corners ``[..., 8, 3]`` (:func:`box_corners`). Errors of the library are
:class:`VehposeError` with the messages the command line prints.
"""

from . import metrics
from ._vehpose import (
    JOINTS,
    Batches,
    Run,
    SampleSet,
    SceneSet,
    VehposeError,
    __version__,
    backends,
    box_corners,
    build_real_set,
    import_av2,
    import_bvh,
    import_mrt,
    import_skelmo,
    import_waymo_v2,
    import_womd,
    joint_names,
    load_run,
    open_samples,
    open_scenes,
    segment,
    synth,
    train,
    write_scenes,
)

__all__ = [
    "JOINTS",
    "Batches",
    "Run",
    "SampleSet",
    "SceneSet",
    "VehposeError",
    "__version__",
    "backends",
    "box_corners",
    "build_real_set",
    "import_av2",
    "import_bvh",
    "import_mrt",
    "import_skelmo",
    "import_waymo_v2",
    "import_womd",
    "joint_names",
    "load_run",
    "metrics",
    "open_samples",
    "open_scenes",
    "segment",
    "synth",
    "train",
    "write_scenes",
]
