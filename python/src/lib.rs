//! `vehpose._vehpose`: the Rust core of the `vehpose` Python package (PyO3).
//!
//! Scene sets, sample sets, importers, segmentation, trained runs and the metrics, over
//! numpy arrays. The pure-Python layer in `vehpose/` adds batching, progress bars and the
//! `vehpose.metrics` namespace; everything numeric happens here, with the GIL released.

use pyo3::prelude::*;

mod arrays;
mod errors;
mod metrics;
mod progress;
mod run;
mod samples;
mod scenes;

pub use errors::VehposeError;

/// The extension module.
#[pymodule]
fn _vehpose(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("VehposeError", m.py().get_type::<VehposeError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("JOINTS", vehpose_data::skeleton::NUM_JOINTS)?;
    m.add_class::<scenes::PySceneSet>()?;
    m.add_class::<samples::PySampleSet>()?;
    m.add_class::<samples::PyBatches>()?;
    m.add_class::<run::PyRun>()?;
    m.add_function(wrap_pyfunction!(scenes::open_scenes, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::write_scenes, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::synth, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::segment, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::build_real_set, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::joint_names, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::box_corners, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::import_womd, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::import_av2, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::import_waymo_v2, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::import_skelmo, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::import_mrt, m)?)?;
    m.add_function(wrap_pyfunction!(scenes::import_bvh, m)?)?;
    m.add_function(wrap_pyfunction!(samples::open_samples, m)?)?;
    m.add_function(wrap_pyfunction!(run::load_run, m)?)?;
    m.add_function(wrap_pyfunction!(run::train, m)?)?;
    m.add_function(wrap_pyfunction!(run::backends, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::pose_errors, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::metric_report, m)?)?;
    Ok(())
}

// Python allocates objects at 16-byte alignment: a class holding more-aligned values must box
// them (as `Run` does), or its fields would be read from misaligned addresses.
const _: () = {
    assert!(std::mem::align_of::<scenes::PySceneSet>() <= 16);
    assert!(std::mem::align_of::<samples::PySampleSet>() <= 16);
    assert!(std::mem::align_of::<samples::PyBatches>() <= 16);
    assert!(std::mem::align_of::<run::PyRun>() <= 16);
};
