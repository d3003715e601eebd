//! The paper's metrics (§4.1: JPE, APE, FDE) on numpy arrays, computed by the same code
//! as `vehpose eval` (`vehpose_data::metrics`).

use numpy::{PyArrayDyn, PyReadonlyArrayDyn};
use pyo3::prelude::*;
use vehpose_data::metrics::{MetricAccumulator, sample_errors};
use vehpose_data::skeleton::NUM_JOINTS;

use crate::arrays::{array, as_f64, check_shape, values};
use crate::errors::{bad_argument, to_py, to_python};

/// `pred` and `truth` `[B, P, T_out, 15, 3]` of the same shape, finite, as float32 values
/// (the precision of the networks' forecasts), and the checked horizons.
fn inputs(
    pred: &PyReadonlyArrayDyn<'_, f64>,
    truth: &PyReadonlyArrayDyn<'_, f64>,
    frames: &[usize],
) -> PyResult<(Vec<usize>, Vec<f32>, Vec<f32>)> {
    let layout = "[B, P, T_out, 15, 3]";
    let fixed = [(3, NUM_JOINTS), (4, 3)];
    let shape = check_shape(pred, "pred", layout, 5, &fixed)?;
    let truth_shape = check_shape(truth, "truth", layout, 5, &fixed)?;
    if shape != truth_shape {
        return Err(bad_argument(
            "truth",
            format!("shape {truth_shape:?}, but pred is {shape:?}"),
        ));
    }
    if shape[1] == 0 {
        return Err(bad_argument("pred", "no person (P = 0)"));
    }
    let t_out = shape[2];
    if let Some(h) = frames.iter().find(|&&h| h == 0 || h > t_out) {
        return Err(bad_argument(
            "frames",
            format!("frame {h} is outside the {t_out} forecast frames (1-based)"),
        ));
    }
    let f32s = |a: &PyReadonlyArrayDyn<'_, f64>, name: &str| -> PyResult<Vec<f32>> {
        let v = values(a);
        match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(bad_argument(
                name,
                format!("non-finite value at flat index {i}"),
            )),
            None => Ok(v.into_iter().map(|x| x as f32).collect()),
        }
    };
    Ok((shape, f32s(pred, "pred")?, f32s(truth, "truth")?))
}

/// Per-sample (JPE, APE, FDE) `[B, len(frames), 3]` in the input's unit, at the 1-based
/// forecast `frames`: each the mean over the sample's persons (and joints for JPE, APE).
#[pyfunction]
pub fn pose_errors<'py>(
    py: Python<'py>,
    pred: &Bound<'py, PyAny>,
    truth: &Bound<'py, PyAny>,
    frames: Vec<usize>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (pred, truth) = (as_f64(pred, "pred")?, as_f64(truth, "truth")?);
    let (shape, pred, truth) = inputs(&pred, &truth, &frames)?;
    let (b, p, t_out) = (shape[0], shape[1], shape[2]);
    let per = p * t_out * NUM_JOINTS * 3;
    let out = py.detach(|| {
        let mut out = Vec::with_capacity(b * frames.len() * 3);
        for i in 0..b {
            let at = i * per..(i + 1) * per;
            let e = sample_errors(&pred[at.clone()], &truth[at], p, t_out, &frames);
            out.extend(e.iter().flatten());
        }
        out
    });
    array(py, out, &[b, frames.len(), 3])
}

/// The report `vehpose eval` gives for a forecast (metres in, millimetres out): per horizon
/// frame and overall JPE, APE and FDE, over the `B` samples at `fps`.
#[pyfunction]
pub fn metric_report<'py>(
    py: Python<'py>,
    pred: &Bound<'py, PyAny>,
    truth: &Bound<'py, PyAny>,
    frames: Vec<usize>,
    fps: f64,
) -> PyResult<Bound<'py, PyAny>> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(bad_argument("fps", format!("{fps} is not a frame rate")));
    }
    let (pred, truth) = (as_f64(pred, "pred")?, as_f64(truth, "truth")?);
    let (shape, pred, truth) = inputs(&pred, &truth, &frames)?;
    let (b, p, t_out) = (shape[0], shape[1], shape[2]);
    let per = p * t_out * NUM_JOINTS * 3;
    let report = py
        .detach(|| {
            let mut acc = MetricAccumulator::new(&frames, t_out, fps)?;
            for i in 0..b {
                let at = i * per..(i + 1) * per;
                acc.add(&pred[at.clone()], &truth[at], p)?;
            }
            Ok::<_, vehpose_data::Error>(acc.report())
        })
        .map_err(to_py)?;
    to_python(py, &report)
}
