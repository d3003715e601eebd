//! A trained run from Python (`vehpose.load_run`): its network on the chosen backend,
//! forecasting numpy windows in world coordinates (as `vehpose predict`) and evaluating
//! sample sets (as `vehpose eval`).

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use vehpose_data::geometry::NUM_CORNERS;
use vehpose_data::skeleton::NUM_JOINTS;
use vehpose_model::eval::{ObservedWindow, forecast};
use vehpose_model::experiments::{EvalOptions, evaluate_set};
use vehpose_model::model::VehPoseModel;
use vehpose_model::predict::{check_condition, read_windows};
use vehpose_model::run::{
    EpochRecord, Preset, SessionOptions, SpecOverrides, TrainObserver, train_new_run,
};
use vehpose_model::run::{RunSpec, load_run_model};
use vehpose_model::{Backend, Variant};

use crate::arrays::{array, as_f64, check_shape, points, values};
use crate::errors::{bad_argument, to_py, to_python};
use crate::progress::Progress;
use crate::samples::PySampleSet;

/// Windows forecast per call of the network code (between progress reports).
const CHUNK: usize = 256;

/// What the errors of `Run.predict` name as the input.
const ARRAYS: &str = "predict(pedestrians, vehicles)";

/// A trained run: `run.toml`, its checkpoint's weights, and the device they are on.
#[pyclass(module = "vehpose._vehpose", name = "Run", frozen)]
pub struct PyRun {
    /// Boxed: the network holds 64-byte-aligned values, and Python allocates its objects at
    /// 16 bytes.
    inner: Box<LoadedRun>,
}

/// What a [`PyRun`] holds.
struct LoadedRun {
    path: PathBuf,
    spec: RunSpec,
    model: VehPoseModel,
    device: Device,
    backend: Backend,
    last: bool,
}

/// Loads the run at `path` (its best checkpoint on validation, or the last with `last`) on
/// `backend` (`"flex"`, or `"tch"`, `"wgpu"`, `"cuda"` where the package was built with
/// them).
#[pyfunction]
#[pyo3(signature = (path, last = false, backend = "flex"))]
pub fn load_run(py: Python<'_>, path: PathBuf, last: bool, backend: &str) -> PyResult<PyRun> {
    let backend = parse_backend(backend)?;
    let device = backend.inference_device().map_err(to_py)?;
    let (spec, model) = py
        .detach(|| {
            let spec = RunSpec::load(&path)?;
            let model = load_run_model(&path, last, &device)?;
            Ok::<_, vehpose_model::error::Error>((spec, model))
        })
        .map_err(to_py)?;
    Ok(PyRun {
        inner: Box::new(LoadedRun {
            path,
            spec,
            model,
            device,
            backend,
            last,
        }),
    })
}

/// Trains a new run at `out` on the samples at `samples` (the CLI's `vehpose train`): the
/// network `variant` for `condition`, from `preset` (`paper`, `small`, `tiny`; default the
/// paper's) with a TOML `config` file's `[model]`/`[train]` on top, then `epochs` and
/// `seed`. Returns the trained run (best checkpoint). Each epoch is logged through Python's
/// `logging` (logger `vehpose`); `progress` counts epochs as in `Run.predict`.
#[pyfunction]
#[pyo3(signature = (
    samples, out, variant = "full", condition = (1, 2), config = None, preset = None,
    epochs = None, seed = None, overwrite = false, backend = "flex", progress = None
))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    samples: PathBuf,
    out: PathBuf,
    variant: &str,
    condition: (usize, usize),
    config: Option<PathBuf>,
    preset: Option<&str>,
    epochs: Option<usize>,
    seed: Option<u64>,
    overwrite: bool,
    backend: &str,
    progress: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyRun> {
    let variant = Variant::from_name(variant).ok_or_else(|| {
        let names: Vec<&str> = Variant::ALL.iter().map(|v| v.name()).collect();
        bad_argument(
            "variant",
            format!("{variant:?} is not a variant ({})", names.join(", ")),
        )
    })?;
    let preset = preset
        .map(|p| {
            serde_json::from_value::<Preset>(serde_json::Value::String(p.into())).map_err(|_| {
                bad_argument(
                    "preset",
                    format!("{p:?} is not a preset (paper, small, tiny)"),
                )
            })
        })
        .transpose()?;
    let overrides = SpecOverrides {
        preset,
        epochs,
        seed,
        ..SpecOverrides::default()
    };
    let device = parse_backend(backend)?.training_device().map_err(to_py)?;
    let condition = crate::errors::condition(condition)?;
    let spec = py
        .detach(|| RunSpec::resolve(&samples, condition, variant, config.as_deref(), &overrides))
        .map_err(to_py)?;
    let mut observer = EpochLog {
        progress: Progress::new(py, progress, spec.train.epochs, "epochs")?,
        failure: None,
    };
    py.detach(|| {
        train_new_run(
            &out,
            &spec,
            overwrite,
            &device,
            &SessionOptions::default(),
            &mut observer,
        )
    })
    .map_err(to_py)?;
    observer.progress.finish(py)?;
    if let Some(e) = observer.failure {
        return Err(e);
    }
    load_run(py, out, false, backend)
}

/// Reports finished epochs to Python (logging and progress) from the training thread.
struct EpochLog {
    progress: Progress,
    /// The first error a Python callback raised (raised when training is over).
    failure: Option<PyErr>,
}

impl TrainObserver for EpochLog {
    fn epoch_done(&mut self, record: &EpochRecord, _history: &[EpochRecord]) {
        Python::attach(|py| {
            let logged = (|| {
                let logger = py
                    .import("logging")?
                    .call_method1("getLogger", ("vehpose",))?;
                let line = format!(
                    "epoch {}: training loss {:.4}, validation JPE {:.1} mm{} ({:.1} s)",
                    record.epoch,
                    record.train_loss,
                    record.validation_jpe,
                    if record.best { ", best so far" } else { "" },
                    record.seconds
                );
                logger.call_method1("info", (line,))?;
                self.progress.advance(py, 1)
            })();
            if let Err(e) = logged {
                self.failure.get_or_insert(e);
            }
        });
    }
}

/// A backend by name, or a `ValueError` listing them.
fn parse_backend(name: &str) -> PyResult<Backend> {
    Backend::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = Backend::ALL.iter().map(|b| b.name()).collect();
        bad_argument(
            "backend",
            format!("{name:?} is not a backend ({})", names.join(", ")),
        )
    })
}

/// The backends this build of the package has.
#[pyfunction]
pub fn backends() -> Vec<&'static str> {
    Backend::compiled_in().iter().map(|b| b.name()).collect()
}

impl LoadedRun {
    /// Forecasts `windows` (checked against the run's condition), stacked as
    /// `[W, N_p, T_out, 15, 3]`.
    /// The windows are forecast in chunks of [`CHUNK`], with the GIL released and progress
    /// reported after each.
    fn forecast_stacked<'py>(
        &self,
        py: Python<'py>,
        windows: &[ObservedWindow],
        source: &Path,
        progress: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        check_condition(windows, &self.spec, &self.path, source).map_err(to_py)?;
        let (np, t_out) = (self.spec.condition.np, self.spec.model.t_out);
        let mut out = Vec::with_capacity(windows.len() * np * t_out * NUM_JOINTS * 3);
        let mut bar = Progress::new(py, progress, windows.len(), "forecast")?;
        for (c, chunk) in windows.chunks(CHUNK).enumerate() {
            let forecasts = py
                .detach(|| forecast(&self.model, chunk, source, &self.device))
                .map_err(|e| to_py(renumber(e, c * CHUNK)))?;
            for f in &forecasts {
                out.extend(f.iter().flatten().flatten().flatten());
            }
            bar.advance(py, chunk.len())?;
        }
        bar.finish(py)?;
        array(py, out, &[windows.len(), np, t_out, NUM_JOINTS, 3])
    }
}

/// An error about window `i` of a chunk as one about window `offset + i` of the input.
fn renumber(e: vehpose_model::Error, offset: usize) -> vehpose_model::Error {
    use vehpose_model::Error;
    match e {
        Error::Input {
            path,
            record,
            message,
        } => {
            let record = match record.strip_prefix("window ").map(str::parse::<usize>) {
                Some(Ok(i)) => format!("window {}", offset + i),
                _ => record,
            };
            Error::Input {
                path,
                record,
                message,
            }
        }
        other => other,
    }
}

#[pymethods]
impl PyRun {
    /// Forecasts windows in world coordinates: `pedestrians` `[W, N_p, T_in, 15, 3]` and
    /// `vehicles` `[W, K, T_in, 8, 3]` (box corners, Waymo order; `None` for K = 0), metres,
    /// z up. Returns `[W, N_p, T_out, 15, 3]`, as `vehpose predict` writes them.
    /// `progress`: `True` for a tqdm bar (where tqdm is installed), or a callable
    /// `progress(done, total)` called as windows are forecast.
    #[pyo3(signature = (pedestrians, vehicles = None, progress = None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        pedestrians: &Bound<'py, PyAny>,
        vehicles: Option<&Bound<'py, PyAny>>,
        progress: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let pedestrians = as_f64(pedestrians, "pedestrians")?;
        let vehicles = vehicles.map(|v| as_f64(v, "vehicles")).transpose()?;
        let t_in = self.inner.spec.model.t_in;
        let c = self.inner.spec.condition;
        let layout = format!("[W, {}, {t_in}, 15, 3]", c.np);
        let fixed = [(2, t_in), (3, NUM_JOINTS), (4, 3)];
        let shape = check_shape(&pedestrians, "pedestrians", &layout, 5, &fixed)?;
        let (w, p) = (shape[0], shape[1]);
        let peds = values(&pedestrians);
        let (k, corners) = match &vehicles {
            Some(v) => {
                let layout = format!("[{w}, {}, {t_in}, 8, 3]", c.k);
                let fixed = [(0, w), (2, t_in), (3, NUM_CORNERS), (4, 3)];
                let shape = check_shape(v, "vehicles", &layout, 5, &fixed)?;
                (shape[1], values(v))
            }
            None => (0, Vec::new()),
        };
        let pose_len = t_in * NUM_JOINTS * 3;
        let box_len = t_in * NUM_CORNERS * 3;
        let windows: Vec<ObservedWindow> = (0..w)
            .map(|i| ObservedWindow {
                pedestrians: (0..p)
                    .map(|j| {
                        let at = (i * p + j) * pose_len;
                        points::<NUM_JOINTS>(&peds[at..at + pose_len]).collect()
                    })
                    .collect(),
                vehicles: (0..k)
                    .map(|j| {
                        let at = (i * k + j) * box_len;
                        points::<NUM_CORNERS>(&corners[at..at + box_len]).collect()
                    })
                    .collect(),
            })
            .collect();
        self.inner
            .forecast_stacked(py, &windows, Path::new(ARRAYS), progress)
    }

    /// Cuts the scene set at `scenes` into observed windows as the run's samples were
    /// (ending at the scene frame `frame`, or each scene's last) and forecasts them: a dict of
    /// `forecasts` `[W, N_p, T_out, 15, 3]` (world), `sources` (scene, frame, timestamp, ids
    /// per window) and `skipped` (a line per scene too short for a window).
    #[pyo3(signature = (scenes, frame = None, progress = None))]
    fn predict_scenes<'py>(
        &self,
        py: Python<'py>,
        scenes: PathBuf,
        frame: Option<i64>,
        progress: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (windows, sources, skipped) = py
            .detach(|| read_windows(&scenes, &self.inner.spec, frame))
            .map_err(to_py)?;
        let d = PyDict::new(py);
        d.set_item(
            "forecasts",
            self.inner
                .forecast_stacked(py, &windows, &scenes, progress)?,
        )?;
        d.set_item("sources", to_python(py, &sources)?)?;
        d.set_item("skipped", skipped)?;
        Ok(d)
    }

    /// Evaluates the network on every sample of `samples` (a `SampleSet`): JPE/APE/FDE per
    /// horizon beside zero and constant velocity, the risk flag, and with `reliance` the
    /// vehicle counterfactuals; the dict `vehpose eval` writes as JSON.
    /// `progress` as in `predict`, counting samples over the metrics' pass and the
    /// counterfactuals'.
    #[pyo3(signature = (samples, horizons = None, reliance = true, batch_size = 64, progress = None))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        samples: &PySampleSet,
        horizons: Option<Vec<usize>>,
        reliance: bool,
        batch_size: usize,
        progress: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if batch_size == 0 {
            return Err(bad_argument("batch_size", "must be at least 1"));
        }
        let opts = EvalOptions {
            last: self.inner.last,
            horizons,
            batch_size,
            reliance,
            ..EvalOptions::default()
        };
        let total = samples.set.len() * if reliance { 2 } else { 1 };
        let mut bar = Progress::new(py, progress, total, "evaluate")?;
        let mut failure: Option<PyErr> = None;
        let mut report = |done: usize, _total: usize| {
            Python::attach(|py| {
                let n = done - bar.done();
                if let Err(e) = bar.advance(py, n) {
                    failure.get_or_insert(e);
                }
            })
        };
        let file = py
            .detach(|| {
                evaluate_set(
                    &self.inner.path,
                    &self.inner.spec,
                    &self.inner.model,
                    &samples.set,
                    &opts,
                    &self.inner.device,
                    &mut report,
                )
            })
            .map_err(to_py)?;
        bar.finish(py)?;
        if let Some(e) = failure {
            return Err(e);
        }
        let d = to_python(py, &file)?;
        d.set_item("markdown", file.markdown())?;
        Ok(d)
    }

    /// The variant (`tbiformer`, `full`, `paper`, ...).
    #[getter]
    fn variant(&self) -> &'static str {
        self.inner.spec.model.variant.name()
    }

    /// `(N_p, K)` trained on.
    #[getter]
    fn condition(&self) -> (usize, usize) {
        (self.inner.spec.condition.np, self.inner.spec.condition.k)
    }

    /// Frame rate of the forecasts (Hz).
    #[getter]
    fn fps(&self) -> f64 {
        self.inner.spec.protocol.fps
    }

    /// Observed frames T_in.
    #[getter]
    fn t_in(&self) -> usize {
        self.inner.spec.model.t_in
    }

    /// Forecast frames T_out.
    #[getter]
    fn t_out(&self) -> usize {
        self.inner.spec.model.t_out
    }

    /// The joint layout the network was trained on.
    #[getter]
    fn skeleton(&self) -> &'static str {
        self.inner.spec.model.skeleton.name()
    }

    /// The sample folder the run was trained on.
    #[getter]
    fn samples(&self) -> PathBuf {
        self.inner.spec.samples.clone()
    }

    /// The run's folder.
    #[getter]
    fn path(&self) -> PathBuf {
        self.inner.path.clone()
    }

    /// `"best"` or `"last"`.
    #[getter]
    fn checkpoint(&self) -> &'static str {
        if self.inner.last { "last" } else { "best" }
    }

    /// The backend the network runs on.
    #[getter]
    fn backend(&self) -> &'static str {
        self.inner.backend.name()
    }

    /// `run.toml` as a dict.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.spec)
    }

    fn __repr__(&self) -> String {
        format!(
            "Run({:?}, {}, condition ({}, {}), {} checkpoint, {})",
            self.inner.path.display().to_string(),
            self.inner.spec.model.variant.name(),
            self.inner.spec.condition.np,
            self.inner.spec.condition.k,
            self.checkpoint(),
            self.inner.backend.name()
        )
    }
}
