//! vehpose-viewer: the interactive 3D viewer of forecasts (SPEC §8, the paper's Figure 5
//! made explorable). A three.js page, bundled from the npm registry into the crate at build
//! time, shows one sample at a time: ground truth, each model's forecast, the faded observed
//! history and the vehicles' boxes, with play / pause, a time slider, orbit and zoom,
//! toggles, sample stepping and the sample's errors.
//!
//! The same page is either served on localhost by [`ViewerServer`] (samples fetched as the
//! user steps to them) or written with every sample inline as one self-contained HTML file
//! by [`write_html`]. [`browser`] drives headless Chromium to take a screenshot of it.

pub mod browser;
mod server;

pub use server::{ServerStopper, ViewerServer};

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use vehpose_data::forecast::{ForecastScene, PairRisk, PoseTrack, RISK_COLOUR, Rgb, TRUTH_COLOUR};
use vehpose_data::metrics::MetricAccumulator;

/// The bundled viewer script (three.js, OrbitControls and `web/src/main.js`), made by
/// `build.rs` with esbuild.
pub const VIEWER_JS: &str = include_str!(concat!(env!("OUT_DIR"), "/viewer.js"));

/// Where the build installed the viewer's npm packages (empty when the bundle came from
/// `VEHPOSE_VIEWER_JS`); the browser tests take playwright-core from there.
#[doc(hidden)]
pub const NODE_MODULES: &str = env!("VEHPOSE_VIEWER_NODE_MODULES");

/// The page around the script; `/*VEHPOSE_DATA*/` and `/*VEHPOSE_JS*/` are filled in.
const TEMPLATE: &str = include_str!("../web/index.html");
const DATA_MARK: &str = "/*VEHPOSE_DATA*/";
const JS_MARK: &str = "/*VEHPOSE_JS*/";

/// Identifies the JSON the page reads, so an old page never misreads new data.
pub const FORMAT: &str = "vehpose-viewer/1";

/// Errors of the viewer crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scenes cannot be shown together, or hold values that are not numbers.
    #[error("viewer data: {0}")]
    Invalid(String),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The server could not listen on the address.
    #[error("cannot serve the viewer on {addr}: {message}")]
    Bind { addr: String, message: String },
    /// Headless Chromium failed or the page did not finish.
    #[error("browser: {0}")]
    Browser(String),
    /// A data-crate error (metrics, atomic writes).
    #[error(transparent)]
    Data(#[from] vehpose_data::Error),
}

/// Result alias of the viewer crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A drawn layer: its name in the legend and its colour (`#rrggbb`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Layer {
    pub name: String,
    pub color: String,
}

/// One model's errors on one sample, millimetres, at every future frame (index 0 is the
/// first forecast frame): JPE, APE and FDE as defined in SPEC §7.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleErrors {
    pub model: String,
    pub jpe_mm: Vec<f64>,
    pub ape_mm: Vec<f64>,
    pub fde_mm: Vec<f64>,
}

/// What the sample list shows of each sample before it is loaded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleSummary {
    /// The sample's index in its split.
    pub index: usize,
    pub title: String,
    /// One row per model, in the order of [`ViewerMeta::models`].
    pub errors: Vec<SampleErrors>,
}

/// Everything about the set but the poses: the page's `api/index.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewerMeta {
    pub format: String,
    pub title: String,
    pub split: String,
    /// e.g. `N_p=1, K=2`.
    pub condition: String,
    pub fps: f64,
    pub t_in: usize,
    pub t_out: usize,
    /// 1-based future frames of the protocol's horizons (the paper: 0.2 / 0.6 / 1.0 s).
    pub horizons: Vec<usize>,
    /// Skeleton bones as joint-index pairs (SPEC §1 joint order).
    pub bones: Vec<[usize; 2]>,
    /// Box edges and faces as corner-index tuples (SPEC §1 corner order).
    pub box_edges: Vec<[usize; 2]>,
    pub box_faces: Vec<[usize; 4]>,
    pub truth: Layer,
    /// Baseline first, ours last, as in Figure 5.
    pub models: Vec<Layer>,
    pub samples: Vec<SampleSummary>,
    /// The colour of flagged pedestrian–vehicle pairs, where a sample has risks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub risk_color: Option<String>,
}

/// A pose track for the page: `[T][15][3]` metres.
pub type Track = Vec<[[f64; 3]; 15]>;

/// One sample's geometry: the page's `api/sample/K.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewerSample {
    pub index: usize,
    pub title: String,
    /// `[P]` tracks of `t_in` frames.
    pub observed: Vec<Track>,
    /// `[P]` tracks of `t_out` frames.
    pub truth: Vec<Track>,
    /// `[M][P]` tracks of `t_out` frames, models in the order of [`ViewerMeta::models`].
    pub forecasts: Vec<Vec<Track>>,
    /// `[K][T][8][3]` box corners over the whole window.
    pub vehicles: Vec<Vec<[[f64; 3]; 8]>>,
    /// Pedestrian–vehicle risks of the forecast (stream samples; indices into the tracks
    /// and `vehicles`): the flagged vehicles are drawn in the risk colour, each closest
    /// point marked.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub risks: Vec<PairRisk>,
}

/// The data of one viewer page.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewerSet {
    pub meta: ViewerMeta,
    pub samples: Vec<ViewerSample>,
}

/// The six faces of a box in the SPEC §1 corner order (bottom, top, then the sides).
const BOX_FACES: [[usize; 4]; 6] = [
    [0, 1, 2, 3],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

/// Names and context of a viewer set that the scenes do not carry.
#[derive(Debug, Clone, PartialEq)]
pub struct SetInfo {
    pub title: String,
    pub split: String,
    pub condition: String,
}

impl ViewerSet {
    /// Builds the page data from forecast scenes (the ones `vehpose viz` draws), with
    /// `indices[i]` the split index of `scenes[i]`. Every scene must show the same models
    /// over the same window; values are rounded to 0.1 mm to keep the page small.
    pub fn from_scenes(info: SetInfo, scenes: &[ForecastScene], indices: &[usize]) -> Result<Self> {
        let first = scenes
            .first()
            .ok_or_else(|| Error::Invalid("no samples to show".into()))?;
        if indices.len() != scenes.len() {
            return Err(Error::Invalid(format!(
                "{} scenes but {} sample indices",
                scenes.len(),
                indices.len()
            )));
        }
        let t_in = first.observed.first().map_or(0, Vec::len);
        let t_out = first.truth.first().map_or(0, Vec::len);
        if t_in == 0 || t_out == 0 {
            return Err(Error::Invalid(format!(
                "sample {}: a window needs observed and future frames",
                indices[0]
            )));
        }
        let models: Vec<Layer> = first
            .forecasts
            .iter()
            .map(|(name, c, _)| Layer {
                name: name.clone(),
                color: hex(c),
            })
            .collect();
        let mut summaries = Vec::with_capacity(scenes.len());
        let mut samples = Vec::with_capacity(scenes.len());
        for (scene, &index) in scenes.iter().zip(indices) {
            check_scene(index, scene, first, &models, t_in, t_out)?;
            summaries.push(SampleSummary {
                index,
                title: scene.title.clone(),
                errors: sample_errors(scene, t_out)?,
            });
            samples.push(viewer_sample(index, scene));
        }
        let mut meta = set_meta(info, first, t_in, t_out, models, summaries);
        if scenes.iter().any(|s| !s.risks.is_empty()) {
            meta.risk_color = Some(hex(&RISK_COLOUR));
        }
        Ok(Self { meta, samples })
    }

    /// The page with every sample inline: works from a file, offline.
    pub fn page(&self) -> Result<String> {
        page_with(Some(self))
    }
}

/// Checks that sample `index` can be shown with the `first`: the same `models` and frame
/// rate, `t_in` observed and `t_out` future frames of the same persons, finite vehicles.
fn check_scene(
    index: usize,
    scene: &ForecastScene,
    first: &ForecastScene,
    models: &[Layer],
    t_in: usize,
    t_out: usize,
) -> Result<()> {
    let names: Vec<&str> = scene.forecasts.iter().map(|f| f.0.as_str()).collect();
    if names != models.iter().map(|m| m.name.as_str()).collect::<Vec<_>>() {
        return Err(Error::Invalid(format!(
            "sample {index}: models {names:?} differ from the first sample's"
        )));
    }
    if scene.fps != first.fps {
        return Err(Error::Invalid(format!(
            "sample {index}: {} Hz, the first sample has {} Hz",
            scene.fps, first.fps
        )));
    }
    if scene.skeleton != first.skeleton {
        return Err(Error::Invalid(format!(
            "sample {index}: poses in the {} skeleton, the first sample's are in the {} (one \
             page draws one skeleton)",
            scene.skeleton, first.skeleton
        )));
    }
    check_tracks(index, "observed", &scene.observed, t_in, None)?;
    let persons = scene.observed.len();
    check_tracks(index, "ground truth", &scene.truth, t_out, Some(persons))?;
    for (name, _, tracks) in &scene.forecasts {
        check_tracks(index, name, tracks, t_out, Some(persons))?;
    }
    for (k, v) in scene.vehicles.iter().enumerate() {
        if v.is_empty() || v.iter().flatten().flatten().any(|x| !x.is_finite()) {
            return Err(Error::Invalid(format!(
                "sample {index}: vehicle {k} has no frames or a value that is not a number"
            )));
        }
    }
    for r in &scene.risks {
        let finite = r
            .point
            .iter()
            .chain([&r.distance_m, &r.time_s])
            .all(|x| x.is_finite());
        if r.pedestrian >= persons || r.vehicle >= scene.vehicles.len() || !finite {
            return Err(Error::Invalid(format!(
                "sample {index}: a risk of pedestrian {} and vehicle {} ({} pedestrians, {} \
                 vehicles), or with a value that is not a number",
                r.pedestrian,
                r.vehicle,
                persons,
                scene.vehicles.len()
            )));
        }
    }
    Ok(())
}

/// Each model's JPE, APE and FDE (mm, to 0.1 mm) at every one of the `t_out` future frames.
fn sample_errors(scene: &ForecastScene, t_out: usize) -> Result<Vec<SampleErrors>> {
    let future: Vec<usize> = (1..=t_out).collect();
    let persons = scene.observed.len();
    let truth = flat(&scene.truth);
    let mut errors = Vec::with_capacity(scene.forecasts.len());
    for (name, _, tracks) in &scene.forecasts {
        let mut acc = MetricAccumulator::new(&future, t_out, scene.fps)?;
        acc.add(&flat(tracks), &truth, persons)?;
        let r = acc.report();
        errors.push(SampleErrors {
            model: name.clone(),
            jpe_mm: r.horizons.iter().map(|h| round(h.jpe, 10.0)).collect(),
            ape_mm: r.horizons.iter().map(|h| round(h.ape, 10.0)).collect(),
            fde_mm: r.horizons.iter().map(|h| round(h.fde, 10.0)).collect(),
        });
    }
    Ok(errors)
}

/// The drawn tracks of sample `index`, rounded to 0.1 mm.
fn viewer_sample(index: usize, scene: &ForecastScene) -> ViewerSample {
    ViewerSample {
        index,
        title: scene.title.clone(),
        observed: scene.observed.iter().map(round_track).collect(),
        truth: scene.truth.iter().map(round_track).collect(),
        forecasts: scene
            .forecasts
            .iter()
            .map(|(_, _, tr)| tr.iter().map(round_track).collect())
            .collect(),
        vehicles: scene
            .vehicles
            .iter()
            .map(|v| {
                v.iter()
                    .map(|c| c.map(|p| p.map(|x| round(x, 1e4))))
                    .collect()
            })
            .collect(),
        risks: scene.risks.clone(),
    }
}

/// The set's description for the page: names, window and horizons (those within `t_out`)
/// from `first`, the skeleton and box topology, the layers and the per-sample errors.
fn set_meta(
    info: SetInfo,
    first: &ForecastScene,
    t_in: usize,
    t_out: usize,
    models: Vec<Layer>,
    samples: Vec<SampleSummary>,
) -> ViewerMeta {
    let horizons = first
        .horizons
        .iter()
        .copied()
        .filter(|&h| (1..=t_out).contains(&h))
        .collect();
    ViewerMeta {
        format: FORMAT.into(),
        title: info.title,
        split: info.split,
        condition: info.condition,
        fps: first.fps,
        t_in,
        t_out,
        horizons,
        bones: first
            .skeleton
            .bones()
            .iter()
            .map(|&(a, b)| [a, b])
            .collect(),
        box_edges: vehpose_data::BOX_EDGES
            .iter()
            .map(|&(a, b)| [a, b])
            .collect(),
        box_faces: BOX_FACES.to_vec(),
        truth: Layer {
            name: "ground truth".into(),
            color: hex(&TRUTH_COLOUR),
        },
        models,
        samples,
        risk_color: None,
    }
}

/// The page that fetches its samples from the server it came from.
pub fn served_page() -> String {
    // Without inline data nothing can fail.
    page_with(None).unwrap_or_default()
}

fn page_with(set: Option<&ViewerSet>) -> Result<String> {
    let (head, rest) = TEMPLATE
        .split_once(DATA_MARK)
        .expect("the template has a data mark");
    let (middle, tail) = rest
        .split_once(JS_MARK)
        .expect("the template has a script mark");
    let data = match set {
        Some(s) => script_json(s)?,
        None => String::new(),
    };
    let mut out = String::with_capacity(head.len() + data.len() + VIEWER_JS.len() + 64);
    out.push_str(head);
    out.push_str(&data);
    out.push_str(middle);
    out.push_str(VIEWER_JS);
    out.push_str(tail);
    Ok(out)
}

/// JSON that can stand inside a `<script>` element: every `<` escaped, so no string in it
/// (a title, say) can close the element.
pub fn script_json<T: Serialize>(value: &T) -> Result<String> {
    let json = serde_json::to_string(value).map_err(|e| Error::Invalid(e.to_string()))?;
    Ok(json.replace('<', "\\u003c"))
}

/// Writes the self-contained page to `path` atomically (never a half-written file).
pub fn write_html(set: &ViewerSet, path: &Path) -> Result<()> {
    let page = set.page()?;
    vehpose_data::staging::write_file_atomic(path, page.as_bytes())?;
    Ok(())
}

fn check_tracks(
    index: usize,
    what: &str,
    tracks: &[PoseTrack],
    frames: usize,
    persons: Option<usize>,
) -> Result<()> {
    if let Some(p) = persons
        && tracks.len() != p
    {
        return Err(Error::Invalid(format!(
            "sample {index}: {what} has {} persons, the observed window {p}",
            tracks.len()
        )));
    }
    if tracks.is_empty() {
        return Err(Error::Invalid(format!(
            "sample {index}: {what} has no persons"
        )));
    }
    for (p, t) in tracks.iter().enumerate() {
        if t.len() != frames {
            return Err(Error::Invalid(format!(
                "sample {index}: {what} person {p} has {} frames, expected {frames}",
                t.len()
            )));
        }
        if let Some(f) = t
            .iter()
            .position(|pose| pose.iter().flatten().any(|v| !v.is_finite()))
        {
            return Err(Error::Invalid(format!(
                "sample {index}: {what} person {p} frame {f} holds a value that is not a number"
            )));
        }
    }
    Ok(())
}

fn flat(tracks: &[PoseTrack]) -> Vec<f32> {
    tracks
        .iter()
        .flatten()
        .flatten()
        .flatten()
        .map(|&v| v as f32)
        .collect()
}

fn round(v: f64, scale: f64) -> f64 {
    (v * scale).round() / scale
}

fn round_track(t: &PoseTrack) -> Track {
    t.iter()
        .map(|pose| pose.map(|p| p.map(|x| round(x, 1e4))))
        .collect()
}

fn hex(c: &Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}
