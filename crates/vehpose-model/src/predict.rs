//! `vehpose predict` as a library call: the observed windows of a JSON file or a scene set,
//! checked against the run's condition, forecast in world coordinates.

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::eval::{Forecast, ObservedWindow, forecast};
use crate::run::{RunSpec, load_run_model};
use crate::scene_forecast::{WindowSource, scene_windows};

/// What `vehpose predict` writes: one forecast per observed window.
#[derive(Debug, Serialize, Deserialize)]
pub struct PredictOutput {
    /// The run that forecast.
    pub run: PathBuf,
    /// Its variant's name.
    pub variant: String,
    /// Frame rate of the forecasts (Hz).
    pub fps: f64,
    /// Forecast frames after the last observed one.
    pub frames: usize,
    /// One forecast per input window: `[P][T_out][15][3]`, world coordinates.
    pub forecasts: Vec<Forecast>,
    /// With a scene set as input: where each window came from (same order).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<WindowSource>,
}

/// The windows `vehpose predict` reads: `{"windows": [...]}` or a bare list.
#[derive(Deserialize)]
#[serde(untagged)]
enum WindowsFile {
    Wrapped { windows: Vec<ObservedWindow> },
    Bare(Vec<ObservedWindow>),
}

/// The observed windows of `input` for the run `spec`, their sources, and one line per
/// scene skipped: a scene set (a folder) is cut as the run's samples were, ending at `frame`
/// ([`scene_windows`]); a file is read as JSON windows in world coordinates.
pub fn read_windows(
    input: &Path,
    spec: &RunSpec,
    frame: Option<i64>,
) -> Result<(Vec<ObservedWindow>, Vec<WindowSource>, Vec<String>)> {
    if input.is_dir() {
        let cut = scene_windows(input, spec, frame)?;
        return Ok((cut.windows, cut.sources, cut.skipped));
    }
    let text = std::fs::read_to_string(input).map_err(|e| Error::io(input, e))?;
    match serde_json::from_str::<WindowsFile>(&text) {
        Ok(WindowsFile::Wrapped { windows }) | Ok(WindowsFile::Bare(windows)) => {
            Ok((windows, Vec::new(), Vec::new()))
        }
        Err(e) => Err(Error::input(
            input,
            "windows",
            format!(
                "not a list of observed windows ({e}); each window needs \"pedestrians\" \
                 [P][T_in][15][3] and optional \"vehicles\" [K][T_in][8][3]"
            ),
        )),
    }
}

/// Refuses windows whose shape is not the run's condition: the network was trained on
/// groups of N_p pedestrians with K vehicles; other shapes would be forecast without a
/// word, and a window of 1 000 pedestrians filled the memory.
pub fn check_condition(
    windows: &[ObservedWindow],
    spec: &RunSpec,
    run: &Path,
    input: &Path,
) -> Result<()> {
    let c = spec.condition;
    match windows
        .iter()
        .enumerate()
        .find(|(_, w)| w.pedestrians.len() != c.np || w.vehicles.len() != c.k)
    {
        Some((i, w)) => Err(Error::input(
            input,
            format!("window {i}"),
            format!(
                "has {} pedestrian(s) and {} vehicle(s); the run {} was trained on N_p = {}, \
                 K = {} (use a run of that condition, or give windows of its shape)",
                w.pedestrians.len(),
                w.vehicles.len(),
                run.display(),
                c.np,
                c.k
            ),
        )),
        None => Ok(()),
    }
}

/// Forecasts the windows of `input` with the run at `run` (its best checkpoint, or the last
/// with `last`). Returns the output and the skipped scenes' lines.
pub fn predict(
    run: &Path,
    input: &Path,
    frame: Option<i64>,
    last: bool,
    device: &Device,
) -> Result<(PredictOutput, Vec<String>)> {
    let spec = RunSpec::load(run)?;
    let (windows, sources, skipped) = read_windows(input, &spec, frame)?;
    check_condition(&windows, &spec, run, input)?;
    let model = load_run_model(run, last, device)?;
    let forecasts = forecast(&model, &windows, input, device)?;
    let out = PredictOutput {
        run: run.to_path_buf(),
        variant: spec.model.variant.name().into(),
        fps: spec.protocol.fps,
        frames: spec.model.t_out,
        forecasts,
        sources,
    };
    Ok((out, skipped))
}
