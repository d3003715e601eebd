//! Scene sets (SPEC §3) from Python: open and index them, write them from numpy arrays,
//! generate synthetic ones, import real logs, and segment them into sample sets (paper
//! §2.2).

use std::path::PathBuf;

use numpy::{PyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyKeyError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use vehpose_data::format::{OpenOptions, SceneSet, WriteOptions};
use vehpose_data::geometry::{NUM_CORNERS, VehicleBox};
use vehpose_data::import::bvh::{self, BvhOptions};
use vehpose_data::import::mrt::{self, MrtOptions};
use vehpose_data::import::skelmo::{self, BetasChoice, MotionFps, SkelmoOptions};
use vehpose_data::import::{Import, av2, files_in, waymo_v2, womd, write_import};
use vehpose_data::protocol::SegmentConfig;
use vehpose_data::samples::BOX_VALUES;
use vehpose_data::scene::{BoxTrack, PedestrianTrack, Scene, VehicleTrack};
use vehpose_data::segment::{SegmentSetOptions, segment_set};
use vehpose_data::skeleton::{NUM_JOINTS, Pose};
use vehpose_data::synth::{SynthConfig, generate_set};

use crate::arrays::{array, as_f64, check_shape, points, values};
use crate::errors::{self, bad_argument, from_python, to_py, to_python};

/// A scene set on disk (`vehpose.open_scenes`): `len`, indexing (negative too) and
/// iteration give scenes as dicts of numpy arrays.
#[pyclass(module = "vehpose._vehpose", name = "SceneSet", frozen)]
pub struct PySceneSet {
    pub(crate) set: SceneSet,
}

#[pymethods]
impl PySceneSet {
    fn __len__(&self) -> usize {
        self.set.len()
    }

    /// The scenes in order, each read as it is reached.
    fn __iter__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        crate::arrays::lazy_items(slf.as_any(), slf.get().set.len())
    }

    /// Scene `i` as a dict: `id`, `source`, `split`, `timestamps_us` `[T]`, and
    /// `pedestrians` (`ids`, `joints` `[P, T, 15, 3]`), `vehicles` and `box_tracks` (`ids`,
    /// `categories`, `boxes` `[K, T, 7]`); NaN where an agent is absent.
    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyDict>> {
        let n = self.set.len() as isize;
        let at = if i < 0 { i + n } else { i };
        if !(0..n).contains(&at) {
            return Err(PyIndexError::new_err(format!(
                "scene {i} of a set of {n} scenes"
            )));
        }
        let scene = py
            .detach(|| self.set.read_scene(at as usize))
            .map_err(to_py)?;
        scene_to_dict(py, &scene)
    }

    /// The scenes' ids, in order.
    #[getter]
    fn ids(&self) -> Vec<String> {
        self.set.scene_ids().map(str::to_owned).collect()
    }

    /// The joint layout of the poses (`"mrt"` or `"skelmo"`).
    #[getter]
    fn skeleton(&self) -> &'static str {
        self.set.skeleton().name()
    }

    /// The folder.
    #[getter]
    fn path(&self) -> PathBuf {
        self.set.dir().to_path_buf()
    }

    /// The manifest (`manifest.json`) as a dict.
    fn manifest<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.set.manifest())
    }

    fn __repr__(&self) -> String {
        format!(
            "SceneSet({:?}, {} scenes, skeleton {})",
            self.set.dir().display().to_string(),
            self.set.len(),
            self.set.skeleton().name()
        )
    }
}

/// Opens the scene set at `path`, checking its manifest (and, with `verify`, the files'
/// hashes).
#[pyfunction]
#[pyo3(signature = (path, verify = true))]
pub fn open_scenes(py: Python<'_>, path: PathBuf, verify: bool) -> PyResult<PySceneSet> {
    let opts = OpenOptions {
        verify_hash: verify,
    };
    let set = py
        .detach(|| SceneSet::open_with(&path, &opts))
        .map_err(to_py)?;
    Ok(PySceneSet { set })
}

/// A scene as the dict [`PySceneSet::__getitem__`] describes.
fn scene_to_dict<'py>(py: Python<'py>, s: &Scene) -> PyResult<Bound<'py, PyDict>> {
    let t = s.num_frames();
    let d = PyDict::new(py);
    d.set_item("id", &s.id)?;
    d.set_item("source", &s.source)?;
    d.set_item("split", s.split.map(|x| x.as_str()))?;
    d.set_item("timestamps_us", array(py, s.timestamps_us.clone(), &[t])?)?;
    let mut joints = Vec::with_capacity(s.pedestrians.len() * t * NUM_JOINTS * 3);
    for p in &s.pedestrians {
        for pose in &p.poses {
            match pose {
                Some(pose) => joints.extend(pose.iter().flatten()),
                None => joints.extend([f64::NAN; NUM_JOINTS * 3]),
            }
        }
    }
    let peds = PyDict::new(py);
    let ids: Vec<&str> = s.pedestrians.iter().map(|p| p.id.as_str()).collect();
    peds.set_item("ids", ids)?;
    peds.set_item(
        "joints",
        array(py, joints, &[s.pedestrians.len(), t, NUM_JOINTS, 3])?,
    )?;
    d.set_item("pedestrians", peds)?;
    let vehicles = s.vehicles.iter().map(|v| (&v.id, &v.category, &v.boxes));
    d.set_item("vehicles", boxes_to_dict(py, vehicles, t)?)?;
    let others = s.box_tracks.iter().map(|v| (&v.id, &v.category, &v.boxes));
    d.set_item("box_tracks", boxes_to_dict(py, others, t)?)?;
    Ok(d)
}

/// Box tracks as `ids`, `categories` and `boxes` `[K, T, 7]` (NaN where absent).
fn boxes_to_dict<'py, 'a>(
    py: Python<'py>,
    tracks: impl ExactSizeIterator<Item = (&'a String, &'a Option<String>, &'a Vec<Option<VehicleBox>>)>,
    t: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let k = tracks.len();
    let (mut ids, mut categories) = (Vec::with_capacity(k), Vec::with_capacity(k));
    let mut boxes = Vec::with_capacity(k * t * BOX_VALUES);
    for (id, category, track) in tracks {
        ids.push(id.as_str());
        categories.push(category.as_deref());
        for b in track {
            match b {
                Some(b) => boxes.extend(box_values(b)),
                None => boxes.extend([f64::NAN; BOX_VALUES]),
            }
        }
    }
    let d = PyDict::new(py);
    d.set_item("ids", ids)?;
    d.set_item("categories", categories)?;
    d.set_item("boxes", array(py, boxes, &[k, t, BOX_VALUES])?)?;
    Ok(d)
}

fn box_values(b: &VehicleBox) -> [f64; BOX_VALUES] {
    let [x, y, z] = b.center;
    [x, y, z, b.length, b.width, b.height, b.heading]
}

/// An item of a dict, with an error naming the scene and the key.
fn item<'py>(d: &Bound<'py, PyDict>, key: &str, at: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?
        .ok_or_else(|| PyKeyError::new_err(format!("{at}: no {key:?}")))
}

/// The dict `value` of the Python scene `at`.
fn as_dict<'py>(value: &Bound<'py, PyAny>, at: &str) -> PyResult<Bound<'py, PyDict>> {
    value
        .cast::<PyDict>()
        .cloned()
        .map_err(|_| PyTypeError::new_err(format!("{at}: expected a dict")))
}

/// Strings of a list (`None` where `optional` allows it).
fn strings(value: &Bound<'_, PyAny>, at: &str) -> PyResult<Vec<Option<String>>> {
    value
        .extract::<Vec<Option<String>>>()
        .map_err(|_| PyTypeError::new_err(format!("{at}: expected a list of strings")))
}

/// Whether a frame's values are all NaN (absent), all finite (present), or neither.
fn presence(values: &[f64], at: impl Fn() -> String) -> PyResult<bool> {
    if values.iter().all(|v| v.is_nan()) {
        return Ok(false);
    }
    if values.iter().all(|v| v.is_finite()) {
        return Ok(true);
    }
    Err(bad_argument(
        &at(),
        "mixes NaN (absent) with numbers, or holds an infinity",
    ))
}

/// Box tracks from `ids`, `categories` (optional) and `boxes` `[K, T, 7]` (as vehicle
/// tracks; the scene's other box tracks have the same fields).
fn boxes_from_dict(d: &Bound<'_, PyDict>, t: usize, at: &str) -> PyResult<Vec<VehicleTrack>> {
    let ids = strings(&item(d, "ids", at)?, &format!("{at} ids"))?;
    let categories = match d.get_item("categories")? {
        Some(c) if !c.is_none() => strings(&c, &format!("{at} categories"))?,
        _ => vec![None; ids.len()],
    };
    let boxes = as_f64(&item(d, "boxes", at)?, &format!("{at} boxes"))?;
    let k = ids.len();
    let layout = format!("[{k}, {t}, 7] (ids × timestamps)");
    check_shape(
        &boxes,
        &format!("{at} boxes"),
        &layout,
        3,
        &[(0, k), (1, t), (2, BOX_VALUES)],
    )?;
    if categories.len() != k {
        return Err(bad_argument(
            at,
            format!("{k} ids but {} categories", categories.len()),
        ));
    }
    let v = values(&boxes);
    let mut out = Vec::with_capacity(k);
    for (j, (id, category)) in ids.into_iter().zip(categories).enumerate() {
        let id = id.ok_or_else(|| bad_argument(at, format!("track {j} has no id")))?;
        let mut track = Vec::with_capacity(t);
        for f in 0..t {
            let b = &v[(j * t + f) * BOX_VALUES..(j * t + f + 1) * BOX_VALUES];
            let present = presence(b, || format!("{at} track {id:?} frame {f}"))?;
            track.push(present.then(|| VehicleBox {
                center: [b[0], b[1], b[2]],
                length: b[3],
                width: b[4],
                height: b[5],
                heading: b[6],
            }));
        }
        out.push(VehicleTrack {
            id,
            category,
            boxes: track,
        });
    }
    Ok(out)
}

/// A scene from the dict [`scene_to_dict`] makes (`box_tracks` optional), checked with
/// `Scene::validate`.
fn scene_from_dict(value: &Bound<'_, PyAny>, index: usize) -> PyResult<Scene> {
    let at = format!("scene {index}");
    let d = as_dict(value, &at)?;
    let id: String = item(&d, "id", &at)?.extract()?;
    let at = format!("scene {index} ({id:?})");
    let source = match d.get_item("source")? {
        Some(s) if !s.is_none() => s.extract()?,
        _ => "python".to_string(),
    };
    let split = match d.get_item("split")? {
        Some(s) if !s.is_none() => Some(errors::split(
            &format!("{at} split"),
            &s.extract::<String>()?,
        )?),
        _ => None,
    };
    let timestamps_us: Vec<i64> = item(&d, "timestamps_us", &at)?
        .call_method0("tolist")
        .or_else(|_| item(&d, "timestamps_us", &at))?
        .extract()
        .map_err(|_| PyTypeError::new_err(format!("{at}: timestamps_us must be integers")))?;
    let t = timestamps_us.len();
    let peds = as_dict(&item(&d, "pedestrians", &at)?, &format!("{at} pedestrians"))?;
    let ids = strings(&item(&peds, "ids", &at)?, &format!("{at} pedestrian ids"))?;
    let joints = as_f64(&item(&peds, "joints", &at)?, &format!("{at} joints"))?;
    let p = ids.len();
    let layout = format!("[{p}, {t}, 15, 3] (pedestrian ids × timestamps)");
    check_shape(
        &joints,
        &format!("{at} joints"),
        &layout,
        4,
        &[(0, p), (1, t), (2, NUM_JOINTS), (3, 3)],
    )?;
    let v = values(&joints);
    let mut pedestrians = Vec::with_capacity(p);
    for (j, id) in ids.into_iter().enumerate() {
        let id = id.ok_or_else(|| bad_argument(&at, format!("pedestrian {j} has no id")))?;
        let mut poses = Vec::with_capacity(t);
        for (f, pose) in
            points::<NUM_JOINTS>(&v[j * t * NUM_JOINTS * 3..(j + 1) * t * NUM_JOINTS * 3])
                .enumerate()
        {
            let flat: Vec<f64> = pose.iter().flatten().copied().collect();
            let present = presence(&flat, || format!("{at} pedestrian {id:?} frame {f}"))?;
            poses.push(present.then_some::<Pose>(pose));
        }
        pedestrians.push(PedestrianTrack { id, poses });
    }
    let vehicles = match d.get_item("vehicles")? {
        Some(v) if !v.is_none() => {
            boxes_from_dict(&as_dict(&v, &at)?, t, &format!("{at} vehicles"))?
        }
        _ => Vec::new(),
    };
    let box_tracks = match d.get_item("box_tracks")? {
        Some(v) if !v.is_none() => {
            boxes_from_dict(&as_dict(&v, &at)?, t, &format!("{at} box_tracks"))?
        }
        _ => Vec::new(),
    };
    let scene = Scene {
        id,
        source,
        split,
        timestamps_us,
        pedestrians,
        vehicles,
        box_tracks: box_tracks
            .into_iter()
            .map(|v| BoxTrack {
                id: v.id,
                category: v.category,
                boxes: v.boxes,
            })
            .collect(),
        interactions: Default::default(),
    };
    scene.validate().map_err(|e| bad_argument(&at, e))?;
    Ok(scene)
}

/// Writes `scenes` (dicts as `SceneSet[i]` gives them) as a scene set at `path` and
/// returns it opened.
#[pyfunction]
#[pyo3(signature = (path, scenes, skeleton = "mrt", overwrite = false, scenes_per_shard = 16))]
pub fn write_scenes(
    py: Python<'_>,
    path: PathBuf,
    scenes: &Bound<'_, PyList>,
    skeleton: &str,
    overwrite: bool,
    scenes_per_shard: usize,
) -> PyResult<PySceneSet> {
    if scenes_per_shard == 0 {
        return Err(bad_argument("scenes_per_shard", "must be at least 1"));
    }
    let opts = WriteOptions {
        scenes_per_shard,
        overwrite,
        skeleton: errors::skeleton(skeleton)?,
    };
    let scenes: Vec<Scene> = scenes
        .iter()
        .enumerate()
        .map(|(i, s)| scene_from_dict(&s, i))
        .collect::<PyResult<_>>()?;
    py.detach(|| vehpose_data::format::write_scenes(&path, &scenes, opts))
        .map_err(to_py)?;
    open_scenes(py, path, true)
}

/// Generates a synthetic scene set at `out` (the CLI's `vehpose synth`): `config` holds
/// `SynthConfig` fields (`scenes`, `seed`, `fps`, `duration_s`, ...), the rest keep their
/// defaults. Returns the set and its interaction statistics.
#[pyfunction]
#[pyo3(signature = (out, config = None, skeleton = "mrt", overwrite = false))]
pub fn synth<'py>(
    py: Python<'py>,
    out: PathBuf,
    config: Option<&Bound<'py, PyDict>>,
    skeleton: &str,
    overwrite: bool,
) -> PyResult<(PySceneSet, Bound<'py, PyAny>)> {
    let cfg: SynthConfig = match config {
        Some(c) => {
            check_fields(c, &SynthConfig::default(), "synth config")?;
            from_python(c.as_any(), "synth config")?
        }
        None => SynthConfig::default(),
    };
    let opts = WriteOptions {
        overwrite,
        skeleton: errors::skeleton(skeleton)?,
        ..WriteOptions::default()
    };
    let stats = py
        .detach(|| generate_set(&cfg, &out, opts))
        .map_err(to_py)?;
    Ok((open_scenes(py, out, true)?, to_python(py, &stats)?))
}

/// Refuses keys that are not fields of `T` (serde would ignore them: a typo would leave a
/// default in place without a word).
fn check_fields<T: serde::Serialize>(
    given: &Bound<'_, PyDict>,
    default: &T,
    what: &str,
) -> PyResult<()> {
    let known = serde_json::to_value(default).map_err(|e| bad_argument(what, e))?;
    let known = known
        .as_object()
        .map(|o| o.keys().cloned().collect::<Vec<_>>());
    let known = known.unwrap_or_default();
    for key in given.keys() {
        let key: String = key.extract()?;
        if !known.contains(&key) {
            return Err(bad_argument(
                what,
                format!("unknown field {key:?} (fields: {})", known.join(", ")),
            ));
        }
    }
    Ok(())
}

/// Segments the scene set at `scenes` into the sample sets of every condition at `out`
/// (paper §2.2; the CLI's `vehpose segment`). Returns the segmentation report as a dict,
/// with Table 1 as Markdown under `"table1"`.
#[pyfunction]
#[pyo3(signature = (
    scenes, out, protocol = "paper", stride = None, group_radius = None, vehicle_radius = None,
    max_peds = None, max_vehicles = None, split = (0.7, 0.15), split_seed = 0,
    overwrite = false, counts_only = false, verify = true
))]
#[allow(clippy::too_many_arguments)]
pub fn segment<'py>(
    py: Python<'py>,
    scenes: PathBuf,
    out: PathBuf,
    protocol: &str,
    stride: Option<usize>,
    group_radius: Option<f64>,
    vehicle_radius: Option<f64>,
    max_peds: Option<usize>,
    max_vehicles: Option<usize>,
    split: (f64, f64),
    split_seed: u64,
    overwrite: bool,
    counts_only: bool,
    verify: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let mut cfg = SegmentConfig::new(errors::protocol(protocol)?);
    cfg.stride = stride.unwrap_or(cfg.stride);
    cfg.group_radius = group_radius.unwrap_or(cfg.group_radius);
    cfg.vehicle_radius = vehicle_radius.unwrap_or(cfg.vehicle_radius);
    cfg.max_peds = max_peds.unwrap_or(cfg.max_peds);
    cfg.max_vehicles = max_vehicles.unwrap_or(cfg.max_vehicles);
    let opts = SegmentSetOptions {
        split_seed,
        split_fractions: [split.0, split.1],
        overwrite,
        counts_only,
        ..SegmentSetOptions::default()
    };
    let open = OpenOptions {
        verify_hash: verify,
    };
    let report = py
        .detach(|| {
            let set = SceneSet::open_with(&scenes, &open)?;
            segment_set(&set, &cfg, &out, &opts)
        })
        .map_err(to_py)?;
    let d = to_python(py, &report)?;
    d.set_item("table1", vehpose_data::report::table1_markdown(&report))?;
    Ok(d)
}

/// Builds the real evaluation set at `out` from the real logs and motion capture under
/// `real` (the CLI's `vehpose real-set`: import, lift, resample to 10 Hz, segment with
/// every sample in the test split). Returns the report (`real_set.json`) as a dict.
#[pyfunction]
#[pyo3(signature = (real, out, overwrite = false))]
pub fn build_real_set<'py>(
    py: Python<'py>,
    real: PathBuf,
    out: PathBuf,
    overwrite: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let opts = vehpose_data::real_set::RealSetOptions {
        overwrite,
        ..vehpose_data::real_set::RealSetOptions::new(real)
    };
    let report = py
        .detach(|| vehpose_data::real_set::build_real_set(&opts, &out))
        .map_err(to_py)?;
    to_python(py, &report)
}

/// The joint names of `skeleton`, in storage order.
#[pyfunction]
#[pyo3(signature = (skeleton = "mrt"))]
pub fn joint_names(skeleton: &str) -> PyResult<Vec<&'static str>> {
    Ok(errors::skeleton(skeleton)?.joint_names().to_vec())
}

/// The 8 corners `[..., 8, 3]` (Waymo order, SPEC §1) of boxes `[..., 7]` (centre x y z,
/// length, width, height, heading): what `Run.predict` takes as vehicles.
#[pyfunction]
pub fn box_corners<'py>(
    py: Python<'py>,
    boxes: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let boxes = as_f64(boxes, "boxes")?;
    let shape = boxes.shape().to_vec();
    if shape.last() != Some(&BOX_VALUES) {
        return Err(bad_argument(
            "boxes",
            format!("shape {shape:?}, expected [..., 7] (x, y, z, length, width, height, heading)"),
        ));
    }
    let v = values(&boxes);
    let mut out = Vec::with_capacity(v.len() / BOX_VALUES * NUM_CORNERS * 3);
    for b in v.chunks_exact(BOX_VALUES) {
        let vb = VehicleBox {
            center: [b[0], b[1], b[2]],
            length: b[3],
            width: b[4],
            height: b[5],
            heading: b[6],
        };
        out.extend(vb.corners().iter().flatten());
    }
    let mut dims = shape[..shape.len() - 1].to_vec();
    dims.extend([NUM_CORNERS, 3]);
    array(py, out, &dims)
}

/// Writes an import at `out`, logs its report through Python's `logging` (logger
/// `vehpose`), and returns the set opened.
fn finish_import(
    py: Python<'_>,
    imported: Import,
    out: PathBuf,
    overwrite: bool,
) -> PyResult<PySceneSet> {
    let report = imported.report.to_string();
    py.detach(|| write_import(&out, &imported, overwrite))
        .map_err(to_py)?;
    let logger = py
        .import("logging")?
        .call_method1("getLogger", ("vehpose",))?;
    logger.call_method1("info", (report.trim_end(),))?;
    open_scenes(py, out, true)
}

/// Every file under `inputs` (files or folders) ending in `suffix`.
fn expand(inputs: &[PathBuf], suffix: &str) -> PyResult<Vec<PathBuf>> {
    let mut out = Vec::new();
    for i in inputs {
        out.extend(files_in(i, suffix).map_err(to_py)?);
    }
    Ok(out)
}

/// Imports Waymo Open Motion scenarios (`.tfrecord` files or folders of them) into a scene
/// set at `out` (SPEC §4).
#[pyfunction]
#[pyo3(signature = (inputs, out, overwrite = false))]
pub fn import_womd(
    py: Python<'_>,
    inputs: Vec<PathBuf>,
    out: PathBuf,
    overwrite: bool,
) -> PyResult<PySceneSet> {
    let files = expand(&inputs, ".tfrecord")?;
    let imported = py.detach(|| womd::import(&files)).map_err(to_py)?;
    finish_import(py, imported, out, overwrite)
}

/// Imports Argoverse 2 sensor logs (folders) into a scene set at `out` (SPEC §4).
#[pyfunction]
#[pyo3(signature = (logs, out, overwrite = false))]
pub fn import_av2(
    py: Python<'_>,
    logs: Vec<PathBuf>,
    out: PathBuf,
    overwrite: bool,
) -> PyResult<PySceneSet> {
    let imported = py.detach(|| av2::import(&logs)).map_err(to_py)?;
    finish_import(py, imported, out, overwrite)
}

/// Imports Waymo Open Dataset v2 segments (dataset folders) into a scene set at `out`,
/// with the skeletons of an imported skelmo set joined where given (SPEC §4).
#[pyfunction]
#[pyo3(signature = (roots, out, skeletons = None, overwrite = false))]
pub fn import_waymo_v2(
    py: Python<'_>,
    roots: Vec<PathBuf>,
    out: PathBuf,
    skeletons: Option<PathBuf>,
    overwrite: bool,
) -> PyResult<PySceneSet> {
    let imported = py
        .detach(|| {
            let mut segments = Vec::new();
            for r in &roots {
                segments.extend(waymo_v2::find_segments(r)?);
            }
            waymo_v2::import(&segments, skeletons.as_deref())
        })
        .map_err(to_py)?;
    finish_import(py, imported, out, overwrite)
}

/// Imports the released Waymo-3DSkelMo motion (`final_10fps/` or `final_30fps/`), joined
/// with its Waymo v2 segments, into a scene set at `out` (the paper's data).
#[pyfunction]
#[pyo3(signature = (motion, smpl_model, waymo_v2, out, fps = 10, betas = "zero", overwrite = false))]
#[allow(clippy::too_many_arguments)]
pub fn import_skelmo(
    py: Python<'_>,
    motion: PathBuf,
    smpl_model: PathBuf,
    waymo_v2: PathBuf,
    out: PathBuf,
    fps: u32,
    betas: &str,
    overwrite: bool,
) -> PyResult<PySceneSet> {
    let opts = SkelmoOptions {
        fps: match fps {
            10 => MotionFps::Ten,
            30 => MotionFps::Thirty,
            _ => {
                return Err(bad_argument(
                    "fps",
                    format!("{fps}: the release has 10 or 30"),
                ));
            }
        },
        betas: match betas {
            "zero" => BetasChoice::Zero,
            "stored" => BetasChoice::Stored,
            _ => return Err(bad_argument("betas", format!("{betas:?}: zero or stored"))),
        },
    };
    let imported = py
        .detach(|| skelmo::import_dirs(&motion, &smpl_model, &waymo_v2, &opts))
        .map_err(to_py)?;
    finish_import(py, imported, out, overwrite)
}

/// Imports MRT/TBIFormer `.npy` arrays (files or folders) recorded at `fps` into a scene set
/// at `out`.
#[pyfunction]
#[pyo3(signature = (inputs, out, fps, unit_scale = 1.0, overwrite = false))]
pub fn import_mrt(
    py: Python<'_>,
    inputs: Vec<PathBuf>,
    out: PathBuf,
    fps: f64,
    unit_scale: f64,
    overwrite: bool,
) -> PyResult<PySceneSet> {
    let files = expand(&inputs, ".npy")?;
    let opts = MrtOptions { fps, unit_scale };
    let imported = py.detach(|| mrt::import(&files, &opts)).map_err(to_py)?;
    finish_import(py, imported, out, overwrite)
}

/// Imports BVH motion capture (files or folders, CMU units by default) into a scene set at
/// `out`: one scene per file, or all in the scene `one_scene`.
#[pyfunction]
#[pyo3(signature = (inputs, out, one_scene = None, unit_scale = None, z_up = false, overwrite = false))]
pub fn import_bvh(
    py: Python<'_>,
    inputs: Vec<PathBuf>,
    out: PathBuf,
    one_scene: Option<String>,
    unit_scale: Option<f64>,
    z_up: bool,
    overwrite: bool,
) -> PyResult<PySceneSet> {
    let files = expand(&inputs, ".bvh")?;
    let opts = BvhOptions {
        unit_scale: unit_scale.unwrap_or(bvh::CMU_UNIT_M),
        y_up: !z_up,
    };
    let imported = py
        .detach(|| bvh::import(&files, &opts, one_scene.as_deref()))
        .map_err(to_py)?;
    finish_import(py, imported, out, overwrite)
}
